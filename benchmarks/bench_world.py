"""World generation time and renderer throughput, with the brute-force renderer as baseline.

Run: python benchmarks/bench_world.py [--snakemake]   (figures go to benchmarks/RESULTS.md by hand)
"""
import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from panogenpp import geometry
from panogenpp.world import plan
from panogenpp.world.layout import generate_house
from panogenpp.world.render import Renderer

ROOT = Path(__file__).resolve().parents[1]


def best_of(fn, n=3):
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--snakemake", action="store_true", help="also time `snakemake --cores 2 world` on config.yaml")
    args = ap.parse_args()
    cfg = yaml.safe_load((ROOT / "config.yaml").read_text())
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores,"
          f" python {platform.python_version()}")

    entries = plan(cfg["seed"], cfg["world"])
    t = time.perf_counter()
    houses = [generate_house(cfg["seed"], e["split"], e["index"], e["family"], cfg["world"]) for e in entries]
    print(f"layouts: {len(houses)} houses, {sum(len(h.viewpoints) for h in houses)} viewpoints, "
          f"{time.perf_counter() - t:.2f} s")

    h = houses[0]
    r = Renderer(h)
    size = 256
    dirs = geometry.face_rays(3, size) @ h.viewpoints[0].rotation.T
    rays = size * size
    for cull in (False, True):
        s = best_of(lambda: r.cast(h.viewpoints[0].position, dirs, cull=cull))
        print(f"cast one 256x256 face, {len(h.lo)} boxes, cull={cull}: {s * 1e3:.0f} ms = {rays / s / 1e6:.2f} Mrays/s")
    s = best_of(lambda: r.skybox(0, size), n=2)
    print(f"skybox (6 faces at 256, shaded): {s:.2f} s = {6 * rays / s / 1e6:.2f} Mrays/s")
    s = best_of(lambda: r.skybox(0, 1024), n=1)
    print(f"skybox (6 faces at 1024, shaded): {s:.2f} s = {6 * 1024 * 1024 / s / 1e6:.2f} Mrays/s")

    if args.snakemake:
        tmp = Path(tempfile.mkdtemp())
        c = dict(cfg, data_dir=str(tmp / "data"), results_dir=str(tmp / "results"))
        (tmp / "cfg.yaml").write_text(yaml.safe_dump(c))
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "snakemake", "--cores", "2", "world",
                        "--configfile", str(tmp / "cfg.yaml")],
                       cwd=ROOT, check=True, capture_output=True)
        print(f"snakemake --cores 2 world (default config): {time.perf_counter() - t:.1f} s wall")
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
