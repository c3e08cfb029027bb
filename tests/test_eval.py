"""Tests for panogenpp.eval: hand-computed metrics on a hand-made graph, the submission format,
the sanity agents and the evaluator CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from panogenpp import eval as ev
from panogenpp.errors import PanogenError
from panogenpp.mp3d import ScanGraph, Viewpoint, load_connectivity, write_connectivity, write_r2r, write_scans

SCAN = "scanE"
# A line a-b-c-d plus a branch e off b, every edge length exact in floating point:
#   |ab| = 3 (x), |bc| = 4 (y), |cd| = 3 (y), |be| = sqrt(2^2 + 2^2 + 1^2) = 3 (3-D).
# x is excluded: kept, it would shortcut a-d.
POSITIONS = {
    "a": (0.0, 0.0, 0.0),
    "b": (3.0, 0.0, 0.0),
    "c": (3.0, 4.0, 0.0),
    "d": (3.0, 7.0, 0.0),
    "e": (5.0, -2.0, 1.0),
    "x": (1.0, 5.0, 0.0),
}
EDGES = {("a", "b"), ("b", "c"), ("c", "d"), ("b", "e"), ("x", "a"), ("x", "d")}
IDS = list(POSITIONS)
# Shortest distances used below: d(a,c)=7, d(a,d)=10, d(a,e)=6, d(b,d)=7, d(e,c)=7, d(e,d)=10.


def viewpoints():
    out = []
    for vid in IDS:
        x, y, z = POSITIONS[vid]
        flags = tuple((vid, o) in EDGES or (o, vid) in EDGES for o in IDS)
        out.append(Viewpoint(image_id=vid, pose=(1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1),
                             included=vid != "x", visible=flags, unobstructed=flags, height=1.5))
    return out


@pytest.fixture(scope="module")
def conn(tmp_path_factory):
    folder = tmp_path_factory.mktemp("connectivity")
    write_connectivity(folder / f"{SCAN}_connectivity.json", viewpoints())
    write_scans(folder / "scans.txt", [SCAN])
    return folder


@pytest.fixture(scope="module")
def g(conn):
    return ScanGraph(load_connectivity(conn / f"{SCAN}_connectivity.json"), scan=SCAN)


def ep(path, **extra):
    return {"scan": SCAN, "path": list(path), "instr_id": "1_0", "heading": 0.0, **extra}


LINE = ep("abcd")  # s = a, g = d, d(s, g) = 10


def test_graph_is_as_drawn(g):
    assert g.distance("a", "d") == 10.0 and g.distance("b", "e") == 3.0 and g.distance("a", "e") == 6.0
    assert "x" not in g.viewpoints


def test_trajectory_length_counts_revisits_and_exact_three_metres(g):
    # P = a b e b c: TL = 3 + 3 + 3 + 4 = 13; NE = d(c, d) = 3.0 exactly.
    m = ev.score_episode(g, list("abebc"), LINE)
    assert m["TL"] == 13.0 and m["NE"] == 3.0
    assert m["SR"] == 0.0  # 3.0 < 3.0 is false
    assert m["OSR"] == 0.0  # nearest visited node is c, also exactly 3.0
    assert m["SPL"] == 0.0 and m["SPL_ref"] == 0.0
    assert m["SDTW"] > 0.0 and m["SDTW"] == m["nDTW"]  # 3.0 <= 3.0
    assert m["steps"] == 4


def test_hand_computed_dtw(g):
    # P = a b c, R = a b c d. Cost rows (d to a, b, c, d): a [0 3 7 10], b [3 0 4 7], c [7 4 0 3].
    # D row a: 0 3 10 20; row b: 3 0 4 11; row c: 10 4 0 3  -> DTW = 3.
    m = ev.score_episode(g, list("abc"), LINE)
    assert m["DTW"] == 3.0
    assert m["nDTW"] == pytest.approx(math.exp(-3.0 / (3.0 * 4)))
    assert m["SDTW"] == pytest.approx(math.exp(-0.25))  # NE = 3.0 <= 3.0
    assert m["SR"] == 0.0
    # GP = d(a, d) - d(c, d) = 10 - 3 = 7
    assert m["GP"] == 7.0


def test_identical_paths(g):
    m = ev.score_episode(g, list("abcd"), LINE)
    assert m["nDTW"] == 1.0 and m["SDTW"] == 1.0 and m["CLS"] == 1.0
    assert m["SR"] == 1.0 and m["SPL"] == 1.0 and m["SPL_ref"] == 1.0 and m["NE"] == 0.0
    assert m["TL"] == 10.0 and m["GP"] == 10.0


def test_oracle_success_without_success(g):
    # P = a b c d c b: reaches d (OE = 0) but ends at b: NE = d(b, d) = 7.
    m = ev.score_episode(g, list("abcdcb"), LINE)
    assert m["OSR"] == 1.0 and m["OE"] == 0.0 and m["SR"] == 0.0 and m["NE"] == 7.0
    assert m["TL"] == 3 + 4 + 3 + 3 + 4
    assert m["SDTW"] == 0.0


def test_spl_official_and_reference_differ(g):
    # R4R-like reference a b e b c: L(R) = 3 + 3 + 3 + 4 = 13, but d(s, g) = d(a, c) = 7.
    # P = a b e b c d c: TL = 13 + 3 + 3 = 19, ends at the goal c.
    m = ev.score_episode(g, list("abebcdc"), ep("abebc"))
    assert m["SR"] == 1.0 and m["TL"] == 19.0
    assert m["SPL"] == pytest.approx(7 / 19)  # official: 7 / max(19, 7)
    assert m["SPL_ref"] == pytest.approx(13 / 19)  # DUET: 13 / max(19, 13)
    # The oracle (a b c, TL 7) is perfect on both: 7/7 and 13/max(7, 13).
    o = ev.score_episode(g, list("abc"), ep("abebc"))
    assert o["SPL"] == 1.0 and o["SPL_ref"] == 1.0


def test_cls_hand_computed(g):
    # P = a b c, R = a b c d: PC = (1 + 1 + 1 + e^-1) / 4; L(R) = 10, L(P) = 7.
    pc = (3 + math.exp(-1)) / 4
    expected = pc * 10
    ls = expected / (expected + abs(expected - 7))
    assert ev.cls(g, list("abc"), list("abcd")) == pytest.approx(pc * ls)


def test_cls_single_node_paths(g):
    # P = a only (L = 0), R = a b c d: PC = (1 + e^-1 + e^-7/3 + e^-10/3) / 4,
    # LS = 10 PC / (10 PC + 10 PC) = 1/2.
    pc = (1 + math.exp(-1) + math.exp(-7 / 3) + math.exp(-10 / 3)) / 4
    assert ev.cls(g, ["a"], list("abcd")) == pytest.approx(pc / 2)
    # Both single nodes: PC L(R) = 0 = L(P) would be 0/0; LS = 1 so CLS = PC.
    assert ev.cls(g, ["a"], ["a"]) == 1.0
    assert ev.cls(g, ["b"], ["a"]) == pytest.approx(math.exp(-1))
    # Single-node reference, a moving agent: LS = 0 / (0 + 3) = 0.
    assert ev.cls(g, ["a", "b"], ["a"]) == 0.0
    # A one-point trajectory on a one-node episode scores as a stop at the goal.
    m = ev.score_episode(g, [["a", 0.0, 0.0]], ep("a"))
    assert m["SR"] == 1.0 and m["SPL"] == 1.0 and m["TL"] == 0.0 and m["nDTW"] == 1.0 and m["CLS"] == 1.0


def test_goal_progress_with_several_end_panos(g):
    # Ends {c, e}: start distance min(d(a,c)=7, d(a,e)=6) = 6, final (d) min(d(d,c)=3, d(d,e)=10) = 3.
    m = ev.score_episode(g, list("abcd"), ep("abc", end_panos=["c", "e"]))
    assert m["GP"] == 6.0 - 3.0
    # Without end_panos: d(a, c) - d(d, c) = 7 - 3 = 4.
    assert ev.score_episode(g, list("abcd"), ep("abc"))["GP"] == 4.0


def test_path_expansion(g):
    assert ev.expand_path(g, ["a", "d"]) == list("abcd")
    assert ev.expand_path(g, ["a", "e", "d"]) == list("abebcd")
    assert ev.expand_path(g, [["a", 0, 0], ["a", 1.0, 0], ["b", 0, 0], ["b", 2.0, 0]]) == ["a", "b"]
    # A jump a -> d counts its intermediate nodes: identical to walking a b c d.
    assert ev.score_episode(g, ["a", "d"], LINE) == ev.score_episode(g, list("abcd"), LINE)
    # a -> e -> d: TL = 6 + 10 = 16; visiting b, c on the way.
    m = ev.score_episode(g, ["a", "e", "d"], LINE)
    assert m["TL"] == 16.0 and m["steps"] == 5
    # Without expansion DTW would align e with the reference; with it b is visited twice:
    # P = a b e b c d vs R = a b c d: only e costs (min d(e, .) = 3) -> DTW = 3.
    assert m["DTW"] == 3.0


def test_trajectory_must_start_at_the_start(g):
    with pytest.raises(PanogenError, match="not at the episode's start"):
        ev.score_episode(g, list("bcd"), LINE)


def test_aggregate_and_score_predictions(g):
    episodes = [ep("abcd", instr_id="1_0"), ep("abc", instr_id="2_0")]
    preds = [{"instr_id": "1_0", "trajectory": ev.oracle(g, episodes[0])},
             {"instr_id": "2_0", "trajectory": [["a", 0, 0], ["b", 0, 0]]}]
    rows = ev.score_predictions(preds, episodes, {SCAN: g})
    assert [r["instr_id"] for r in rows] == ["1_0", "2_0"]
    s = ev.aggregate(rows)
    # Episode 2: P = a b, goal c: NE = 4, TL = 3, SR 0, GP = 7 - 4 = 3.
    assert s["n"] == 2 and s["SR"] == 50.0 and s["SPL"] == 50.0 and s["spl"] == "official"
    assert s["TL"] == (10 + 3) / 2 and s["NE"] == (0 + 4) / 2 and s["GP"] == (10 + 3) / 2
    assert s["nDTW"] == pytest.approx(100 * (1 + rows[1]["nDTW"]) / 2)
    assert ev.aggregate(rows, "reference")["spl"] == "reference"
    with pytest.raises(PanogenError, match="no prediction"):
        ev.score_predictions(preds[:1], episodes, {SCAN: g})
    assert len(ev.score_predictions(preds[:1], episodes, {SCAN: g}, allow_missing=True)) == 1
    with pytest.raises(PanogenError, match="not in the annotations"):
        ev.score_predictions(preds + [{"instr_id": "9_0", "trajectory": [["a", 0, 0]]}], episodes, {SCAN: g})


def test_agents(g):
    o = ev.oracle(g, ep("abcd", heading=1.0))
    # First point keeps the start heading; a->b heads +x (pi/2), b->c and c->d head +y (0).
    assert o == [["a", 1.0, 0.0], ["b", math.pi / 2, 0.0], ["c", 0.0, 0.0], ["d", 0.0, 0.0]]
    back = ev.trajectory_from_path(g, list("cba"))
    assert back[1][1] == pytest.approx(math.pi) and back[2][1] == pytest.approx(3 * math.pi / 2)
    walk = ev.random_walk(g, "a", 5, np.random.default_rng(0))
    nodes = [p[0] for p in walk]
    assert len(walk) == 6 and nodes[0] == "a" and nodes[1] == "b"  # a has one neighbour
    assert all(g.graph.has_edge(u, v) for u, v in zip(nodes, nodes[1:]))
    assert walk == ev.random_walk(g, "a", 5, np.random.default_rng(0))
    preds = ev.agent_predictions([ep("abcd")], {SCAN: g}, "random", seed=3)
    assert len(preds[0]["trajectory"]) == 4  # default: the reference's 3 edges


# --------------------------------------------------------------------------- files and the CLI


def r2r_item(path_id, path, **extra):
    return {"distance": 1.0, "scan": SCAN, "path_id": path_id, "path": list(path), "heading": 0.5,
            "instructions": ["go", "walk"], **extra}


@pytest.fixture
def files(tmp_path, conn):
    ann = tmp_path / "R2R_val_tiny.json"
    write_r2r(ann, [r2r_item(1, "abcd"), r2r_item(2, "ebc"), r2r_item(3, "dcba")])
    return ann


def cli(capsys, *args):
    try:
        ev.main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_submission_round_trip(tmp_path, files, conn):
    episodes = ev.load_episodes(files, conn)
    preds = ev.agent_predictions(episodes, conn, "oracle")
    ev.write_submission(tmp_path / "p.json", preds)
    assert ev.load_predictions(tmp_path / "p.json", episodes, conn) == preds
    assert json.loads((tmp_path / "p.json").read_text())[0] == {
        "instr_id": "1_0", "trajectory": [["a", 0.5, 0.0], ["b", math.pi / 2, 0.0], ["c", 0.0, 0.0], ["d", 0.0, 0.0]]}


def test_cli_oracle_and_random(tmp_path, files, conn, capsys):
    episodes = ev.load_episodes(files, conn)
    ev.write_submission(tmp_path / "oracle.json", ev.agent_predictions(episodes, conn, "oracle"))
    ev.write_submission(tmp_path / "random.json", ev.agent_predictions(episodes, conn, "random", seed=0))
    code, out, err = cli(capsys, "--predictions", tmp_path / "oracle.json", "--annotations", files,
                         "--connectivity", conn, "--out", tmp_path / "m.csv", "--per-episode", tmp_path / "e.csv")
    assert code == 0 and err == ""
    header, line = out.strip().splitlines()
    assert "SPL[official]" in header and line.split()[:2] == ["R2R_val_tiny", "6"]
    table = pd.read_csv(tmp_path / "m.csv")
    assert table.loc[0, "SR"] == 100.0 and table.loc[0, "SPL"] == 100.0 and table.loc[0, "spl"] == "official"
    assert table.loc[0, "nDTW"] == 100.0 and table.loc[0, "CLS"] == 100.0
    per = pd.read_csv(tmp_path / "e.csv")
    assert len(per) == 6 and set(per["SR"]) == {1.0}
    code, out, _ = cli(capsys, "--predictions", tmp_path / "random.json", "--annotations", files,
                       "--connectivity", conn, "--out", tmp_path / "r.csv", "--spl", "reference")
    assert code == 0 and "SPL[reference]" in out
    rand = pd.read_csv(tmp_path / "r.csv").loc[0]
    assert rand["SR"] < 100.0 and rand["SPL"] < 100.0 and rand["nDTW"] < 100.0


def test_cli_subprocess_bad_input_is_one_line(tmp_path, files, conn):
    (tmp_path / "p.json").write_text(json.dumps([{"trajectory": [["a", 0, 0]]}]))
    run = subprocess.run([sys.executable, "-m", "panogenpp.eval", "--predictions", str(tmp_path / "p.json"),
                          "--annotations", str(files), "--connectivity", str(conn)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert run.stderr.count("\n") == 1 and "p.json: item 0: missing field 'instr_id'" in run.stderr


GOOD = [["a", 0.5, 0.0], ["b", 0.0, 0.0]]


@pytest.mark.parametrize("preds, expected", [
    ([{"trajectory": GOOD}], "item 0: missing field 'instr_id'"),
    ([{"instr_id": "77_0", "trajectory": GOOD}], "item 0 (instr_id '77_0'): field 'instr_id' is not an episode"),
    ([{"instr_id": "1_0", "trajectory": "ab"}], "item 0 (instr_id '1_0'): field 'trajectory' must be a list"),
    ([{"instr_id": "1_0", "trajectory": [["a", "0", 0]]}],
     "field 'trajectory'[0][1] (heading) must be a finite number in radians (got string '0')"),
    ([{"instr_id": "1_0", "trajectory": [["a", 0, 0], ["b", 0.5, None]]}],
     "field 'trajectory'[1][2] (elevation) must be a finite number in radians (got None)"),
    ([{"instr_id": "1_0", "trajectory": [["a", 0, 0], [3, 0.5, 0]]}],
     "field 'trajectory'[1][0] (viewpoint id) must be a string (got 3)"),
    ([{"instr_id": "1_0", "trajectory": [["a", 0]]}], "field 'trajectory'[0] must be [viewpoint id"),
    ([{"instr_id": "1_0", "trajectory": [["a", 0, 0], ["x", 0, 0]]}],
     "'trajectory'[1] viewpoint 'x' is not a navigable"),
    ([{"instr_id": "1_0", "trajectory": []}], "item 0 (instr_id '1_0'): field 'trajectory' is empty"),
    ([{"instr_id": "1_0", "trajectory": GOOD}, {"instr_id": "1_0", "trajectory": GOOD}],
     "item 1 (instr_id '1_0'): field 'instr_id' duplicates item 0"),
    ([{"instr_id": "1_0", "trajectory": [["b", 0, 0]]}],
     "field 'trajectory'[0] is at 'b', not at the episode's start 'a'"),
    ({"1_0": GOOD}, "top level must be a JSON list"),
    ([{"instr_id": 10, "trajectory": GOOD}], "field 'instr_id' must be a string"),
])
def test_bad_predictions_are_one_line_errors(tmp_path, files, conn, capsys, preds, expected):
    path = tmp_path / "preds.json"
    path.write_text(json.dumps(preds))
    code, out, err = cli(capsys, "--predictions", path, "--annotations", files, "--connectivity", conn,
                         "--allow-missing")
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith("panogenpp: error: ") and str(path) in err
    assert expected in err


def test_missing_episodes_and_bad_annotations(tmp_path, files, conn, capsys):
    path = tmp_path / "preds.json"
    ev.write_submission(path, [{"instr_id": "1_0", "trajectory": GOOD}])
    code, _, err = cli(capsys, "--predictions", path, "--annotations", files, "--connectivity", conn)
    assert code == 1 and f"{files}: 5 of 6 episodes have no prediction" in err and err.count("\n") == 1
    code, out, _ = cli(capsys, "--predictions", path, "--annotations", files, "--connectivity", conn,
                       "--allow-missing")
    assert code == 0 and out.splitlines()[1].split()[1] == "1"
    bad = tmp_path / "R2R_bad.json"
    write_r2r(bad, [r2r_item(1, "abx")])
    code, _, err = cli(capsys, "--predictions", path, "--annotations", bad, "--connectivity", conn)
    assert code == 1 and f"{bad}: item 0: field 'path'[2] 'x' is not an included viewpoint" in err
    write_r2r(bad, [r2r_item(1, "ab"), r2r_item(1, "ba")])
    code, _, err = cli(capsys, "--predictions", path, "--annotations", bad, "--connectivity", conn)
    assert code == 1 and f"{bad}: item 1: field 'path_id' 1 repeats item 0" in err
    (tmp_path / "broken.json").write_text("[{")
    code, _, err = cli(capsys, "--predictions", tmp_path / "broken.json", "--annotations", files,
                       "--connectivity", conn)
    assert code == 1 and "broken.json: not valid JSON" in err and err.count("\n") == 1


def test_annotations_without_items_are_named_not_the_predictions(tmp_path, files, conn, capsys):
    empty = tmp_path / "R2R_val_empty.json"
    empty.write_text("[]")
    preds = tmp_path / "preds.json"
    ev.write_submission(preds, [{"instr_id": "1_0", "trajectory": GOOD}])
    code, out, err = cli(capsys, "--predictions", preds, "--annotations", files, empty, "--connectivity", conn)
    assert code == 1 and out == "" and err.count("\n") == 1
    assert err.startswith(f"panogenpp: error: {empty}: no episodes (an empty list of items)") and str(preds) not in err


@pytest.mark.parametrize("item, message", [
    (r2r_item(4, "acd"), "item 1: field 'path'[1] 'c' is not a neighbour of 'path'[0] 'a' in scan scanE"),
    (r2r_item(1, "ebc"), "item 1: field 'path_id' 1 repeats item 0"),
    (r2r_item(4, "ebc", distance=-1.0), "item 1: field 'distance' must be a length in metres (not negative)"),
    (r2r_item(4, "ebc", instructions=["go", "  "]), "item 1: field 'instructions[1]' must be a non-blank string"),
])
def test_annotations_the_loader_rejects(tmp_path, conn, item, message):
    ann = tmp_path / "R2R_val_bad.json"
    write_r2r(ann, [r2r_item(1, "abcd"), item])
    with pytest.raises(PanogenError) as excinfo:
        ev.load_episodes(ann, conn)
    assert str(excinfo.value).startswith(f"{ann}: {message}") and "\n" not in str(excinfo.value)


# --------------------------------------------------------------------------- CVDN / NDH


def ndh_item(inst_idx, start, ends, player=None, **extra):
    """An NDH item in the layout of CVDN's tasks/NDH/data/README.md; without `player` a test-split
    item (no end_panos, planner_path, player_path, game_idx)."""
    item = {"inst_idx": inst_idx, "scan": SCAN, "target": "plant", "nav_camera": [],
            "start_pano": {"heading": 1.0, "elevation": 0.0, "pano": start}, "nav_history": [start],
            "dialog_history": [{"nav_idx": 0, "role": "navigator", "message": "where to?"},
                               {"nav_idx": 0, "role": "oracle", "message": "past the kitchen"}], **extra}
    if player is not None:
        item.update(game_idx=inst_idx, end_panos=list(ends), player_path=list(player), planner_path=list(player)[:2])
    return item


@pytest.mark.parametrize("walk, expected", [
    # E = {c, e}: d_E(a) = min(7, 6) = 6. a-b-c-d: TL 10, ends at d (d_E = 3), passed c.
    ("abcd", {"TL": 10.0, "NE": 3.0, "OE": 0.0, "SR": 0.0, "OSR": 1.0, "SPL": 0.0, "GP": 3.0}),
    # a-b-e: TL 6, ends in E: SPL = 6 / max(6, 6, 0.01) = 1.
    ("abe", {"TL": 6.0, "NE": 0.0, "OE": 0.0, "SR": 1.0, "OSR": 1.0, "SPL": 1.0, "GP": 6.0}),
    # a-b-c: TL 7, ends in E (c): SPL = 6 / 7; GP = 6 - 0.
    ("abc", {"TL": 7.0, "NE": 0.0, "OE": 0.0, "SR": 1.0, "OSR": 1.0, "SPL": 6.0 / 7.0, "GP": 6.0}),
    # staying at a: TL 0, d_E 6 throughout: GP 0.
    ("a", {"TL": 0.0, "NE": 6.0, "OE": 6.0, "SR": 0.0, "OSR": 0.0, "SPL": 0.0, "GP": 0.0}),
])
def test_ndh_metrics_are_the_regions(g, walk, expected):
    """FORMATS.md's CVDN definitions: SR/OSR by membership of the end region, not within 3 m of a
    goal (a-b-c-d ends 3 m from c but not in E), GP and SPL by d_E."""
    from panogenpp.mp3d import ndh_episodes

    (episode,) = ndh_episodes([ndh_item(5, "a", "ce", player="abc")])
    assert episode["instr_id"] == "5" and episode["path"] == list("abc") and episode["heading"] == 1.0
    m = ev.score_episode(g, list(walk), episode)
    assert {k: m[k] for k in expected} == pytest.approx(expected, abs=1e-12)
    assert m["SPL_ref"] == m["SPL"] and all(math.isnan(m[k]) for k in ("nDTW", "SDTW", "CLS", "DTW"))
    # membership, not a radius: within 5 m of E (a-b-c-d ends 3 m from c) is still not in it
    wide = ev.score_episode(g, list(walk), episode, threshold=5.0)
    assert {k: wide[k] for k in expected} == pytest.approx(expected, abs=1e-12)


def test_ndh_files_are_read_validated_and_scored(tmp_path, conn, capsys):
    ann = tmp_path / "NDH_val_unseen.json"
    write_r2r(ann, [ndh_item(5, "a", "ce", player="abc"), ndh_item(6, "e", "d", player="eb")])
    episodes = ev.load_episodes(ann, conn)
    assert [(e["instr_id"], e["path"]) for e in episodes] == [("5", list("abc")), ("6", ["e", "b"])]
    preds = tmp_path / "preds.json"
    ev.write_submission(preds, [{"instr_id": "5", "trajectory": [["a", 0, 0], ["b", 0, 0], ["e", 0, 0]]},
                                {"instr_id": "6", "trajectory": [["e", 0, 0], ["b", 0, 0]]}])
    summaries, rows = ev.evaluate_files(preds, [ann], conn)
    # item 6: E = {d}, d_E(e) = 10, ends at b (7): GP 3, SR 0
    assert [r["GP"] for r in rows] == [6.0, 3.0] and summaries[0]["SR"] == 50.0 and summaries[0]["GP"] == 4.5
    code, out, _ = cli(capsys, "--predictions", preds, "--annotations", ann, "--connectivity", conn)
    assert code == 0 and out.splitlines()[1].split()[:2] == ["NDH_val_unseen", "2"]


@pytest.mark.parametrize("change, message", [
    ({"end_panos": []}, "item 0: field 'end_panos' must be a non-empty list of viewpoint ids "
                        "(got a list of 0)"),
    ({"end_panos": ["c", "x"]}, "item 0: field 'end_panos'[1] 'x' is not an included viewpoint of scan scanE"),
    ({"planner_path": ["b", "c"]}, "item 0: field 'planner_path' starts at 'b', not at start_pano 'a'"),
    ({"nav_history": ["c", "b"]}, "item 0: field 'nav_history' ends at 'b', not at start_pano 'a'"),
    ({"player_path": None}, "item 0: field 'player_path' must be a non-empty list of viewpoint ids (got None)"),
    ({"start_pano": {"pano": "a", "heading": "north", "elevation": 0}},
     "item 0: field 'start_pano'.heading must be a number (got string 'north')"),
    ({"dialog_history": [{"role": "guide", "message": "hi"}]},
     "item 0: field 'dialog_history'[0] must be an object with role navigator or oracle"),
    ({"inst_idx": "5"}, "item 0: field 'inst_idx' must be an integer"),
    ({"target": ""}, "item 0: field 'target' must be a non-blank string"),
])
def test_bad_ndh_items_are_one_line(tmp_path, conn, capsys, change, message):
    ann = tmp_path / "NDH_val_seen.json"
    write_r2r(ann, [{**ndh_item(5, "a", "ce", player="abc"), **change}])
    preds = tmp_path / "preds.json"
    ev.write_submission(preds, [{"instr_id": "5", "trajectory": [["a", 0, 0]]}])
    code, _, err = cli(capsys, "--predictions", preds, "--annotations", ann, "--connectivity", conn)
    assert code == 1 and err.count("\n") == 1 and f"{ann}: {message}" in err, err


# --------------------------------------------------------------------------- REVERIE

BOXES = {f"{SCAN}_c": {"3": {"name": "plant", "visible_pos": [12], "bbox2d": [[1, 2, 3, 4]]}},
         f"{SCAN}_d": {"3": {"name": "plant", "visible_pos": [14, 15], "bbox2d": [[1, 2, 3, 4], [5, 6, 7, 8]]},
                       "9": {"name": "lamp", "visible_pos": [3], "bbox2d": [[0, 0, 1, 1]]}},
         f"{SCAN}_e": {"3": {"name": "plant", "visible_pos": [], "bbox2d": []}}}  # farther than 3 m: not boxed


@pytest.fixture
def reverie(tmp_path):
    folder = tmp_path / "REVERIE"
    folder.mkdir()
    write_r2r(folder / "REVERIE_val_unseen.json", [r2r_item(4, "abc", objId=3, id="4_3")])
    (folder / "BBoxes.json").write_text(json.dumps(BOXES))
    return folder / "REVERIE_val_unseen.json"


@pytest.mark.parametrize("walk, obj, expected", [
    # V = {c, d} (e's box is empty); L(R) = d(a,b) + d(b,c) = 7.
    ("abcd", 3, {"TL": 10.0, "SR": 1.0, "OSR": 1.0, "SPL": 0.7, "RGS": 1.0, "RGSPL": 0.7}),
    ("abe", 9, {"TL": 6.0, "SR": 0.0, "OSR": 0.0, "SPL": 0.0, "RGS": 0.0, "RGSPL": 0.0}),
    ("abc", "3", {"TL": 7.0, "SR": 1.0, "OSR": 1.0, "SPL": 1.0, "RGS": 1.0, "RGSPL": 1.0}),
    # RGS is the object alone (FORMATS.md), so a right guess short of the goal keeps its RGSPL
    ("ab", 3, {"TL": 3.0, "SR": 0.0, "OSR": 0.0, "SPL": 0.0, "RGS": 1.0, "RGSPL": 1.0}),
])
def test_reverie_metrics_by_hand(reverie, conn, g, walk, obj, expected):
    episodes = ev.load_episodes(reverie, conn)
    assert [(e["instr_id"], e["visible_from"]) for e in episodes] == [("4_3_0", ["c", "d"]), ("4_3_1", ["c", "d"])]
    m = ev.score_episode(g, list(walk), episodes[0], pred_objid=obj)
    assert {k: m[k] for k in expected} == pytest.approx(expected, abs=1e-12)
    assert m["SPL_ref"] == m["SPL"]


def test_reverie_files_are_scored_with_grounding_and_checked(reverie, conn, tmp_path, capsys):
    preds = tmp_path / "preds.json"
    ev.write_submission(preds, [{"instr_id": "4_3_0",
                                 "trajectory": [["a", 0, 0], ["b", 0, 0], ["c", 0, 0]], "pred_objid": 3},
                                {"instr_id": "4_3_1", "trajectory": [["a", 0, 0], ["b", 0, 0]], "pred_objid": 9}])
    summaries, _ = ev.evaluate_files(preds, [reverie], conn)
    assert summaries[0]["SR"] == 50.0 and summaries[0]["RGS"] == 50.0 and summaries[0]["RGSPL"] == 50.0
    code, out, _ = cli(capsys, "--predictions", preds, "--annotations", reverie, "--connectivity", conn,
                       "--out", tmp_path / "m.csv")
    header, row = out.splitlines()[:2]
    assert code == 0 and header.split()[-2:] == ["RGS", "RGSPL"] and row.split()[-2:] == ["50.00", "50.00"]
    table = pd.read_csv(tmp_path / "m.csv")
    assert list(table[["RGS", "RGSPL"]].iloc[0]) == [50.0, 50.0]
    # a prediction without pred_objid, an objId in no box: one line each
    ev.write_submission(preds, [{"instr_id": "4_3_0", "trajectory": [["a", 0, 0]]},
                                {"instr_id": "4_3_1", "trajectory": [["a", 0, 0]], "pred_objid": 3}])
    code, _, err = cli(capsys, "--predictions", preds, "--annotations", reverie, "--connectivity", conn)
    assert code == 1 and err.count("\n") == 1 and "item 0 (instr_id '4_3_0'): missing field 'pred_objid'" in err
    write_r2r(reverie, [r2r_item(4, "abc", objId=7)])
    code, _, err = cli(capsys, "--predictions", preds, "--annotations", reverie, "--connectivity", conn)
    assert code == 1 and err.count("\n") == 1 and (f"{reverie}: item 0: field 'objId' 7 is visible from no viewpoint "
                                                   f"of scan {SCAN} in the box file") in err


def test_write_submission_validates(tmp_path):
    with pytest.raises(PanogenError, match=r"item 0 \(instr_id '1_0'\): field 'trajectory' is empty"):
        ev.write_submission(tmp_path / "s.json", [{"instr_id": "1_0", "trajectory": []}])
    ev.write_submission(tmp_path / "s.json", {"1_0": [("a", np.float64(0.5), 0)]})
    assert json.loads((tmp_path / "s.json").read_text()) == [{"instr_id": "1_0", "trajectory": [["a", 0.5, 0.0]]}]


def test_evaluate_agent_scores_val_splits_and_writes_the_test_submission(world_dir, tmp_path):
    import json

    import pandas as pd

    from panogenpp.eval import agent_predictions, evaluate_agent

    conn = world_dir / "connectivity"
    ann = {s: world_dir / "annotations" / f"R2R_{s}.json" for s in ("val_seen", "val_unseen", "test")}
    calls = []

    def oracle(path, episodes):
        calls.append(path)
        return agent_predictions(episodes, conn, "oracle")

    out = {k: tmp_path / f"{k}.x" for k in ("scores", "episodes", "submission")}
    summaries = evaluate_agent(oracle, ann, conn, out["scores"], out["episodes"], out["submission"])
    assert calls == list(ann.values())
    scores = pd.read_csv(out["scores"])
    assert list(scores["split"]) == ["val_seen", "val_unseen"]
    assert (scores["SR"] == 100.0).all() and (scores["NE"] == 0.0).all()
    assert [s["split"] for s in summaries] == ["val_seen", "val_unseen"]
    sub = json.loads(out["submission"].read_text())
    n_test = sum(len(i["instructions"]) for i in json.loads(ann["test"].read_text()))
    assert len(sub) == n_test and all(item["instr_id"].count("_") == 1 for item in sub)
    assert len(pd.read_csv(out["episodes"])) == scores["n"].sum()


def test_evaluate_agent_names_an_empty_split_file(world_dir, tmp_path):
    from panogenpp.errors import PanogenError
    from panogenpp.eval import evaluate_agent

    empty = tmp_path / "R4R_val_unseen.json"
    empty.write_text("[]")
    with pytest.raises(PanogenError, match=r"R4R_val_unseen.json: no episodes"):
        evaluate_agent(lambda path, eps: [], {"val_unseen": empty}, world_dir / "connectivity",
                       tmp_path / "s.csv", tmp_path / "e.csv", tmp_path / "sub.json")
    assert not (tmp_path / "s.csv").exists()
