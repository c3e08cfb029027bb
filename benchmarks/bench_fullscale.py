"""Full-scale DAG (issue 8): `snakemake -n TARGET` on a Matterport3D-shaped dataset (90 scans,
10,567 viewpoints, R2R's splits and path counts; tools.fullscale), against the same on a
tenth of it (9 scans, 1,057 viewpoints) as the baseline.

    python benchmarks/bench_fullscale.py r2r_table [more targets] [--out /tmp/fullscale] [--repeat 3]

Prints wall time and peak memory (`/usr/bin/time -v`) of each dry run, the ratio full / tenth,
and the job count per rule of the full DAG.
"""
import argparse
import re
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tools.fullscale import PATHS, write_dataset  # noqa: E402

SHAPES = {"full": ((61, 11, 18), 10_567, 1), "tenth": ((6, 1, 2), 1_057, 10)}  # scans, viewpoints, R2R paths / k


def job_counts(text: str) -> dict[str, int]:
    """The 'Job stats' table of a dry run: rule -> job count."""
    block = text.split("Job stats:", 1)[1]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", block, re.M) if m[1] != "total"}


def dry_run(config: Path, targets: list[str]) -> tuple[float, float, dict[str, int]]:
    """(wall s, peak RSS GB, job counts) of one `snakemake -n` of the targets."""
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "snakemake", "-n", *targets, "--configfile", str(config)]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"dry run failed:\n{run.stderr[-3000:]}")
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", run.stderr)[1]
    seconds = sum(float(x) * 60 ** i for i, x in enumerate(reversed(wall.split(":"))))
    rss_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", run.stderr)[1])
    return seconds, rss_kb / 2 ** 20, job_counts(run.stdout + run.stderr)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("targets", nargs="+", help="workflow targets, e.g. r2r_table")
    ap.add_argument("--out", type=Path, default=Path("/tmp/panogenpp-fullscale"))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    results = {}
    for name, (scans, viewpoints, k) in SHAPES.items():
        config = a.out / name / "config.yaml"
        if not config.exists():
            write_dataset(a.out / name, 0, scans, viewpoints, {split: n // k for split, n in PATHS.items()})
        runs = [dry_run(config, a.targets) for _ in range(a.repeat)]
        results[name] = (statistics.median(r[0] for r in runs), max(r[1] for r in runs), runs[0][2])
        wall, rss, counts = results[name]
        print(f"{name:5s} {sum(scans)} scans {viewpoints} viewpoints: {sum(counts.values())} jobs, "
              f"median {wall:.1f} s of {[round(r[0], 1) for r in runs]}, peak {rss:.2f} GB")
    (fw, fr, counts), (tw, tr, tcounts) = results["full"], results["tenth"]
    print(f"full / tenth: jobs {sum(counts.values()) / sum(tcounts.values()):.1f}x, wall {fw / tw:.1f}x, "
          f"memory {fr / tr:.1f}x")
    print("jobs per rule (full):", ", ".join(f"{k} {v}" for k, v in counts.items()))


if __name__ == "__main__":
    main()
