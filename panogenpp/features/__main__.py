"""View features outside Snakemake: one scan's shard, or a merge of shards.

    python -m panogenpp.features --views work/views/SCAN --out shards/SCAN.hdf5 [--encoder models/tiny-clip]
    python -m panogenpp.features --merge shards/*.hdf5 --out original.hdf5
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import add_config_argument, load_config, with_options
from ..errors import exit_on_error


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m panogenpp.features", description=__doc__.split("\n")[0])
    ap.add_argument("--views", help="one scan's views folder ({viewpoint}/{0..35}.{format}); its name is the scan id")
    ap.add_argument("--merge", nargs="+", help="shards to merge into --out instead")
    ap.add_argument("--out", required=True)
    ap.add_argument("--encoder", help="CLIPModel folder or id")
    ap.add_argument("--logits", choices=["zero_shot", "imagenet", "none"])
    ap.add_argument("--logits-model", help="ImageNet classifier folder or id (--logits imagenet)")
    ap.add_argument("--pre-projection", action="store_true", default=None)
    ap.add_argument("--format", choices=("png", "jpg"), help="the views' image format")
    ap.add_argument("--width", type=int, help="the views' width")
    ap.add_argument("--height", type=int, help="the views' height")
    ap.add_argument("--vfov", type=float, help="the views' vertical field of view, degrees")
    ap.add_argument("--frame", type=int, nargs=2, metavar=("WIDTH", "HEIGHT"),
                    help="resize each view to this size before encoding (a generated set's generate.frame)")
    ap.add_argument("--batch-size", type=int)
    ap.add_argument("--device")
    ap.add_argument("--dtype", choices=("float32", "bfloat16", "float16"))
    ap.add_argument("--crops", type=int, choices=[1, 3],
                    help="1: CLIP's centre crop; 3: the mean over left, centre and right crops (the whole view)")
    add_config_argument(ap)  # its features and views sections
    a = ap.parse_args(argv)
    if bool(a.views) == bool(a.merge):
        ap.error("give exactly one of --views and --merge")

    def run():
        if a.merge:
            from . import merge_shards

            print(f"{a.out}: {merge_shards(a.merge, a.out)} viewpoints")
            return
        from .extract import encode_scan, encoder_from_config

        cfg = load_config(*a.config)
        enc = encoder_from_config(with_options(cfg, "features", encoder=a.encoder, pre_projection=a.pre_projection,
                                               logits=a.logits, logits_model=a.logits_model, device=a.device,
                                               dtype=a.dtype, batch_size=a.batch_size, crops=a.crops))
        views = Path(a.views)
        n = encode_scan(enc, views, views.name, a.out, with_options(cfg, "views", format=a.format, width=a.width,
                                                                    height=a.height, vfov=a.vfov), a.frame)
        print(f"{a.out}: {n} viewpoints, rows of {enc.dim} ({enc.feature_dim} features + {enc.logits_dim} logits)")

    exit_on_error(run)


if __name__ == "__main__":
    main()
