"""The study's DUET and shuffled rows with and without DUET's regularisers (configs/study_dropout.yaml).

    python benchmarks/study_dropout.py STUDY_RESULTS DROPOUT_RESULTS [--resamples 2000]

STUDY_RESULTS is the study's results folder (results/study of its run), DROPOUT_RESULTS the same
folder of a copy of that run where the overlay retrained the two rows. Prints each row's val_unseen
SR (mean ± sd over the seeds) and the paired comparisons, through the tables' own code
(panogenpp.tables.compare: the same episodes and seeds, the seed-and-episode bootstrap): shuffled
against DUET with the dropouts (is the negative control's gain still there?), and each row with
against without them (what the dropouts alone do).
"""
import argparse
from pathlib import Path

from panogenpp.tables import compare, mean_std, read_table

ROWS = {"none": "DUET", "shuffled-p50": "Shuffled"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path)
    ap.add_argument("dropout", type=Path)
    ap.add_argument("--resamples", type=int, default=2000)
    args = ap.parse_args()
    folders = {**{exp: args.study for exp in ROWS}, **{f"{exp}+dropout": args.dropout for exp in ROWS}}
    labels = {**ROWS, **{f"{exp}+dropout": f"{label} + DUET's dropouts" for exp, label in ROWS.items()}}
    seeds = [0, 1, 2]
    path = (lambda exp, seed: folders[exp] / "agent" / "R2R" / exp.removesuffix("+dropout") / f"seed{seed}"
            / "episodes.csv")
    for exp, label in labels.items():
        scores = [read_table(path(exp, s).with_name("scores.csv"), "a score table", ("split", "SR"))
                  .set_index("split").loc["val_unseen", "SR"] for s in seeds]
        print(f"{label:32s} val_unseen SR {mean_std(scores)}")
    pairs = [("shuffled-p50+dropout", "none+dropout", labels["none+dropout"]),
             ("shuffled-p50", "none", "DUET"),
             ("none+dropout", "none", "DUET"), ("shuffled-p50+dropout", "shuffled-p50", "Shuffled")]
    diffs = compare(pairs, labels, path, seeds, ["val_unseen"], args.resamples, 0.95, 0, "study_dropout",
                    metrics=("SR",))
    columns = ["method", "reference", "difference", "low", "high", "half_width", "mde"]
    print(diffs[columns].round(2).to_string(index=False))


if __name__ == "__main__":
    main()
