"""Time the phases of tests/test_standins.py's real-path run on the stand-ins, in one dtype and size:

    python benchmarks/bench_standins.py --dtype bfloat16 --size small OUT_DIR

building the stand-ins, BLIP-2 captions of one viewpoint's 36 views (5 beams), one LoRA step of each
adapter (rank 64), and one view generated with guidance through PanoGen++ outpainting's models. On a
CPU without bf16 units (no AVX-512 BF16, no AMX) torch emulates bfloat16: compare the two dtypes."""

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path, help="an empty folder for the stand-ins and the run's files")
    ap.add_argument("--dtype", default="bfloat16", choices=("float32", "bfloat16"))
    ap.add_argument("--size", default="small", choices=("small", "tiny"))
    args = ap.parse_args()

    import numpy as np
    from PIL import Image

    import test_standins as T
    from panogenpp.adapt import train_adapter, training_pairs
    from panogenpp.captions import caption_scan, captioner_fingerprint, make_captioner, read_captions
    from panogenpp.config import merge
    from panogenpp.generation import EnvironmentGenerator
    from panogenpp.masks import make_mask
    from tools import standins

    times = {}
    t = time.perf_counter()
    models = args.out / "standins"
    standins.build(models, [T.SD21, T.SD2INP, T.BLIP2], size=args.size, dtype=args.dtype)
    times["build stand-ins"] = time.perf_counter() - t
    cfg = T.real_config(models, args.out)
    if args.dtype == "float32":
        cfg = merge(cfg, T.FLOAT32)
    views = args.out / "views"
    T.write_views(views)
    c = cfg["captions"]
    captions = args.out / "captions" / f"{T.SCAN}.jsonl"
    t = time.perf_counter()
    caption_scan(make_captioner(c, cfg["seed"], None), T.SCAN, views, captions, c["batch_size"], progress=False,
                 fingerprint=captioner_fingerprint(c, cfg["seed"], None, T.SCAN))
    times["captions, 36 views"] = time.perf_counter() - t
    acfg = {**cfg["adapt"], "device": cfg["diffusion"]["device"], "dtype": cfg["diffusion"]["dtype"]}
    pairs = training_pairs(views, [captions], acfg["max_panoramas"], cfg["seed"])
    adapters = {}
    for kind in ("text2img", "inpaint"):
        t = time.perf_counter()
        out = args.out / "adapters" / kind
        train_adapter(cfg["diffusion"][kind], kind, pairs, acfg, out, cfg["seed"], progress=False)
        adapters[kind] = str(out)
        times[f"LoRA step, {kind}"] = time.perf_counter() - t
    t = time.perf_counter()
    gen = EnvironmentGenerator("outpaint", "outpaint", cfg["diffusion"], adapters, cfg["generate"], cfg["views"],
                               cfg["seed"])
    view = np.asarray(Image.open(views / T.SCAN / T.VP / "0.jpg").resize((64, 64)))
    caption = read_captions(captions)[0]["caption"]
    gen.inpaint_batch([((T.SCAN, T.VP, 0), caption, view, make_mask("PRM", 64, 64, np.random.default_rng(0)))])
    times["one generated view (models loaded)"] = time.perf_counter() - t
    for name, sec in times.items():
        print(f"{name}: {sec:.1f} s ({args.dtype}, {args.size})")


if __name__ == "__main__":
    main()
