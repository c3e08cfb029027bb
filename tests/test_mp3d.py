"""Tests for panogenpp.mp3d against hand-computed graphs and files."""

from __future__ import annotations

import json
import math
import os

import networkx as nx
import numpy as np
import pytest

from panogenpp import mp3d
from panogenpp.errors import PanogenError
from panogenpp.mp3d import (
    ScanGraph,
    Viewpoint,
    expand_episodes,
    load_connectivity,
    load_graph,
    load_r2r,
    load_scans,
    write_connectivity,
    write_r2r,
    write_scans,
)

SCAN = "scanA"
# Ids and positions; "x" is excluded and would shortcut a-c if it were kept.
POSITIONS = {
    "a": (0.0, 0.0, 0.0),
    "b": (3.0, 0.0, 0.0),
    "c": (3.0, 4.0, 0.0),
    "d": (10.0, 10.0, 0.0),
    "x": (1.0, 1.0, 0.0),
}
IDS = list(POSITIONS)
INCLUDED = {"a": True, "b": True, "c": True, "d": True, "x": False}
# Directed flags: a<->b both ways, b->c only (c->b unset), x<->a and x<->c, d isolated.
UNOBSTRUCTED = {("a", "b"), ("b", "a"), ("b", "c"), ("x", "a"), ("a", "x"), ("x", "c"), ("c", "x")}


def pose_for(pos, yaw_deg=0.0):
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return [c, -s, 0.0, pos[0], s, c, 0.0, pos[1], 0.0, 0.0, 1.0, pos[2], 0.0, 0.0, 0.0, 1.0]


def entries():
    return [
        {
            "image_id": vid,
            "pose": pose_for(POSITIONS[vid]),
            "included": INCLUDED[vid],
            "visible": [(vid, other) in UNOBSTRUCTED or vid == other for other in IDS],
            "unobstructed": [(vid, other) in UNOBSTRUCTED for other in IDS],
            "height": 1.5,
        }
        for vid in IDS
    ]


def write_entries(path, data):
    path.write_text(json.dumps(data))
    return path


@pytest.fixture
def conn_file(tmp_path):
    return write_entries(tmp_path / f"{SCAN}_connectivity.json", entries())


@pytest.fixture
def graph(conn_file):
    return ScanGraph(load_connectivity(conn_file), scan=SCAN)


def assert_one_line_error(excinfo, *parts):
    message = str(excinfo.value)
    assert "\n" not in message
    for part in parts:
        assert part in message, (part, message)


# --------------------------------------------------------------------------- viewpoint, graph


def test_viewpoint_position_and_rotation():
    vp = Viewpoint("a", tuple(pose_for((1.0, 2.0, 3.0), yaw_deg=90.0)), True, (True,), (False,), 1.5)
    np.testing.assert_allclose(vp.position, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(vp.rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert vp.position.shape == (3,) and vp.rotation.shape == (3, 3)


def test_graph_nodes_edges_and_weights(graph):
    assert graph.scan == SCAN
    assert graph.nodes == ["a", "b", "c", "d"]
    assert set(graph.viewpoints) == {"a", "b", "c", "d"}
    assert set(graph.positions) == {"a", "b", "c", "d"}
    np.testing.assert_allclose(graph.positions["c"], [3.0, 4.0, 0.0])
    edges = {frozenset(e): w for *e, w in graph.graph.edges(data="weight")}
    assert edges == {frozenset("ab"): 3.0, frozenset("bc"): 4.0}


def test_excluded_node_and_its_edges_are_dropped(graph):
    assert "x" not in graph.graph
    assert "x" not in graph.nodes and "x" not in graph.viewpoints and "x" not in graph.positions
    # Through x, a-c would be about 1.41 + 3.61; without it the only route is a-b-c.
    assert graph.distance("a", "c") == 7.0


def test_edge_from_one_direction_flag(graph):
    assert graph.graph.has_edge("b", "c") and graph.graph.has_edge("c", "b")
    assert graph.neighbours("c") == ["b"]
    assert graph.neighbours("b") == ["a", "c"]
    assert graph.neighbours("d") == []


def test_distances_and_paths(graph):
    assert graph.distance("a", "b") == 3.0
    assert graph.distance("c", "a") == 7.0
    assert graph.distance("b", "b") == 0.0
    assert graph.path("a", "c") == ["a", "b", "c"]
    assert graph.path("c", "a") == ["c", "b", "a"]
    assert graph.path("a", "a") == ["a"]
    assert graph.distance("a", "d") == math.inf
    with pytest.raises(PanogenError) as excinfo:
        graph.path("a", "d")
    assert_one_line_error(excinfo, SCAN, "'a'", "'d'")


def test_path_length(graph):
    assert graph.path_length(["a", "b", "c"]) == 7.0
    assert graph.path_length(["a", "b", "c", "b"]) == 11.0  # revisits count
    assert graph.path_length(["a", "c"]) == 7.0  # non-adjacent step: shortest distance
    assert graph.path_length(["a"]) == 0.0
    assert graph.path_length([]) == 0.0
    assert graph.path_length(["a", "d"]) == math.inf


def test_is_connected(graph, tmp_path):
    assert not graph.is_connected()
    # Without the isolated d (and its column of flags) the rest is one component.
    keep = [i for i, vid in enumerate(IDS) if vid != "d"]
    data = [entries()[i] for i in keep]
    for entry in data:
        entry["visible"] = [entry["visible"][i] for i in keep]
        entry["unobstructed"] = [entry["unobstructed"][i] for i in keep]
    vps = load_connectivity(write_entries(tmp_path / "nod_connectivity.json", data))
    assert ScanGraph(vps, scan=SCAN).is_connected()
    assert not ScanGraph([], scan=SCAN).is_connected()


@pytest.mark.parametrize("call", ["distance", "path"])
@pytest.mark.parametrize("u, v, unknown", [("zz", "a", "zz"), ("a", "zz", "zz"), ("x", "a", "x")])
def test_unknown_node_raises(graph, call, u, v, unknown):
    with pytest.raises(PanogenError) as excinfo:
        getattr(graph, call)(u, v)
    assert_one_line_error(excinfo, SCAN, repr(unknown))


def test_all_pairs_computed_once_lazily(conn_file, monkeypatch):
    calls = []
    real = nx.all_pairs_dijkstra

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(mp3d.nx, "all_pairs_dijkstra", counting)
    fresh = ScanGraph(load_connectivity(conn_file), scan=SCAN)
    assert calls == []
    fresh.distance("a", "c")
    fresh.path("a", "c")
    fresh.distance("b", "a")
    assert calls == [1]


def test_graph_rejects_wrong_flag_count():
    vp = Viewpoint("a", tuple(pose_for((0, 0, 0))), True, (True, False), (False, False), 1.5)
    with pytest.raises(PanogenError) as excinfo:
        ScanGraph([vp], scan=SCAN)
    assert_one_line_error(excinfo, SCAN, "unobstructed")


# --------------------------------------------------------------------------- connectivity files


def test_connectivity_round_trip_and_deterministic_bytes(conn_file, tmp_path):
    vps = load_connectivity(conn_file)
    assert [vp.image_id for vp in vps] == IDS
    assert vps[4].included is False and vps[1].unobstructed == (True, False, True, False, False)
    out1, out2 = tmp_path / "o1.json", tmp_path / "o2.json"
    write_connectivity(out1, vps)
    write_connectivity(out2, load_connectivity(out1))
    assert load_connectivity(out1) == vps
    assert out1.read_bytes() == out2.read_bytes()
    written = json.loads(out1.read_text())
    assert list(written[0]) == ["image_id", "pose", "included", "visible", "unobstructed", "height"]
    assert written[0]["pose"] == [float(x) for x in pose_for(POSITIONS["a"])]
    assert all(isinstance(x, float) for x in written[0]["pose"])


def test_connectivity_integer_numbers_and_extra_keys(tmp_path):
    data = entries()
    data[0]["pose"] = [int(x) for x in data[0]["pose"]]
    data[0]["height"] = 2
    data[0]["extra"] = {"anything": 1}
    vps = load_connectivity(write_entries(tmp_path / "s_connectivity.json", data))
    assert vps[0].height == 2.0 and isinstance(vps[0].height, float)
    assert all(isinstance(x, float) for x in vps[0].pose)


def _set(index, key, value):
    def mutate(data):
        data[index][key] = value
        return data

    return mutate


def _drop(index, key):
    def mutate(data):
        del data[index][key]
        return data

    return mutate


BAD_CONNECTIVITY = {
    "entry_not_object": (lambda d: d[:1] + [5] + d[2:], "entry 1"),
    "pose_short": (_set(3, "pose", [0.0] * 12), "'pose'"),
    "pose_not_list": (_set(0, "pose", "identity"), "'pose'"),
    "pose_string_element": (_set(0, "pose", ["1"] + [0.0] * 15), "'pose[0]'"),
    "pose_bool_element": (_set(0, "pose", [True] + [0.0] * 15), "'pose[0]'"),
    "included_int": (_set(0, "included", 1), "'included'"),
    "included_string": (_set(0, "included", "true"), "'included'"),
    "visible_int_flag": (_set(2, "visible", [1, 0, 0, 0, 0]), "'visible[0]'"),
    "unobstructed_none_flag": (_set(2, "unobstructed", [None] * 5), "'unobstructed[0]'"),
    "visible_short": (_set(2, "visible", [True] * 4), "'visible'"),
    "unobstructed_long": (_set(2, "unobstructed", [False] * 6), "'unobstructed'"),
    "unobstructed_not_list": (_set(2, "unobstructed", True), "'unobstructed'"),
    "height_string": (_set(0, "height", "1.5"), "'height'"),
    "height_bool": (_set(0, "height", False), "'height'"),
    "image_id_int": (_set(0, "image_id", 7), "'image_id'"),
    "image_id_bad_chars": (_set(0, "image_id", "a_b"), "'image_id'"),
    "image_id_duplicate": (_set(3, "image_id", "b"), "'image_id'"),
    **{f"missing_{key}": (_drop(1, key), f"'{key}'")
       for key in ["image_id", "pose", "included", "visible", "unobstructed", "height"]},
}


@pytest.mark.parametrize("case", sorted(BAD_CONNECTIVITY))
def test_bad_connectivity_entries(tmp_path, case):
    mutate, field = BAD_CONNECTIVITY[case]
    path = write_entries(tmp_path / "bad_connectivity.json", mutate(entries()))
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(path)
    assert_one_line_error(excinfo, "bad_connectivity.json", field, "entry ")


def test_unobstructed_at_its_own_index_is_rejected(tmp_path):
    data = entries()
    data[1]["unobstructed"][1] = True  # b flagged as its own neighbour
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(write_entries(tmp_path / "self_connectivity.json", data))
    assert_one_line_error(excinfo, "self_connectivity.json: entry 1: field 'unobstructed'[1]", "own index", "b")


@pytest.mark.parametrize("data", [[], [{**e, "included": False} for e in entries()]], ids=["empty", "none_included"])
def test_connectivity_without_included_viewpoints_is_rejected(tmp_path, data):
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(write_entries(tmp_path / "bare_connectivity.json", data))
    assert_one_line_error(excinfo, "bare_connectivity.json: no included viewpoint", f"{len(data)} entries")


def test_duplicate_image_id_names_both_entries(tmp_path):
    path = write_entries(tmp_path / "dup_connectivity.json", _set(3, "image_id", "b")(entries()))
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(path)
    assert_one_line_error(excinfo, "entry 3", "entry 1", "'b'")


def test_pose_error_message_matches_documented_form(tmp_path):
    path = write_entries(tmp_path / "abc_connectivity.json", _set(3, "pose", [0.0] * 12)(entries()))
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(path)
    assert_one_line_error(
        excinfo, f"{path}: entry 3: field 'pose' must be a list of 16 numbers", "12", "regenerate"
    )


@pytest.mark.parametrize(
    "text, parts",
    [
        ('[{"image_id": "a",\n  "pose": [1, 2', ["not valid JSON", "line 2", "column"]),
        ("", ["not valid JSON", "line 1", "column 1"]),
        ('{"image_id": "a"}', ["top level", "list"]),
        ("\xff\xfe", ["cannot be read"]),
    ],
)
def test_unreadable_connectivity(tmp_path, text, parts):
    path = tmp_path / "broken_connectivity.json"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(path)
    assert_one_line_error(excinfo, "broken_connectivity.json", *parts)


def test_missing_connectivity_file(tmp_path):
    with pytest.raises(PanogenError) as excinfo:
        load_connectivity(tmp_path / "nope_connectivity.json")
    assert_one_line_error(excinfo, "nope_connectivity.json", "not found")


# --------------------------------------------------------------------------- load_graph cache


def test_load_graph_caches_and_rereads_after_change(tmp_path, conn_file):
    first = load_graph(tmp_path, SCAN)
    assert load_graph(tmp_path, SCAN) is first
    assert load_graph(str(tmp_path), SCAN) is first
    assert first.distance("a", "c") == 7.0

    data = entries()
    data[2]["pose"] = pose_for((3.0, 5.0, 0.0))  # b-c becomes 5.0
    before = conn_file.stat().st_mtime_ns
    write_entries(conn_file, data)
    os.utime(conn_file, ns=(before + 10**9, before + 10**9))
    second = load_graph(tmp_path, SCAN)
    assert second is not first
    assert second.distance("a", "c") == 8.0
    assert load_graph(tmp_path, SCAN) is second


def test_load_graph_bad_scan_and_missing_file(tmp_path):
    with pytest.raises(PanogenError) as excinfo:
        load_graph(tmp_path, "../etc")
    assert_one_line_error(excinfo, "scan id", "'../etc'")
    with pytest.raises(PanogenError) as excinfo:
        load_graph(tmp_path, "absent")
    assert_one_line_error(excinfo, "absent_connectivity.json", "not found")


# --------------------------------------------------------------------------- scans.txt


def test_scans_round_trip(tmp_path):
    path = tmp_path / "scans.txt"
    path.write_text("scanA\n\n  scanB  \n\nscanC")
    assert load_scans(path) == ["scanA", "scanB", "scanC"]
    out1, out2 = tmp_path / "o1.txt", tmp_path / "o2.txt"
    write_scans(out1, load_scans(path))
    write_scans(out2, load_scans(out1))
    assert out1.read_text() == "scanA\nscanB\nscanC\n"
    assert out1.read_bytes() == out2.read_bytes()


@pytest.mark.parametrize(
    "text, parts",
    [("scanA\n\nbad-id\n", ["line 3", "'bad-id'"]), ("scanA\nscanB\nscanA\n", ["line 3", "line 1"])],
)
def test_bad_scans(tmp_path, text, parts):
    path = tmp_path / "scans.txt"
    path.write_text(text)
    with pytest.raises(PanogenError) as excinfo:
        load_scans(path)
    assert_one_line_error(excinfo, "scans.txt", *parts)


def test_missing_scans_and_bad_write(tmp_path):
    with pytest.raises(PanogenError) as excinfo:
        load_scans(tmp_path / "scans.txt")
    assert_one_line_error(excinfo, "scans.txt", "not found")
    with pytest.raises(PanogenError) as excinfo:
        write_scans(tmp_path / "out.txt", ["ok", "not ok"])
    assert_one_line_error(excinfo, "out.txt", "'not ok'")
    assert not (tmp_path / "out.txt").exists()


# --------------------------------------------------------------------------- R2R annotations


def r2r_items():
    return [
        {
            "distance": 7.0,
            "scan": SCAN,
            "path_id": 12,
            "path": ["a", "b", "c"],
            "heading": 1.5,
            "instructions": ["Walk past the café.", "Go to c.", "Stop at c."],
        },
        {
            "distance": 3,
            "scan": "scanB",
            "path_id": 40,
            "path": ["b", "a"],
            "heading": -0.25,
            "instructions": ["Turn around."],
            "end_panos": ["a"],  # CVDN-style extra key is kept
        },
    ]


def write_items(path, data):
    path.write_text(json.dumps(data))
    return path


def test_r2r_round_trip_and_deterministic_bytes(tmp_path):
    src = write_items(tmp_path / "R2R_train.json", r2r_items())
    items = load_r2r(src, scans={"scanA", "scanB"})
    assert items == r2r_items()
    out1, out2 = tmp_path / "o1.json", tmp_path / "o2.json"
    write_r2r(out1, items)
    write_r2r(out2, load_r2r(out1))
    assert load_r2r(out1) == r2r_items()
    assert out1.read_bytes() == out2.read_bytes()
    raw = out1.read_text(encoding="utf-8")
    assert "café" in raw  # ensure_ascii=False
    assert raw.index('"distance"') < raw.index('"scan"') < raw.index('"path_id"')  # not sorted
    assert "\n" not in raw.rstrip("\n")  # indent=None


def test_expand_episodes():
    episodes = expand_episodes(r2r_items())
    assert [e["instr_id"] for e in episodes] == ["12_0", "12_1", "12_2", "40_0"]
    assert [e["instruction"] for e in episodes] == [
        "Walk past the café.", "Go to c.", "Stop at c.", "Turn around."
    ]
    assert all("instructions" not in e for e in episodes)
    assert episodes[1]["path"] == ["a", "b", "c"] and episodes[1]["heading"] == 1.5
    assert episodes[3]["end_panos"] == ["a"] and episodes[3]["scan"] == "scanB"
    episodes[0]["path"].append("d")
    assert episodes[1]["path"] == ["a", "b", "c"]


BAD_R2R = {
    "item_not_object": (lambda d: [d[0], "oops"], "item 1", ""),
    "distance_string": (_set(0, "distance", "7"), "item 0", "'distance'"),
    "distance_bool": (_set(0, "distance", True), "item 0", "'distance'"),
    "heading_none": (_set(1, "heading", None), "item 1", "'heading'"),
    "heading_nan": (_set(1, "heading", float("nan")), "item 1", "'heading'"),
    "scan_int": (_set(0, "scan", 3), "item 0", "'scan'"),
    "scan_bad_chars": (_set(0, "scan", "scan_A"), "item 0", "'scan'"),
    "path_id_string": (_set(0, "path_id", "12"), "item 0", "'path_id'"),
    "path_id_float": (_set(0, "path_id", 12.0), "item 0", "'path_id'"),
    "path_id_bool": (_set(0, "path_id", False), "item 0", "'path_id'"),
    "path_empty": (_set(1, "path", []), "item 1", "'path'"),
    "path_not_list": (_set(1, "path", "a"), "item 1", "'path'"),
    "path_bad_id": (_set(1, "path", ["a", "b/c"]), "item 1", "'path'[1]"),
    "instructions_string": (_set(0, "instructions", "go"), "item 0", "'instructions'"),
    "instructions_element": (_set(0, "instructions", ["go", 3]), "item 0", "'instructions[1]'"),
    "instructions_blank": (_set(0, "instructions", ["go", " \n"]), "item 0", "'instructions[1]' must be a non-blank"),
    "instructions_empty_string": (_set(1, "instructions", [""]), "item 1", "'instructions[0]' must be a non-blank"),
    "instructions_none": (_set(1, "instructions", []), "item 1", "'instructions' must be a non-empty list"),
    "distance_negative": (_set(1, "distance", -0.5), "item 1", "'distance' must be a length in metres"),
    "distance_inf": (_set(0, "distance", float("inf")), "item 0", "'distance'"),
    "path_id_duplicate": (_set(1, "path_id", 12), "item 1", "'path_id' 12 repeats item 0"),
    **{f"missing_{key}": (_drop(1, key), "item 1", f"'{key}'")
       for key in ["distance", "scan", "path_id", "path", "heading", "instructions"]},
}


@pytest.mark.parametrize("case", sorted(BAD_R2R))
def test_bad_r2r_items(tmp_path, case):
    mutate, item, field = BAD_R2R[case]
    path = write_items(tmp_path / "R2R_bad.json", mutate(r2r_items()))
    with pytest.raises(PanogenError) as excinfo:
        load_r2r(path)
    assert_one_line_error(excinfo, "R2R_bad.json", item, field)


def test_r2r_unknown_scan(tmp_path):
    path = write_items(tmp_path / "R2R_val.json", r2r_items())
    with pytest.raises(PanogenError) as excinfo:
        load_r2r(path, scans=["scanA"])
    assert_one_line_error(excinfo, "R2R_val.json", "item 1", "'scan'", "'scanB'", "not in scans.txt")


@pytest.mark.parametrize(
    "text, parts",
    [('[{"scan": ', ["not valid JSON", "line 1", "column"]), ('{"a": 1}', ["top level", "list"])],
)
def test_unreadable_r2r(tmp_path, text, parts):
    path = tmp_path / "R2R_broken.json"
    path.write_text(text)
    with pytest.raises(PanogenError) as excinfo:
        load_r2r(path)
    assert_one_line_error(excinfo, "R2R_broken.json", *parts)


def test_missing_r2r_file(tmp_path):
    with pytest.raises(PanogenError) as excinfo:
        load_r2r(tmp_path / "R2R_none.json")
    assert_one_line_error(excinfo, "R2R_none.json", "not found")


# --------------------------------------------------------------------------- rules on the graph


def test_a_walk_passes_and_a_jump_names_the_step(graph, tmp_path):
    """a-b-c is a walk (a-b, b-c edges); a-c is 7 m away but has no edge (its shortcut x is excluded)."""
    mp3d.check_on_graph(tmp_path / "R2R_x.json", 0, {**r2r_items()[0], "path": ["a", "b", "c", "b"]}, graph)
    with pytest.raises(PanogenError) as excinfo:
        mp3d.check_on_graph(tmp_path / "R2R_x.json", 3, {**r2r_items()[0], "path": ["a", "b", "a", "c"]}, graph)
    assert_one_line_error(excinfo, "R2R_x.json: item 3: field 'path'[3] 'c' is not a neighbour of 'path'[2] 'a'")
    with pytest.raises(PanogenError) as excinfo:  # standing still is no step along an edge either
        mp3d.check_on_graph(tmp_path / "R2R_x.json", 0, {**r2r_items()[0], "path": ["a", "a", "b"]}, graph)
    assert_one_line_error(excinfo, "field 'path'[1] 'a' is not a neighbour of 'path'[0] 'a'")
    with pytest.raises(PanogenError) as excinfo:
        mp3d.check_on_graph(tmp_path / "R2R_x.json", 0, {**r2r_items()[0], "path": ["a", "b", "c", "d"]}, graph)
    assert_one_line_error(excinfo, "field 'path'[3] 'd' cannot be reached from the start")


def test_reverie_ids_are_path_and_target_together(tmp_path):
    items = [{**r2r_items()[0], "objId": 3}, {**r2r_items()[0], "objId": 4}]  # one path, two targets
    assert load_r2r(write_items(tmp_path / "REVERIE_val.json", items)) == items
    with pytest.raises(PanogenError) as excinfo:
        load_r2r(write_items(tmp_path / "REVERIE_val.json", items + [{**r2r_items()[1], "path_id": 12, "objId": 4}]))
    assert_one_line_error(excinfo, "REVERIE_val.json: item 2: fields 'path_id', 'objId' 12, 4 repeat item 1")


def _ndh(inst_idx, target="plant"):
    return {"inst_idx": inst_idx, "scan": SCAN, "target": target, "nav_camera": [], "game_idx": inst_idx,
            "start_pano": {"heading": 0.0, "elevation": 0.0, "pano": "a"}, "nav_history": ["a"],
            "dialog_history": [], "end_panos": ["c"], "planner_path": ["a", "b"], "player_path": ["a", "b"]}


@pytest.mark.parametrize("items, parts", [
    ([_ndh(4), _ndh(5), _ndh(4)], ["item 2: field 'inst_idx' 4 repeats item 0"]),
    ([_ndh(4, target=" ")], ["item 0: field 'target' must be a non-blank string"]),
])
def test_bad_ndh_files(tmp_path, items, parts):
    with pytest.raises(PanogenError) as excinfo:
        mp3d.load_ndh(write_items(tmp_path / "NDH_val_seen.json", items))
    assert_one_line_error(excinfo, "NDH_val_seen.json", *parts)
