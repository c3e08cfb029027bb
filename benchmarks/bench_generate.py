"""Generation throughput on the embedded default's tiny models: views batched across a group of
panoramas (what the workflow does) against one pipeline call per view, same images and seeds.

Run: python benchmarks/bench_generate.py [--panoramas 4] [--threads 1] [--steps 10] [--dtype bfloat16]
     [--batch 36] [--no-vae-slicing]

bfloat16 on a CPU is fast only with native bf16 units (AMX / avx512_bf16, as on the machine of
benchmarks/RESULTS.md); check `lscpu` before choosing it.

Outpainting's horizon is sequential, so its batched calls hold one view per panorama of the group:
its batch is the group size (all panoramas here).
"""
import argparse
import math
import time

import numpy as np
import torch
import yaml

from panogenpp.generation import EnvironmentGenerator, Panorama
from panogenpp.world.layout import generate_house
from panogenpp.world.render import Renderer
from panogenpp import geometry as G


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--panoramas", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=None, help="denoising steps (default: config.yaml's)")
    ap.add_argument("--dtype", default=None, help="diffusion.dtype (default: config.yaml's)")
    ap.add_argument("--batch", type=int, default=None, help="generate.batch_size (default: config.yaml's)")
    ap.add_argument("--vae-slicing", action=argparse.BooleanOptionalAction, default=None,
                    help="diffusion.vae_slicing (default: config.yaml's)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from pathlib import Path

    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "config.yaml").read_text())
    if args.steps:
        cfg["generate"]["steps"] = args.steps
    if args.dtype:
        cfg["diffusion"]["dtype"] = args.dtype
    if args.batch:
        cfg["generate"]["batch_size"] = args.batch
    if args.vae_slicing is not None:
        cfg["diffusion"]["vae_slicing"] = args.vae_slicing
    w, h = cfg["views"]["width"], cfg["views"]["height"]
    house = generate_house(5, "train", 0, "warm", cfg["world"])
    r = Renderer(house)
    panos = []
    for k in range(args.panoramas):
        views = np.stack([r.perspective(k, *map(float, G.view_angles(ix)), w, h,
                                        math.radians(60))[0] for ix in range(36)])
        panos.append(Panorama(house.scan, house.viewpoints[k].image_id,
                              ["a photo of a living room with a sofa"] * 36, views))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; {args.panoramas} panoramas x 36 views "
          f"at {w}x{h}, {cfg['diffusion']['dtype']}, vae_slicing {cfg['diffusion']['vae_slicing']},"
          f" {cfg['generate']['steps']} steps, guidance {cfg['generate']['guidance_scale']}")
    for setting in ("inpaint", "outpaint"):
        rates = {}
        for label, batch, group in (("one call per view", 1, 1),
                                    ("batched", cfg["generate"]["batch_size"], args.panoramas)):
            g = {**cfg["generate"], "batch_size": batch, "group_size": group}
            gen = EnvironmentGenerator(setting, setting, cfg["diffusion"], None, g, cfg["views"], 0)
            gen.generate(panos[:1])  # warm-up
            t = time.perf_counter()
            for s in range(0, len(panos), group):
                gen.generate(panos[s:s + group])
            dt = time.perf_counter() - t
            rates[label] = 36 * len(panos) / dt
            print(f"{setting} {label} (batch {batch}, group {group}): {rates[label]:.2f} images/s")
        print(f"{setting}: batched / per view = {rates['batched'] / rates['one call per view']:.1f}x")


if __name__ == "__main__":
    main()
