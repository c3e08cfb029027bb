"""Result tables in the paper's layout: one row per method, for each split the columns TL, NE, SR
and SPL as mean ± std over the seeds (sample std, n - 1; a single seed shows the value alone).

Inputs are the per-split score files of `agent_eval` (one row per split: the `panogenpp.eval`
aggregate). SPL is the official R2R definition (SR * d(s, g) / max(TL, d(s, g))); the header says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import PanogenError
from .io import atomic_path

COLUMNS = ("TL", "NE", "SR", "SPL")
SPLITS = ("val_seen", "val_unseen")


def read_scores(path: str | Path) -> pd.DataFrame:
    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise PanogenError(f"{path}: cannot be read as a score table ({exc}); rerun its agent_eval job") from None
    missing = [c for c in ("split", *COLUMNS) if c not in frame.columns]
    if missing:
        raise PanogenError(f"{path}: columns {missing} are missing; rerun its agent_eval job")
    return frame


def mean_std(values: Sequence[float]) -> str:
    values = np.asarray(values, dtype=float)
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{values.mean():.2f} ± {values.std(ddof=1):.2f}"


def build_table(rows: Sequence[tuple[str, str]], score_path, seeds: Sequence[int],
                splits: Sequence[str] = SPLITS) -> tuple[pd.DataFrame, pd.DataFrame]:
    """rows: (method label, experiment name); score_path(experiment, seed) -> its scores.csv.
    Returns (the table, the long table of every seed's numbers)."""
    long = []
    for label, exp in rows:
        for seed in seeds:
            path = score_path(exp, seed)
            frame = read_scores(path).set_index("split")
            for split in splits:
                if split not in frame.index:
                    raise PanogenError(f"{path}: no row for split {split}; rerun its agent_eval job")
                long.append({"method": label, "experiment": exp, "seed": seed, "split": split,
                             **frame.loc[split].to_dict()})
    long_df = pd.DataFrame(long)
    table = []
    for label, exp in rows:
        mine = long_df[long_df["experiment"] == exp]
        row = {"method": label, "experiment": exp, "seeds": len(seeds)}
        for split in splits:
            at = mine[mine["split"] == split]
            for col in COLUMNS:
                row[f"{split} {'SPL[official]' if col == 'SPL' else col}"] = mean_std(at[col].tolist())
        table.append(row)
    return pd.DataFrame(table), long_df


def write_csv(path: str | Path, frame: pd.DataFrame) -> None:
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)
