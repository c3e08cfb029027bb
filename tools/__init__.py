"""Offline tools that build the committed assets (models/tiny-sd, models/tiny-clip, the tiny BLIP-2 of
the tests) and the full-scale planning dataset. Not the workflow's runtime: panogenpp never imports
them. Run from the repository root, e.g. `python -m tools.pretrain_sd --config tools/configs/pretrain_sd.yaml`."""
