"""The tables' paired comparisons: the paired bootstrap on synthetic episode tables, the comparisons
each table makes, its cells, and the refusal of unpaired rows."""
import numpy as np
import pandas as pd
import pytest

from panogenpp.errors import PanogenError
from panogenpp.experiments import table_comparisons, table_controls
from panogenpp.tables import compare, paired_bootstrap, with_differences


def test_a_constant_difference_has_a_zero_width_interval():
    diff = np.full((3, 50), 12.5)
    assert paired_bootstrap(diff, 200, 0.95, np.random.default_rng(0)) == (12.5, 12.5)


def test_a_known_difference_is_recovered():
    """Row A succeeds on 60 % of the episodes, row B on the same ones but 20 points fewer: the
    interval holds the 20 points and leaves 0 out."""
    g = np.random.default_rng(1)
    a = (g.uniform(size=(3, 400)) < 0.6).astype(float)
    b = a * (g.uniform(size=a.shape) < 2 / 3)  # a paired row: the same episodes, a third of A's successes lost
    diff = 100 * (a - b)
    low, high = paired_bootstrap(diff, 2000, 0.95, np.random.default_rng(2))
    assert low < 20 < high and low > 0 and high - low < 10


def test_a_zero_difference_covers_zero_in_about_95_percent_of_repetitions():
    """Two rows drawn from the same success rate: over 300 repetitions the 95 % interval covers the
    true difference 0 in 95 % of them (binomial sd 1.3 points: 90 to 99 % allowed)."""
    g = np.random.default_rng(3)
    covered = 0
    for _ in range(300):
        a, b = (g.uniform(size=(3, 120)) < 0.4).astype(float), (g.uniform(size=(3, 120)) < 0.4).astype(float)
        low, high = paired_bootstrap(100 * (a - b), 400, 0.95, g)
        covered += low <= 0 <= high
    assert 0.90 <= covered / 300 <= 0.99, covered


def test_a_seed_effect_widens_the_interval_and_is_still_covered():
    """Seeds that disagree (a training effect of sd 6 points on the difference) widen the interval, and
    the interval still covers the true 0 in about 95 % of repetitions (85 to 99 % allowed: 3 seeds)."""
    g = np.random.default_rng(4)
    covered, widths = 0, []
    for _ in range(300):
        noise = 100 * ((g.uniform(size=(3, 120)) < 0.4).astype(float) - (g.uniform(size=(3, 120)) < 0.4))
        diff = noise + g.normal(0, 6, size=(3, 1))
        low, high = paired_bootstrap(diff, 400, 0.95, g)
        covered += low <= 0 <= high
        widths.append(high - low)
    flat = [np.subtract(*reversed(paired_bootstrap(
        100 * ((g.uniform(size=(3, 120)) < 0.4).astype(float) - (g.uniform(size=(3, 120)) < 0.4)), 400, 0.95, g)))
        for _ in range(50)]
    assert 0.85 <= covered / 300 <= 0.99, covered
    assert np.mean(widths) > np.mean(flat) + 1.5  # 17 points wide without the seed effect


def _episodes(tmp_path, exp, seed, sr, split="val_unseen", ids=None):
    d = tmp_path / exp / f"seed{seed}"
    d.mkdir(parents=True, exist_ok=True)
    ids = ids or [f"{i}_0" for i in range(len(sr))]
    pd.DataFrame({"split": split, "instr_id": ids, "SR": sr, "SPL": [x / 2 for x in sr]}).to_csv(
        d / "episodes.csv", index=False)


def test_compare_pairs_the_episodes_by_id_and_names_unpaired_rows(tmp_path):
    # B's file lists the episodes in another order: the pairing is by instr_id, not by line
    _episodes(tmp_path, "a", 0, [1, 1, 0, 1])
    _episodes(tmp_path, "b", 0, [1, 0, 0, 0][::-1], ids=[f"{i}_0" for i in range(4)][::-1])
    path = (lambda e, s: tmp_path / e / f"seed{s}" / "episodes.csv")
    diffs = compare([("a", "b", "B")], {"a": "A", "b": "B"}, path, [0], ["val_unseen"], 200, 0.95, 0, "t")
    sr = diffs[diffs["metric"] == "SR"].iloc[0]
    assert sr["difference"] == pytest.approx(50.0) and sr["episodes"] == 4 and sr["reference"] == "B"
    assert diffs[diffs["metric"] == "SPL"].iloc[0]["difference"] == pytest.approx(25.0)
    _episodes(tmp_path, "c", 0, [1, 0, 0], ids=["0_0", "1_0", "9_0"])
    with pytest.raises(PanogenError, match=r"c and b \(seed 0, val_unseen\) were scored on other episodes"):
        compare([("c", "b", "B")], {"b": "B", "c": "C"}, path, [0], ["val_unseen"], 200, 0.95, 0, "t")
    # CVDN's goal progress is compared in metres, not as a percentage
    for exp, gp in (("a", [2.0, 1.0, 0.0, 3.0]), ("b", [1.0, 1.0, 1.0, 1.0])):
        f = tmp_path / exp / "seed0" / "episodes.csv"
        pd.read_csv(f).assign(GP=gp).to_csv(f, index=False)
    diffs = compare([("a", "b", "B")], {"a": "A", "b": "B"}, path, [0], ["val_unseen"], 200, 0.95, 0, "t",
                    metrics=("SR", "GP"))
    assert list(diffs["metric"]) == ["SR", "GP"] and diffs.iloc[1]["difference"] == pytest.approx(0.5)


def test_cells_give_the_difference_its_interval_and_a_star_where_it_leaves_out_zero():
    table = pd.DataFrame({"method": ["DUET", "X", "Y"], "experiment": ["none", "x", "y"]})
    diffs = pd.DataFrame([
        {"experiment": "x", "reference": "DUET", "split": "val_unseen", "metric": "SR", "difference": 4.0,
         "low": 1.25, "high": 6.5, "excludes_zero": True, "half_width": 2.625, "mde": 3.75, "power_note": ""},
        {"experiment": "y", "reference": "DUET", "split": "val_unseen", "metric": "SR", "difference": -1.0,
         "low": -3.0, "high": 2.0, "excludes_zero": False, "half_width": 2.5, "mde": 3.57,
         "power_note": "cannot detect the paper's +4"}])
    out = with_differences(table, diffs)
    assert list(out["val_unseen ΔSR vs DUET"]) == ["", "+4.00 [+1.25, +6.50] *", "-1.00 [-3.00, +2.00]"]
    # the power column comes after the differences, the existing columns keep their places
    assert list(out.columns) == ["method", "experiment", "val_unseen ΔSR vs DUET", "val_unseen power ΔSR vs DUET"]
    assert list(out["val_unseen power ΔSR vs DUET"]) == ["", "±2.62, MDE 3.75",
                                                         "±2.50, MDE 3.57; cannot detect the paper's +4"]


def test_power_reads_the_se_off_the_interval_and_scales_it_to_80_percent_power():
    from panogenpp.tables import power

    # a 95 % interval of half-width 1.96 is SE 1: MDE = 1.95996 + 0.84162 (the normal quantiles)
    half, mde = power(-1.96, 1.96, 0.95)
    assert half == pytest.approx(1.96) and mde == pytest.approx(2.80158, abs=1e-4)
    # asymmetric: the half-width is half the interval's length; a 90 % interval's SE is half-width / 1.6449
    half, mde = power(1.0, 4.29, 0.90)
    assert half == pytest.approx(1.645) and mde == pytest.approx(2.80158 * 1.645 / 1.644854, abs=1e-4)


def test_compare_states_the_power_and_flags_the_paper_effect_on_sr_only(tmp_path):
    # 8 episodes, one seed: A succeeds on 0-3, B on none; the difference of SR is 50 points, +-~35
    _episodes(tmp_path, "a", 0, [1, 1, 1, 1, 0, 0, 0, 0])
    _episodes(tmp_path, "b", 0, [0] * 8)
    path = (lambda e, s: tmp_path / e / f"seed{s}" / "episodes.csv")
    diffs = compare([("a", "b", "B")], {"a": "A", "b": "B"}, path, [0], ["val_unseen"], 400, 0.95, 0, "t",
                    paper_effect=2.0)
    assert list(diffs.columns)[:13] == ["method", "experiment", "reference", "reference_experiment", "split", "metric",
                                        "difference", "low", "high", "level", "excludes_zero", "seeds", "episodes"]
    assert list(diffs.columns)[13:] == ["half_width", "mde", "paper_effect", "detects_paper_effect", "power_note"]
    sr, spl = diffs.iloc[0], diffs.iloc[1]
    assert sr["half_width"] == pytest.approx((sr["high"] - sr["low"]) / 2)
    assert sr["mde"] == pytest.approx((1.959964 + 0.841621) * sr["half_width"] / 1.959964, rel=1e-5)
    # the interval is tens of points wide: a +2 effect is out of its reach; SPL is not the paper's SR effect
    assert sr["mde"] > 20 and sr["detects_paper_effect"] is False
    assert sr["power_note"] == "cannot detect the paper's +2"
    assert np.isnan(spl["paper_effect"]) and spl["detects_paper_effect"] is None and spl["power_note"] == ""
    # an effect larger than the MDE is detectable: the flag turns, the note is blank
    diffs = compare([("a", "b", "B")], {"a": "A", "b": "B"}, path, [0], ["val_unseen"], 400, 0.95, 0, "t",
                    paper_effect=60.0)
    assert diffs.iloc[0]["detects_paper_effect"] is True and diffs.iloc[0]["power_note"] == ""
    # no paper effect given (CVDN, REVERIE, R4R): the power still stated, no flag
    diffs = compare([("a", "b", "B")], {"a": "A", "b": "B"}, path, [0], ["val_unseen"], 400, 0.95, 0, "t")
    assert diffs.iloc[0]["mde"] > 20 and diffs.iloc[0]["detects_paper_effect"] is None


def test_a_row_is_read_between_the_controls_as_its_share_of_their_gap(tmp_path):
    """40 episodes, two seeds: the shuffled control succeeds on 8, the restyled one on 28, the method on
    18: half the gap (50 %), a second method on 13 (25 %), every seed alike. A control's own rows carry
    no share, nor does SPL."""
    path = (lambda e, s: tmp_path / e / f"seed{s}" / "episodes.csv")
    for seed in (0, 1):
        for exp, wins in (("none", 10), ("neg", 8), ("pos", 28), ("m", 18), ("m2", 13)):
            _episodes(tmp_path, exp, seed, [1] * wins + [0] * (40 - wins))
    comparisons = [(e, "none", "DUET") for e in ("m", "m2", "pos", "neg")]
    labels = {"none": "DUET", "m": "M", "m2": "M2", "pos": "Restyled", "neg": "Shuffled"}
    diffs = compare(comparisons, labels, path, [0, 1], ["val_unseen"], 1000, 0.95, 0, "t", controls=("pos", "neg"))
    m = diffs[(diffs["experiment"] == "m") & (diffs["metric"] == "SR")].iloc[0]
    assert m["control_share"] == pytest.approx(50.0) and m["control_gap"] == pytest.approx(50.0)
    assert m["control_low"] < 50 < m["control_high"] and m["control_note"] == ""
    assert m["control_gap_low"] < 50 < m["control_gap_high"]
    # the ratio's interval: both differences drawn from the same episodes (a joint draw), not independently
    assert 25 < m["control_low"] and m["control_high"] < 75
    # a second row: a quarter of the gap; the gap and its interval are the controls', the same on every row
    m2 = diffs[(diffs["experiment"] == "m2") & (diffs["metric"] == "SR")].iloc[0]
    assert m2["control_share"] == pytest.approx(25.0) and m2["control_low"] < 25 < m2["control_high"]
    assert (m2["control_gap_low"], m2["control_gap_high"]) == (m["control_gap_low"], m["control_gap_high"])
    others = diffs[~diffs["experiment"].isin(["m", "m2"]) | (diffs["metric"] != "SR")]
    assert others["control_gap"].isna().all()
    table = with_differences(pd.DataFrame({"method": list(labels.values()), "experiment": list(labels)}), diffs)
    cell = table.set_index("experiment")["val_unseen SR: share of the gap between the controls"]
    assert cell["m"] == f"+50 % [{m['control_low']:+.0f}, {m['control_high']:+.0f}]"
    assert cell["none"] == cell["pos"] == cell["neg"] == "" and cell["m2"].startswith("+25 % [")
    # controls that do not differ: no share is read off them, and the row says why
    for seed in (0, 1):
        _episodes(tmp_path, "pos", seed, [1] * 8 + [0] * 32)
    diffs = compare(comparisons, labels, path, [0, 1], ["val_unseen"], 400, 0.95, 0, "t", controls=("pos", "neg"))
    m = diffs[(diffs["experiment"] == "m") & (diffs["metric"] == "SR")].iloc[0]
    assert np.isnan(m["control_share"]) and np.isnan(m["control_low"]) and m["control_gap"] == 0
    assert m["control_note"] == "no share: the controls' gap, +0.00 SR [+0.00, +0.00], does not lie above 0"
    # without controls (the default's tables) the comparisons have no such columns
    assert "control_share" not in compare(comparisons, labels, path, [0, 1], ["val_unseen"], 50, 0.95, 0, "t")


def test_the_main_table_reads_its_rows_between_the_controls_it_holds(test_config):
    import copy

    assert table_controls(test_config, "r2r") is None  # no control is a row of the test tables
    cfg = copy.deepcopy(test_config)
    cfg["experiments"]["extra_rows"] = ["shuffled", "restyled"]
    p = f"{round(100 * cfg['experiments']['replace_prob'])}"
    assert table_controls(cfg, "r2r") == (f"restyled-p{p}", f"shuffled-p{p}")  # positive first, in any row order
    assert table_controls(cfg, "replace") is None
    cfg["experiments"]["extra_rows"] = ["restyled"]
    assert table_controls(cfg, "r2r") is None  # one control alone brackets nothing


def test_table_one_compares_every_set_with_duet_and_the_adapted_sets_with_panogen(test_config):
    assert table_comparisons(test_config, "r2r") == [
        ("panogen-p30", "none", "DUET"), ("inpaint-p50", "none", "DUET"), ("outpaint-p50", "none", "DUET"),
        ("inpaint-p50", "panogen-p30", "PanoGen"), ("outpaint-p50", "panogen-p30", "PanoGen")]
    rows = table_comparisons(test_config, "replace")
    assert rows[0] == ("outpaint-p10", "outpaint-p0", "p = 0") and len(rows) == 4


def test_finetune_curves_gather_each_rows_validation_sr_and_plot(tmp_path):
    from panogenpp.tables import finetune_curves, plot_finetune_curves

    def log(exp, seed):  # train()'s log: a row per iteration, the validation columns at each checkpoint
        path = tmp_path / f"{exp}_{seed}.csv"
        sr = {"none": [25.0, 50.0], "gen-p50": [50.0, 75.0]}[exp]  # percent, as panogenpp.eval gives them
        pd.DataFrame({"iteration": [1, 2, 3, 4], "loss": [4.0, 3.0, 2.0, 1.0],
                      "sr_val_seen": [None, 50.0, None, 100.0],
                      "sr_val_unseen": [None, sr[0] + seed, None, sr[1]]}).to_csv(path, index=False)
        return path

    curves = finetune_curves([("DUET", "none"), ("PanoGen", "gen-p50")], log, [0, 1])
    assert list(curves.columns) == ["method", "seed", "iteration", "SR val_seen", "SR val_unseen"]
    assert curves["iteration"].tolist() == [2, 4] * 4
    duet = curves[curves["method"] == "DUET"]
    assert duet["SR val_unseen"].tolist() == pytest.approx([25.0, 50.0, 26.0, 50.0])  # seed by seed
    assert (curves["SR val_seen"] == [50.0, 100.0] * 4).all()
    plot_finetune_curves(tmp_path / "curves.png", curves, "r2r_table")
    assert (tmp_path / "curves.png").stat().st_size > 5000
    bare = tmp_path / "bare.csv"
    pd.DataFrame({"iteration": [1], "loss": [1.0]}).to_csv(bare, index=False)
    with pytest.raises(PanogenError, match="bare.csv: no validation columns"):
        finetune_curves([("DUET", "none")], lambda e, s: bare, [0])
