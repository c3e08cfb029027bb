"""python -m panogenpp.captions: caption the 36 views of every panorama of some scans."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..config import add_config_argument, load_config, with_options
from ..errors import exit_on_error
from . import caption_scan, captioner_fingerprint, export_captions_json, list_scans, make_captioner


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m panogenpp.captions",
        description="Caption the 36 views of every panorama: one {scan}.jsonl per scan "
                    '({"scan", "viewpoint", "view", "caption"} per line), resumable.')
    ap.add_argument("--views", required=True, help="views folder: {views}/{scan}/{viewpoint}/{0..35}.png")
    ap.add_argument("--scan", action="append",
                    help="scan to caption (repeatable); default: every scan folder in --views")
    ap.add_argument("--out", required=True, help="output folder, one {scan}.jsonl per scan")
    ap.add_argument("--export", metavar="CAPTIONS_JSON", help="also write PanoGen's captions.json for these scans")
    ap.add_argument("--backend", choices=("world", "blip2"),
                    help="world: from the procedural world's metadata; blip2: a BLIP-2 model")
    ap.add_argument("--model", help="blip2: model id or local folder")
    ap.add_argument("--prompt", help="the BLIP-2 prompt (and the world captions' opening words)")
    ap.add_argument("--batch-size", type=int, help="views per batch")
    ap.add_argument("--dtype", choices=("float32", "bfloat16", "float16"), help="blip2: weight dtype")
    ap.add_argument("--device", help="blip2: cpu, cuda, cuda:N or auto")
    ap.add_argument("--max-new-tokens", type=int, help="blip2: caption length cap")
    ap.add_argument("--num-beams", type=int, help="blip2: beam search width (1: greedy)")
    ap.add_argument("--data-dir", help="world: the world's data folder (holds v1/scans/{scan}/world_metadata.json); "
                    "default: the config's data_dir")
    ap.add_argument("--seed", type=int, help="global seed (world captions are drawn from it); default: the config's")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_config_argument(ap)
    args = ap.parse_args(argv)

    def run():
        scans = args.scan or list_scans(args.views)
        config = load_config(*args.config)
        cfg = with_options(config, "captions", backend=args.backend, model=args.model, prompt=args.prompt,
                           batch_size=args.batch_size, dtype=args.dtype, device=args.device,
                           max_new_tokens=args.max_new_tokens, num_beams=args.num_beams)
        seed = config["seed"] if args.seed is None else args.seed
        data_dir = args.data_dir or config["data_dir"]
        captioner = make_captioner(cfg, seed, data_dir)
        out = Path(args.out)
        paths = []
        for scan in scans:
            path = out / f"{scan}.jsonl"
            counts = caption_scan(captioner, scan, args.views, path, cfg["batch_size"], progress=not args.no_progress,
                                  fingerprint=captioner_fingerprint(cfg, seed, data_dir, scan))
            print(json.dumps(counts), flush=True)
            paths.append(path)
        if args.export:
            export_captions_json(paths, args.export)

    exit_on_error(run)


if __name__ == "__main__":
    main()
