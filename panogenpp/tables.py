"""Result tables in the paper's layout: one row per method, for each split the columns TL, NE, SR
and SPL as mean ± std over the seeds (sample std, n - 1; a single seed shows the value alone), and
the paired comparisons of rows with their 95 % intervals.

Inputs are the per-split score files of `agent_eval` (one row per split: the `panogenpp.eval`
aggregate) and its per-episode files. SPL is each benchmark's official definition (R2R's SR *
d(s, g) / max(TL, d(s, g)); CVDN's by the end region; REVERIE's by the annotated path's length, as
docs/FORMATS.md gives them); the header says so. R4R's table adds SPL[reference], DUET's form with
the reference path's length L(R) for d(s, g), which its paper's R4R numbers use.

Comparisons are paired: two rows ran on the same episodes with the same seeds, so the difference
of a metric is taken episode by episode and seed by seed, and its interval comes from a paired
bootstrap (`paired_bootstrap`): the seeds and the episodes are resampled with replacement, one draw
for both rows, and the interval is the percentile interval of the resampled mean differences. Rows
whose seeds or episodes differ are not paired: comparing them is an error.

Power: next to each difference its interval's half-width and the minimum detectable effect (MDE) of
the design, the smallest true difference it finds at 80 % power in a two-sided 5 % test:
MDE = (z_0.975 + z_0.80) * SE = (1.96 + 0.84) * SE, with SE read off the bootstrap interval as a
normal one's, SE = half-width / z_((1 + level) / 2) (half-width / 1.96 at level 0.95). On R2R's SR
the paper's gain (experiments.paper_effect, +2 points) is set beside it: where MDE > that, the
design cannot detect the paper's effect, and the row says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from statistics import NormalDist

import numpy as np
import pandas as pd

from .errors import PanogenError, rebuild_command
from .io import atomic_path
from .seeding import rng

COLUMNS = ("TL", "NE", "SR", "SPL")
SPLITS = ("val_seen", "val_unseen")
COMPARED = ("SR", "SPL")  # per-episode fractions in episodes.csv, percent in the tables
# CVDN's table adds goal progress (metres, compared as metres): the paper's CVDN column; REVERIE's
# is its own table's columns, remote grounding beside navigation
# R4R's adds DUET's reference-length SPL, the form the paper's R4R table reports, beside the official one
TASK_COLUMNS = {"CVDN": (*COLUMNS, "GP"), "REVERIE": ("TL", "OSR", "SR", "SPL", "RGS", "RGSPL"),
                "R4R": (*COLUMNS, "SPL_reference")}
HEADERS = {"SPL": "SPL[official]", "SPL_reference": "SPL[reference]"}  # which SPL form a column holds
TASK_COMPARED = {"CVDN": (*COMPARED, "GP"), "REVERIE": (*COMPARED, "RGS", "RGSPL")}
METRES = ("TL", "NE", "GP")
ALPHA, POWER = 0.05, 0.80  # the MDE's test (two-sided) and power: the usual design convention


def read_table(path: str | Path, kind: str, columns: Sequence[str]) -> pd.DataFrame:
    """A score or episode table of agent_eval, or one error naming the file and the fix."""
    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        why = " ".join(str(exc).split())
        raise PanogenError(f"{path}: cannot be read as {kind} ({why}); evaluate the agent again: "
                           f"{rebuild_command(path)}") from None
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise PanogenError(f"{path}: columns {missing} are missing; evaluate the agent again: {rebuild_command(path)}")
    return frame


def mean_std(values: Sequence[float]) -> str:
    values = np.asarray(values, dtype=float)
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{values.mean():.2f} ± {values.std(ddof=1):.2f}"


def build_table(rows: Sequence[tuple[str, str]], score_path, seeds: Sequence[int],
                splits: Sequence[str] = SPLITS, columns: Sequence[str] = COLUMNS) -> tuple[pd.DataFrame, pd.DataFrame]:
    """rows: (method label, experiment name); score_path(experiment, seed) -> its scores.csv.
    Returns (the table, the long table of every seed's numbers)."""
    long = []
    for label, exp in rows:
        for seed in seeds:
            path = score_path(exp, seed)
            frame = read_table(path, "a score table", ("split", *columns)).set_index("split")
            for split in splits:
                if split not in frame.index:
                    raise PanogenError(f"{path}: no row for split {split}; evaluate the agent again: "
                                       f"{rebuild_command(path)}")
                long.append({"method": label, "experiment": exp, "seed": seed, "split": split,
                             **frame.loc[split].to_dict()})
    long_df = pd.DataFrame(long)
    table = []
    for label, exp in rows:
        mine = long_df[long_df["experiment"] == exp]
        row = {"method": label, "experiment": exp, "seeds": len(seeds)}
        for split in splits:
            at = mine[mine["split"] == split]
            for col in columns:
                row[f"{split} {HEADERS.get(col, col)}"] = mean_std(at[col].tolist())
        table.append(row)
    return pd.DataFrame(table), long_df


def write_csv(path: str | Path, frame: pd.DataFrame) -> None:
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)


# --------------------------------------------------------------------------- paired comparisons


def paired_bootstrap(diff: np.ndarray, resamples: int, level: float, rng: np.random.Generator) -> tuple[float, float]:
    """Percentile interval of the mean of `diff` (seeds x episodes of paired differences, the same
    episodes for every seed: a crossed design). Each draw resamples the episodes and the seeds with
    replacement: the mean of the drawn episodes' seed-averaged differences, plus the drawn seeds'
    deviation from the mean scaled to the seed level's own variance (the seed means' spread less
    what the episode-by-seed noise puts into it, the method-of-moments estimate). Resampling both
    levels as they are counts that noise twice, and more with few seeds (2-3): 99.7 % coverage of a
    95 % interval on independent draws (tests/test_tables.py). One seed: the episodes alone."""
    draws = bootstrap_means([diff], resamples, rng)[:, 0]
    low, high = np.quantile(draws, [(1 - level) / 2, (1 + level) / 2])
    return float(low), float(high)


def bootstrap_means(diffs: Sequence[np.ndarray], resamples: int, rng: np.random.Generator) -> np.ndarray:
    """resamples x len(diffs) bootstrap means (paired_bootstrap's draw) of paired-difference arrays of
    one design (the same seeds x episodes): one draw of the seeds and the episodes for all of them,
    so that a statistic of several means (control_share's ratio) keeps their correlation."""
    diffs = [np.asarray(d, dtype=float) for d in diffs]
    seeds, episodes = diffs[0].shape
    means = np.array([d.mean() for d in diffs])
    by_seed, by_episode = np.stack([d.mean(1) for d in diffs]), np.stack([d.mean(0) for d in diffs])
    scale = np.zeros(len(diffs))
    for k, d in enumerate(diffs):
        if seeds > 1 and by_seed[k].var() > 0:
            noise = d - by_seed[k][:, None] - by_episode[k][None, :] + means[k]
            error_ms = (noise ** 2).sum() / ((seeds - 1) * max(episodes - 1, 1))
            scale[k] = np.sqrt(max(0.0, (by_seed[k].var(ddof=1) - error_ms / episodes) / by_seed[k].var()))
    draws = np.empty((resamples, len(diffs)))
    for i in range(resamples):
        e = by_episode[:, rng.integers(episodes, size=episodes)].mean(1)
        s = by_seed[:, rng.integers(seeds, size=seeds)].mean(1) - means if scale.any() else 0.0
        draws[i] = e + scale * s
    return draws


def _paired(frames: dict, exp: str, ref: str, seeds: Sequence[int], split: str) -> tuple[list, list]:
    """The two rows' episodes of a split, seed by seed, in one episode order; an error if they differ."""
    a, b = [], []
    for seed in seeds:
        fa, fb = (frames[(e, seed)] for e in (exp, ref))
        ea, eb = (f[f["split"] == split].set_index("instr_id") for f in (fa, fb))
        if sorted(ea.index) != sorted(eb.index) or ea.index.duplicated().any():
            only = sorted(set(ea.index) ^ set(eb.index))
            raise PanogenError(f"{exp} and {ref} (seed {seed}, {split}) were scored on other episodes "
                               f"({len(ea)} and {len(eb)}; e.g. {only[:1] or 'a repeated instr_id'}): a paired "
                               "comparison needs the same episodes; rerun both with the same annotations")
        order = sorted(ea.index)
        a.append(ea.loc[order])
        b.append(eb.loc[order])
    return a, b


def power(low: float, high: float, level: float) -> tuple[float, float]:
    """(half-width, MDE) of an interval [low, high] at `level`: SE = half-width / z_((1 + level) / 2)
    as for a normal interval, MDE = (z_(1 - ALPHA / 2) + z_POWER) * SE (module docstring)."""
    z = NormalDist().inv_cdf
    half = (high - low) / 2
    return half, (z(1 - ALPHA / 2) + z(POWER)) * half / z((1 + level) / 2)


def compare(comparisons: Sequence[tuple[str, str, str]], labels: dict, episode_path, seeds: Sequence[int],
            splits: Sequence[str], resamples: int, level: float, seed: int, table: str,
            metrics: Sequence[str] = COMPARED, paper_effect: float | None = None,
            controls: tuple[str, str] | None = None) -> pd.DataFrame:
    """One row per (compared experiment, reference, split, metric): the mean paired difference in
    percent points (metres for METRES), its interval and whether the interval excludes 0, then the
    interval's half-width and the design's MDE (`power`); for SR, given the paper's effect size
    (paper_effect, SR points), whether the MDE reaches it (detects_paper_effect) and power_note
    saying so where not (other metrics, or no paper_effect: blank). Given the table's controls
    (positive, negative experiment), each other row's SR rows add its share of the gap between them
    (`control_share`).
    comparisons: (experiment, reference experiment, reference label); episode_path(experiment,
    seed) -> its episodes.csv."""
    needed = {e for c in comparisons for e in c[:2]} | set(controls or ())
    frames = {(e, s): read_table(episode_path(e, s), "an episode table", ("split", "instr_id", *metrics))
              for e in needed for s in seeds}
    rows = []
    for exp, ref, ref_label in comparisons:
        for split in splits:
            a, b = _paired(frames, exp, ref, seeds, split)
            for metric in metrics:
                diff = (1.0 if metric in METRES else 100.0) * (np.stack([x[metric].to_numpy(float) for x in a])
                                                               - np.stack([x[metric].to_numpy(float) for x in b]))
                low, high = paired_bootstrap(diff, resamples, level,
                                             rng(seed, "bootstrap", table, exp, ref, split, metric))
                half, mde = power(low, high, level)
                flagged = metric == "SR" and paper_effect is not None
                rows.append({"method": labels[exp], "experiment": exp, "reference": ref_label,
                             "reference_experiment": ref, "split": split, "metric": metric,
                             "difference": float(diff.mean()), "low": low, "high": high, "level": level,
                             "excludes_zero": bool(low > 0 or high < 0), "seeds": len(seeds),
                             "episodes": diff.shape[1], "half_width": half, "mde": mde,
                             "paper_effect": paper_effect if flagged else np.nan,
                             "detects_paper_effect": bool(mde <= paper_effect) if flagged else None,
                             "power_note": (f"cannot detect the paper's +{paper_effect:g}"
                                            if flagged and mde > paper_effect else "")})
                if controls and metric == "SR" and exp not in controls:
                    rows[-1].update(control_share(frames, exp, *controls, seeds, split, resamples, level, seed, table))
    return pd.DataFrame(rows)


def control_share(frames: dict, exp: str, positive: str, negative: str, seeds: Sequence[int], split: str,
                  resamples: int, level: float, seed: int, table: str) -> dict:
    """Where a row's SR lies between the controls', in percent of their gap:
    100 * (SR_exp - SR_negative) / (SR_positive - SR_negative), on the means over seeds and episodes
    (0: no better than the wrong-place panoramas; 100: as good as the ideal new appearances). The gap
    control_gap = SR_positive - SR_negative has its paired interval (control_gap_low, _high: one
    draw per table and split, the same on every row); the share is given only where that interval
    lies above 0, else blank, and control_note says so with the gap. The share's interval is the
    percentile interval of the ratio over joint draws of the seeds and episodes (one draw for both
    differences, `bootstrap_means`)."""
    (a, n), (p, _) = _paired(frames, exp, negative, seeds, split), _paired(frames, positive, negative, seeds, split)
    num, gap = (100.0 * np.stack([x["SR"].to_numpy(float) - y["SR"].to_numpy(float) for x, y in zip(top, n)])
                for top in (a, p))
    gap_low, gap_high = paired_bootstrap(gap, resamples, level, rng(seed, "control_gap", table, split))
    out = {"control_share": np.nan, "control_low": np.nan, "control_high": np.nan, "control_gap": gap.mean(),
           "control_gap_low": gap_low, "control_gap_high": gap_high, "control_note": ""}
    if gap_low > 0:
        draws = bootstrap_means([num, gap], resamples, rng(seed, "control_share", table, exp, split))
        out["control_share"] = 100 * num.mean() / gap.mean()
        out["control_low"], out["control_high"] = np.quantile(100 * draws[:, 0] / draws[:, 1],
                                                              [(1 - level) / 2, (1 + level) / 2])
    else:
        out["control_note"] = (f"no share: the controls' gap, {gap.mean():+.2f} SR [{gap_low:+.2f}, {gap_high:+.2f}], "
                               "does not lie above 0")
    return out


def with_differences(table: pd.DataFrame, diffs: pd.DataFrame) -> pd.DataFrame:
    """The table with a column per (split, metric, reference): "+1.67 [-11.11, +15.56]", a "*" where
    the interval excludes 0; then, after all of those, one per (split, metric, reference) with the
    interval's half-width and the design's MDE: "±13.33, MDE 19.06", and "; cannot detect the
    paper's +2" where the power note says so. Blank for the rows not compared with that reference."""
    out = table.copy()
    groups = list(diffs.groupby(["split", "metric", "reference"], sort=False))
    for (split, metric, ref), group in groups:
        cells = {r.experiment: f"{r.difference:+.2f} [{r.low:+.2f}, {r.high:+.2f}]" + (" *" if r.excludes_zero else "")
                 for r in group.itertuples()}
        out[f"{split} Δ{metric} vs {ref}"] = [cells.get(e, "") for e in out["experiment"]]
    for (split, metric, ref), group in groups:  # after the differences: the existing columns keep their places
        cells = {r.experiment: f"±{r.half_width:.2f}, MDE {r.mde:.2f}" + (f"; {r.power_note}" if r.power_note else "")
                 for r in group.itertuples()}
        out[f"{split} power Δ{metric} vs {ref}"] = [cells.get(e, "") for e in out["experiment"]]
    if "control_share" in diffs:  # the rows' place between the controls (compare's controls), once per split
        for split, group in diffs[diffs["control_gap"].notna()].groupby("split", sort=False):
            cells = {r.experiment: r.control_note or f"{r.control_share:+.0f} % [{r.control_low:+.0f}, "
                     f"{r.control_high:+.0f}]" for r in group.itertuples()}
            out[f"{split} SR: share of the gap between the controls"] = [cells.get(e, "") for e in out["experiment"]]
    return out


def plot_differences(path: str | Path, diffs: pd.DataFrame, title: str) -> None:
    """Each compared row's differences with their intervals, one panel per split (where there are
    splits) and metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    diffs = diffs.assign(panel=[f"Δ{m}" + (f", {s}" if "split" in diffs else "")
                                for m, s in zip(diffs["metric"], diffs.get("split", diffs["metric"]))])
    panels = list(dict.fromkeys(diffs["panel"]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels) + 1.5, 0.5 * len(diffs) / len(panels) + 2.2),
                             squeeze=False)
    for k, (ax, panel) in enumerate(zip(axes[0], panels)):
        part = diffs[diffs["panel"] == panel].reset_index(drop=True)
        y = np.arange(len(part))[::-1]
        ax.errorbar(part["difference"], y, xerr=[part["difference"] - part["low"], part["high"] - part["difference"]],
                    fmt="o", capsize=3)
        ax.axvline(0, color="grey", lw=0.8)
        ax.set_yticks(y, [f"{m} vs {r}" for m, r in zip(part["method"], part["reference"])] if k == 0 else [],
                      fontsize=8)
        ax.set_xlabel(panel)
    fig.suptitle(f"{title}: paired differences, {int(round(100 * diffs['level'].iloc[0]))} % intervals", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def finetune_curves(rows: Sequence[tuple[str, str]], log_of, seeds: Sequence[int]) -> pd.DataFrame:
    """The validation SR of each row's fine-tuning, seed by seed, at every evaluated iteration:
    columns method, seed, iteration and SR on each validated split (percent). log_of(exp, seed): the
    fine-tuning's log.csv (panogenpp.agent.finetune: sr_{split} in percent at each validation)."""
    parts = []
    for label, exp in rows:
        for seed in seeds:
            log = pd.read_csv(log_of(exp, seed))
            cols = [c for c in log.columns if c.startswith("sr_")]
            if not cols:
                raise PanogenError(f"{log_of(exp, seed)}: no validation columns (sr_*): rerun agent_finetune")
            part = log[["iteration", *cols]].dropna()
            parts.append(part.rename(columns={c: f"SR {c[3:]}" for c in cols}).assign(method=label, seed=seed))
    out = pd.concat(parts, ignore_index=True)
    return out[["method", "seed", "iteration", *[c for c in out.columns if c.startswith("SR ")]]]


def plot_finetune_curves(path: str | Path, curves: pd.DataFrame, title: str) -> None:
    """One panel per validated split: each method's SR against the fine-tuning iteration, its mean
    over the seeds bold and each seed thin, to see whether fine-tuning ran until the curve is flat."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = [c for c in curves.columns if c.startswith("SR ")]
    fig, axes = plt.subplots(1, len(splits), figsize=(5 * len(splits), 3.6), squeeze=False, sharey=True)
    for ax, col in zip(axes[0], splits):
        for k, (method, part) in enumerate(curves.groupby("method", sort=False)):
            colour = f"C{k}"
            for _, seed in part.groupby("seed"):
                ax.plot(seed["iteration"], seed[col], color=colour, lw=0.6, alpha=0.5)
            mean = part.groupby("iteration")[col].mean()
            ax.plot(mean.index, mean.values, color=colour, lw=2, label=method)
        ax.set_xlabel("fine-tuning iteration")
        ax.set_title(col, fontsize=9)
    axes[0][0].set_ylabel("SR (%)")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle(f"{title}: validation SR during fine-tuning (mean over seeds bold)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
