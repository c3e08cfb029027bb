"""View features outside Snakemake: one scan's shard, or a merge of shards.

    python -m panogenpp.features --views work/views/SCAN --out shards/SCAN.hdf5 [--encoder models/tiny-clip]
    python -m panogenpp.features --merge shards/*.hdf5 --out original.hdf5
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import exit_on_error


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m panogenpp.features", description=__doc__.split("\n")[0])
    ap.add_argument("--views", help="one scan's views folder ({viewpoint}/{0..35}.{format}); its name is the scan id")
    ap.add_argument("--merge", nargs="+", help="shards to merge into --out instead")
    ap.add_argument("--out", required=True)
    ap.add_argument("--encoder", default="models/tiny-clip", help="CLIPModel folder or id")
    ap.add_argument("--logits", default="zero_shot", choices=["zero_shot", "imagenet", "none"])
    ap.add_argument("--logits-model", default=None, help="ImageNet classifier folder or id (--logits imagenet)")
    ap.add_argument("--pre-projection", action="store_true")
    ap.add_argument("--format", default="png")
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=96)
    ap.add_argument("--vfov", type=float, default=60.0)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--crops", type=int, default=1, choices=[1, 3],
                    help="1: CLIP's centre crop; 3: the mean over left, centre and right crops (the whole view)")
    a = ap.parse_args(argv)
    if bool(a.views) == bool(a.merge):
        ap.error("give exactly one of --views and --merge")

    def run():
        if a.merge:
            from . import merge_shards

            print(f"{a.out}: {merge_shards(a.merge, a.out)} viewpoints")
            return
        from .extract import encode_scan, encoder_from_config

        enc = encoder_from_config({"encoder": a.encoder, "pre_projection": a.pre_projection, "logits": a.logits,
                                   "logits_model": a.logits_model, "device": a.device, "dtype": a.dtype,
                                   "batch_size": a.batch_size, "prompt": "a photo of", "crops": a.crops})
        views = Path(a.views)
        n = encode_scan(enc, views, views.name, a.out, {"format": a.format, "width": a.width, "height": a.height,
                                                        "vfov": a.vfov})
        print(f"{a.out}: {n} viewpoints, rows of {enc.dim} ({enc.feature_dim} features + {enc.logits_dim} logits)")

    exit_on_error(run)


if __name__ == "__main__":
    main()
