"""Captioning throughput of the tiny offline BLIP-2 (T5 text model) at batch 1 and batch 32.

The same 64 views (640x480 PNGs on disk, like the views stage writes) go through the same
`Blip2Captioner.caption` the workflow uses (image load + Blip2Processor + greedy generate +
decode + prompt handling), once per batch size after a warm-up; best of 3 rounds. The captions
of both batch sizes are checked to be equal (greedy decoding must not depend on the batch).

Run: OMP_NUM_THREADS=1 python benchmarks/bench_captions.py [--n 64] [--max-new-tokens 30] [--threads 1]
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tools/

import numpy as np
import torch
import transformers
from PIL import Image

from panogenpp.captions import ViewItem, make_captioner
from panogenpp.config import load_config
from tools.tiny_blip2 import build_tiny_blip2


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=64, help="views captioned per round")
    ap.add_argument("--max-new-tokens", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        model = build_tiny_blip2(tmp / "blip2-tiny", seed=0)
        g = np.random.default_rng(0)
        items = []
        for i in range(args.n):
            p = tmp / "views" / f"{i}.png"
            p.parent.mkdir(exist_ok=True)
            Image.fromarray(g.integers(0, 256, (480, 640, 3), dtype=np.uint8)).save(p)
            items.append(ViewItem("bench", "vp", i % 36, p))

        results, captions = {}, {}
        for bs in (1, 32):
            cap = make_captioner({**load_config()["captions"], "backend": "blip2", "model": str(model),
                                  "batch_size": bs, "dtype": "float32", "device": "cpu",
                                  "max_new_tokens": args.max_new_tokens}, 0, None)
            cap.caption(items[:bs])  # warm-up
            best = float("inf")
            for _ in range(args.rounds):
                t = time.perf_counter()
                captions[bs] = cap.caption(items)
                best = min(best, time.perf_counter() - t)
            results[bs] = args.n / best

    same = captions[1] == captions[32]
    print(f"machine: {platform.machine()}, {torch.get_num_threads()} torch thread(s), torch {torch.__version__}, "
          f"transformers {transformers.__version__}")
    print(f"tiny BLIP-2 (T5), {args.n} views of 640x480, max_new_tokens={args.max_new_tokens}, "
          f"num_beams={load_config()['captions']['num_beams']} (config.yaml)")
    for bs, cps in results.items():
        print(f"  batch {bs:>2}: {cps:8.1f} captions/s")
    print(f"  batch 32 / batch 1: {results[32] / results[1]:.1f}x; same captions at both batch sizes: {same}")


if __name__ == "__main__":
    main()
