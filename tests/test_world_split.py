"""The world's split protocol (world.split): R2R's split by house, one population dealt to the splits
at random, and the style-split world kept as a setting. plan() only, except one house drawn twice."""

import copy
import subprocess
import sys

import numpy as np
import pytest

from panogenpp.config import check_config, load_config
from panogenpp.errors import PanogenError
from panogenpp.world.build import SPLITS, house_of, plan
from panogenpp.world.layout import scan_id

SEEDS = range(200)
CHI2_4_P001 = 18.467  # the chi-square distribution's 0.999 quantile at 4 degrees of freedom (5 families, 2 sides)


@pytest.fixture(scope="module")
def world():
    return load_config()["world"]


def _with(wcfg, **keys):
    out = copy.deepcopy(wcfg)
    out.update(keys)
    return out


def _family_table(wcfg):
    """(2, F) counts of each family in training (row 0) and held-out (row 1) houses over SEEDS."""
    fams = sorted({f for k in ("all", "train", "heldout") for f in wcfg["families"][k]})
    table = np.zeros((2, len(fams)))
    for seed in SEEDS:
        for e in plan(seed, wcfg):
            table[int(e["split"] != "train"), fams.index(e["family"])] += 1
    return table


def _chi2(table):
    expected = table.sum(1, keepdims=True) * table.sum(0, keepdims=True) / table.sum()
    return float(((table - expected) ** 2 / expected).sum())


def test_default_and_study_split_by_house():
    for overlay in ((), ("configs/study.yaml",)):
        w = load_config(*overlay)["world"]
        assert w["split"] == "house" and w["families"]["all"] == ["warm", "classic", "rustic", "modern", "pastel"]


def test_house_split_does_not_depend_on_style(world):
    """Over 200 seeds x 12 houses, each family's share among training houses (1400) and held-out ones
    (1000) is the same: independence holds unless chi-square (4 degrees of freedom) passes its 0.999
    quantile, 18.47; the style protocol's table, where the sides share no family, gives the statistic
    its maximum, the number of houses (2400), so the test tells the two apart."""
    table = _family_table(world)
    assert table.sum(1).tolist() == [200 * 7, 200 * 5]
    assert (table > 0).all(), "every family appears in training and in held-out houses"
    assert _chi2(table) < CHI2_4_P001
    assert _chi2(_family_table(_with(world, split="style"))) == pytest.approx(2400)


def test_house_split_is_a_permutation_of_one_population(world):
    """House i of a seed is the same house (id and family) however many houses each split takes, and
    its split is the same whatever the families: the look plays no part in the dealing."""
    for seed in range(20):
        entries = plan(seed, world)
        assert [e["split"] for e in entries] == [s for s in SPLITS for _ in range(world["houses"][s])]
        assert sorted(e["index"] for e in entries) == list(range(12))
        assert all(e["scan"] == scan_id(seed, "house", e["index"]) for e in entries)
        moved = plan(seed, _with(world, houses={"train": 2, "val_unseen": 4, "test": 6}))
        assert {(e["index"], e["scan"], e["family"]) for e in moved} == {(e["index"], e["scan"], e["family"])
                                                                        for e in entries}
        plain = plan(seed, _with(world, families={**world["families"], "all": ["warm"]}))
        assert [(e["scan"], e["split"]) for e in plain] == [(e["scan"], e["split"]) for e in entries]
    splits = {tuple(e["split"] for e in sorted(plan(seed, world), key=lambda e: e["index"])) for seed in SEEDS}
    assert len(splits) > 150, "the dealing changes with the seed"
    scans = [e["scan"] for seed in SEEDS for e in plan(seed, world)]
    assert len(set(scans)) == len(scans) == 2400


def test_a_house_is_the_same_in_any_split(world):
    """house_of draws from (seed, index) alone: the same entry dealt to another split gives the same
    rooms, furniture, viewpoints and finishes, only its recorded split differs."""
    entry = plan(0, world)[0]
    a = house_of(0, world, entry)
    b = house_of(0, world, {**entry, "split": "test"})
    assert (a.split, b.split) == ("train", "test") and a.scan == b.scan == entry["scan"]
    assert np.array_equal(a.lo, b.lo) and np.array_equal(a.mat, b.mat) and a.objects == b.objects
    assert [v.image_id for v in a.viewpoints] == [v.image_id for v in b.viewpoints]
    assert a.style.to_json() == b.style.to_json() and a.style.family == entry["family"]


def test_style_split_keeps_the_old_world(world):
    """split: style is the world before issue 44: ids from (seed, split, k), training houses from the
    training families only, held-out houses from the held-out ones."""
    style = _with(world, split="style")
    for seed in range(20):
        for e in plan(seed, style):
            assert e["scan"] == scan_id(seed, e["split"], e["index"])
            assert e["family"] in world["families"]["train" if e["split"] == "train" else "heldout"]
    first = plan(0, style)[0]
    assert house_of(0, style, first).scan == first["scan"] == scan_id(0, "train", 0)
    table = _family_table(style)  # columns: classic, modern, pastel, rustic, warm
    assert table[0].tolist() == [464, 0, 0, 446, 490] and table[1].tolist() == [0, 506, 494, 0, 0]


@pytest.mark.parametrize("key, value, says", [
    ("split", "rooms", r"config: world\.split: 'rooms' is not one of \['house', 'style'\]"),
    ("all", ["warm", "vivid"], r"config: world\.families\.all\.1: 'vivid' is not one of \['warm',"),
    ("heldout", ["attic"], r"config: world\.families\.heldout\.0: 'attic' is not one of"),
])
def test_bad_split_or_family_is_one_line_naming_the_key(world, key, value, says):
    cfg = load_config()
    if key == "split":
        cfg["world"]["split"] = value
    else:
        cfg["world"]["families"][key] = value
    with pytest.raises(PanogenError, match=says) as err:
        check_config(cfg)
    assert "\n" not in str(err.value)


def test_bad_split_stops_the_world_command(tmp_path):
    overlay = tmp_path / "overlay.yaml"
    overlay.write_text("world: {split: rooms}\n")
    run = subprocess.run([sys.executable, "-m", "panogenpp.world", "--out", str(tmp_path / "w"), "--config",
                          str(overlay)], capture_output=True, text=True)
    assert run.returncode != 0 and "Traceback" not in run.stderr
    assert run.stderr.strip().count("\n") == 0 and "world.split: 'rooms' is not one of" in run.stderr
    assert not (tmp_path / "w").exists()
