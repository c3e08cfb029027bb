"""generate.job_per side by side: one generate job per (set, scan) against one per set, on a run
whose upstream outputs (views, captions, adapters) exist.

After an untimed call that brings the run up to date with the config as the script writes it, each
mode reruns only the generate jobs and what depends on them (`snakemake --cores N all_generated
--forcerun generate`, the config with generate.job_per set to the mode) and reports the wall time of
that call and the generate jobs' summed time from their Snakemake benchmark files. The generated
bytes are the same in both modes (every draw is seeded per scan and viewpoint), so the run is left as
it was.

Run (in a finished run's folder, e.g. after `snakemake --cores 2 results/r2r_table.csv`):
    python benchmarks/bench_generate_jobs.py [--config config.yaml] [--cores 2]
(figures go to benchmarks/RESULTS.md by hand)
"""
import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import yaml


def summed_generate_s(bench_dir: Path, since: float) -> tuple[float, int]:
    """Summed seconds and count of the generate benchmark files written after `since`."""
    files = [f for f in bench_dir.rglob("*.tsv") if f.stat().st_mtime >= since]
    return sum(float(pd.read_csv(f, sep="\t")["s"].iloc[0]) for f in files), len(files)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="config.yaml")
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args()
    cfg = yaml.safe_load(Path(args.config).read_text())
    bench_dir = Path(cfg["results_dir"]) / "logs" / "benchmarks" / "generate"
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, --cores {args.cores}")
    # the first call brings the run up to date with the written config (untimed); then each mode
    for mode, force in (("set", []), ("scan", ["--forcerun", "generate"]), ("set", ["--forcerun", "generate"])):
        cfg["generate"]["job_per"] = mode
        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
            yaml.safe_dump(cfg, f, sort_keys=False)  # in config order: Snakemake compares params as written
        t0 = time.time()
        run = subprocess.run([sys.executable, "-m", "snakemake", "--cores", str(args.cores), "all_generated",
                              "--configfile", f.name, *force], capture_output=True, text=True)
        wall = time.time() - t0
        os.unlink(f.name)
        if run.returncode:
            sys.exit(f"job_per {mode}: snakemake failed:\n{run.stderr[-3000:]}")
        if not force:
            print(f"brought up to date in {wall:.0f} s")
            continue
        s, n = summed_generate_s(bench_dir, t0)
        print(f"job_per {mode}: {n} generate jobs, {s:.1f} s summed; all_generated (with the panoramas and "
              f"the figure that follow) {wall:.0f} s wall")


if __name__ == "__main__":
    main()
