"""python -m panogenpp.captions: caption the 36 views of every panorama of some scans."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import exit_on_error
from . import DEFAULTS, caption_scan, captioner_fingerprint, export_captions_json, list_scans, make_captioner


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m panogenpp.captions",
        description="Caption the 36 views of every panorama: one {scan}.jsonl per scan "
                    '({"scan", "viewpoint", "view", "caption"} per line), resumable.')
    ap.add_argument("--views", required=True, help="views folder: {views}/{scan}/{viewpoint}/{0..35}.png")
    ap.add_argument("--scan", action="append", help="scan to caption (repeatable); default: every scan folder in --views")
    ap.add_argument("--out", required=True, help="output folder, one {scan}.jsonl per scan")
    ap.add_argument("--export", metavar="CAPTIONS_JSON", help="also write PanoGen's captions.json for these scans")
    ap.add_argument("--backend", choices=("world", "blip2"), default=DEFAULTS["backend"],
                    help="world: from the procedural world's metadata; blip2: a BLIP-2 model (default: %(default)s)")
    ap.add_argument("--model", default=DEFAULTS["model"], help="blip2: model id or local folder (default: %(default)s)")
    ap.add_argument("--prompt", default=DEFAULTS["prompt"], help="prompt; every caption starts with it (default: %(default)r)")
    ap.add_argument("--batch-size", type=int, default=DEFAULTS["batch_size"], help="views per batch (default: %(default)s)")
    ap.add_argument("--dtype", choices=("float32", "bfloat16", "float16"), default=DEFAULTS["dtype"],
                    help="blip2: weight dtype (default: %(default)s)")
    ap.add_argument("--device", default=DEFAULTS["device"], help="blip2: cpu, cuda, cuda:N or auto (default: %(default)s)")
    ap.add_argument("--max-new-tokens", type=int, default=DEFAULTS["max_new_tokens"], help="blip2: caption length cap")
    ap.add_argument("--data-dir", help="world: the world's data folder (holds v1/scans/{scan}/world_metadata.json)")
    ap.add_argument("--seed", type=int, default=0, help="global seed (world captions are drawn from it)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)

    def run():
        scans = args.scan or list_scans(args.views)
        cfg = {"backend": args.backend, "model": args.model, "prompt": args.prompt, "batch_size": args.batch_size,
               "dtype": args.dtype, "device": args.device, "max_new_tokens": args.max_new_tokens}
        captioner = make_captioner(cfg, args.seed, args.data_dir)
        out = Path(args.out)
        paths = []
        for scan in scans:
            path = out / f"{scan}.jsonl"
            counts = caption_scan(captioner, scan, args.views, path, args.batch_size, progress=not args.no_progress,
                                  fingerprint=captioner_fingerprint(cfg, args.seed, args.data_dir, scan))
            print(json.dumps(counts), flush=True)
            paths.append(path)
        if args.export:
            export_captions_json(paths, args.export)

    exit_on_error(run)


if __name__ == "__main__":
    main()
