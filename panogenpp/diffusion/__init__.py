"""Tiny offline stand-ins for the Stable Diffusion base models (see tiny.py, pretrain.py)."""
