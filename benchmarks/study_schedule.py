"""The study's fine-tuning schedule from the DUET row's validation curves (configs/study_schedule.yaml).

    python benchmarks/study_schedule.py work/study/agent/R2R/none [--tolerance 1.0]

Reads seed*/log.csv (agent_finetune's curve: iteration, sr_val_unseen, ...), prints the mean over seeds
of val_unseen SR at every validation, and the schedule: the first validation T at which the mean at T
and at the validation before it are both within `tolerance` points of the curve's maximum (flat at its
top), or the last iteration with a note when the curve never flattens. The rule was fixed before the
curves were run (issue 44: "the last two validations within 1 point").
"""
import argparse
import sys
from pathlib import Path

import pandas as pd


def mean_curve(folder: Path) -> pd.DataFrame:
    logs = sorted(folder.glob("seed*/log.csv"))
    if not logs:
        sys.exit(f"{folder}: no seed*/log.csv; run the schedule target first (configs/study_schedule.yaml)")
    curves = []
    for path in logs:
        log = pd.read_csv(path).dropna(subset=["sr_val_unseen"])
        curves.append(log.set_index("iteration")["sr_val_unseen"].rename(path.parent.name))
    both = pd.concat(curves, axis=1, join="inner")
    both["mean"] = both.mean(axis=1)
    return both


def schedule(mean: pd.Series, tolerance: float) -> tuple[int, bool]:
    """(T, flat): the first validation whose value and its predecessor's are within tolerance of the max."""
    top = mean.max()
    its = list(mean.index)
    for prev, it in zip(its, its[1:]):
        if top - mean[it] <= tolerance and top - mean[prev] <= tolerance:
            return int(it), it != its[-1]  # flat at the last validation alone: it may still be rising
    return int(its[-1]), False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="the DUET row's agent folder, e.g. work/study/agent/R2R/none")
    ap.add_argument("--tolerance", type=float, default=1.0, help="points of SR (the issue's 1)")
    args = ap.parse_args()
    curve = mean_curve(args.folder)
    print(curve.round(2).to_string())
    T, flat = schedule(curve["mean"], args.tolerance)
    print(f"\nmax of the mean {curve['mean'].max():.2f} at {int(curve['mean'].idxmax())}; schedule T = {T}"
          + ("" if flat else " (the curve does not flatten within the run: lengthen it)"))


if __name__ == "__main__":
    main()
