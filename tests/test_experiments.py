"""The experiment names behind the result tables, and the tables built from score files."""
import copy
from dataclasses import replace

import pandas as pd
import pytest

from panogenpp.errors import PanogenError
from panogenpp.experiments import adapter_variants, experiment_id, experiments, generated_sets, table_rows
from panogenpp.tables import build_table, mean_std


@pytest.fixture
def cfg(test_config):
    c = copy.deepcopy(test_config)
    c["experiments"]["ablations"].update(max_panoramas=[2, 5], rank=[4, 16], replace_prob=[0.0, 0.3],
                                         mask_strategy=["PRM", "HIM"])
    c["experiments"]["replace_prob"] = 0.5
    return c


def test_main_rows_are_duet_then_each_configured_set(cfg):
    # PanoGen's row at PanoGen's own p (config.yaml's experiments.augment), PanoGen++'s at the paper's
    assert cfg["experiments"]["augment"] == {"panogen": {"replace_prob": 0.3}}
    assert table_rows(cfg, "r2r") == [("DUET", "none"), ("PanoGen", "panogen-p30"),
                                      ("PanoGen++ inpainting", "inpaint-p50"),
                                      ("PanoGen++ outpainting", "outpaint-p50")]


def test_a_sets_own_augmentation_reaches_its_fine_tuning_only(cfg):
    cfg["experiments"]["augment"] = {"panogen": {"replace_prob": 0.3, "replace_candidates": True},
                                     "outpaint": {"keep_per_episode": True}}
    ex = experiments(cfg)
    assert ex["panogen-p30"] == {"set": "panogen", "replace_prob": 0.3, "finetune": {"replace_candidates": True}}
    assert ex["outpaint-p50"]["finetune"] == ex["outpaint-p30"]["finetune"] == {"keep_per_episode": True}
    assert ex["inpaint-p50"]["finetune"] == ex["none"]["finetune"] == {}
    cfg["experiments"]["augment"] = {"panogenn": {"replace_prob": 0.3}}
    with pytest.raises(PanogenError, match=r"^config: experiments.augment.panogenn: no such set in generate.sets or "
                                           r"generate.extra_sets \(panogen, inpaint, outpaint, reproject, restyled, "
                                           r"shuffled\); name one "
                                           r"of them or remove it$"):
        experiments(cfg)


def test_an_extra_set_is_a_target_in_no_table(cfg):
    """generate.extra_sets: generated and trained on request (its experiment at its own p), never a row."""
    cfg["experiments"]["augment"] = {"reproject": {"replace_prob": 0.7}}
    assert "reproject" in generated_sets(cfg) and "reproject" not in cfg["generate"]["sets"]
    assert experiments(cfg)["reproject-p70"] == {"set": "reproject", "replace_prob": 0.7, "finetune": {}}
    assert all(e.rpartition("-p")[0] != "reproject" for t in ("r2r", "replace", "mask", "panoramas", "rank")
               for _, e in table_rows(cfg, t))
    both = copy.deepcopy(cfg)
    both["generate"]["sets"]["reproject"] = both["generate"]["extra_sets"]["reproject"]
    with pytest.raises(PanogenError, match=r"^config: generate.extra_sets: reproject is also in generate.sets; "):
        generated_sets(both)
    own = copy.deepcopy(cfg)
    own["generate"]["extra_sets"]["reproject"]["models"] = {"inpaint": "elsewhere"}
    with pytest.raises(PanogenError, match=r"^config: generate.extra_sets.reproject: an adapted set generates"):
        generated_sets(own)


def test_extra_rows_join_the_main_tables_after_the_sets(cfg):
    """experiments.extra_rows (the study's controls): rows of the main tables after generate.sets', each
    compared with DUET only (the adapted-vs-PanoGen pairs stay among generate.sets)."""
    from panogenpp.experiments import table_comparisons, table_sets

    plain = table_comparisons(cfg, "r2r")
    cfg["experiments"]["extra_rows"] = ["restyled", "shuffled"]
    assert table_sets(cfg) == ["panogen", "inpaint", "outpaint", "restyled", "shuffled"]
    assert table_rows(cfg, "r2r")[-2:] == [("Restyled (positive control)", "restyled-p50"),
                                           ("Shuffled (negative control)", "shuffled-p50")]
    assert table_comparisons(cfg, "r2r") == plain[:3] + [("restyled-p50", "none", "DUET"),
                                                         ("shuffled-p50", "none", "DUET")] + plain[3:]
    assert generated_sets(cfg)["shuffled"].adapters is False
    cfg["experiments"]["extra_rows"] = ["restyle"]
    with pytest.raises(PanogenError, match=r"^config: experiments.extra_rows: 'restyle' is not a set of "
                                           r"generate.extra_sets \(reproject, restyled, shuffled\)"):
        table_sets(cfg)
    cfg["generate"]["extra_sets"]["shuffled"]["adapters"] = True
    with pytest.raises(PanogenError, match=r"^config: generate.extra_sets.shuffled: a shuffle control has a "
                                           r"setting and a label only, not adapters; remove them$"):
        generated_sets(cfg)


def test_ablation_sets_vary_one_thing(cfg):
    sets = generated_sets(cfg)
    assert list(sets)[:3] == ["panogen", "inpaint", "outpaint"]
    # PRM is the inpainting set's own strategy: only HIM needs a set of its own
    assert sets["inpaint-HIM"] == replace(sets["inpaint"], mask_strategy="HIM", label="inpaint HIM")
    assert "inpaint-PRM" not in sets
    assert sets["outpaint-r16"].adapter == "r16" and sets["outpaint-n5"].adapter == "n5"
    assert adapter_variants(cfg) == {"r4": {"rank": 4, "alpha": 4}, "r16": {"rank": 16, "alpha": 16},
                                     "n2": {"max_panoramas": 2}, "n5": {"max_panoramas": 5}}
    assert table_rows(cfg, "mask") == [("PRM", "inpaint-p50"), ("HIM (adapter trained on PRM only)", "inpaint-HIM-p50")]
    both = {**cfg, "adapt": {**cfg["adapt"], "mask_strategy": ["PRM", "HIM"]}}  # config.yaml's adapter masks
    assert table_rows(both, "mask") == [("PRM", "inpaint-p50"), ("HIM", "inpaint-HIM-p50")]
    assert table_rows(cfg, "replace") == [("p = 0", "outpaint-p0"), ("p = 0.3", "outpaint-p30")]
    assert table_rows(cfg, "rank") == [("rank 4", "outpaint-r4-p50"), ("rank 16", "outpaint-r16-p50")]


def test_experiments_parse_back_to_set_and_ratio(cfg):
    ex = experiments(cfg)
    assert ex["none"] == {"set": None, "replace_prob": 0.0, "finetune": {}}
    assert ex["inpaint-HIM-p50"] == {"set": "inpaint-HIM", "replace_prob": 0.5, "finetune": {}}
    assert ex["outpaint-p30"] == {"set": "outpaint", "replace_prob": 0.3, "finetune": {}}
    assert experiment_id(None, 0.7) == "none"


def test_bad_ablation_settings_name_the_key(cfg):
    bad = copy.deepcopy(cfg)
    bad["experiments"]["ablations"]["set"] = "panogen"  # not adapted
    with pytest.raises(PanogenError, match="experiments.ablations.set"):
        generated_sets(bad)
    with pytest.raises(PanogenError, match="whole percent"):
        experiment_id("outpaint", 0.125)


def test_table_means_and_sample_std_over_seeds(tmp_path):
    def write(exp, seed, sr):
        d = tmp_path / exp / f"seed{seed}"
        d.mkdir(parents=True)
        pd.DataFrame([{"split": s, "TL": 10.0 + seed, "NE": 2.0, "SR": sr + k, "SPL": sr / 2}
                      for k, s in enumerate(["val_seen", "val_unseen"])]).to_csv(d / "scores.csv", index=False)
    for seed, sr in [(0, 40.0), (1, 50.0)]:
        write("none", seed, sr)
    table, long = build_table([("DUET", "none")], lambda e, s: tmp_path / e / f"seed{s}" / "scores.csv", [0, 1])
    row = table.iloc[0]
    # SR 40 and 50: mean 45, sample std sqrt(((-5)^2 + 5^2) / 1) = 7.07
    assert row["val_seen SR"] == "45.00 ± 7.07"
    assert row["val_unseen SR"] == "46.00 ± 7.07"
    assert row["val_seen TL"] == "10.50 ± 0.71"
    assert row["val_seen SPL[official]"] == "22.50 ± 3.54"
    assert len(long) == 4 and set(long["seed"]) == {0, 1}
    assert mean_std([3.14159]) == "3.14"


def test_table_names_the_file_of_a_missing_split(tmp_path):
    d = tmp_path / "none" / "seed0"
    d.mkdir(parents=True)
    pd.DataFrame([{"split": "val_seen", "TL": 1, "NE": 1, "SR": 1, "SPL": 1}]).to_csv(d / "scores.csv", index=False)
    with pytest.raises(PanogenError, match=r"scores.csv: no row for split val_unseen"):
        build_table([("DUET", "none")], lambda e, s: tmp_path / e / f"seed{s}" / "scores.csv", [0])
