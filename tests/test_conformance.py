"""Conformance with the real files: per upstream file kind, a file built from the upstream field list
(CVDN's tasks/NDH/data/README.md, R2R's and REVERIE's annotation items as DUET's loaders read them,
REVERIE's BBoxes.json, CVDN's and DUET's result files) is loaded and scored or predicted against
hand-computed values on test_eval's hand-made graph; then the world's own files pass the same
checks, so they are in the upstream layout."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pandas as pd
import pytest
from test_eval import SCAN, conn  # noqa: F401 (conn: the fixture, shared)

from panogenpp import eval as ev
from panogenpp.errors import PanogenError
from panogenpp.mp3d import NDH_ALWAYS, NDH_TRAINING, load_bboxes
from panogenpp.seeding import rng
from panogenpp.tables import TASK_COLUMNS, build_table

# Hand graph (test_eval): a-b-c-d a line, e off b; |ab| = 3, |bc| = 4, |cd| = 3, |be| = 3.
R2R_FIELDS = {"distance", "scan", "path_id", "path", "heading", "instructions"}  # R2R's data README
REVERIE_FIELDS = R2R_FIELDS | {"id", "objId"}  # REVERIE's items; DUET's data_utils keys them by path_id, objId
REVERIE_TEST_FIELDS = {"id", "scan", "path", "heading", "instructions"}  # DUET's data_utils: `id` where no objId
# CVDN's README lists these training-time fields too; the loader keeps them as they are
NDH_QUALITY = {"navigator_game_quality": 4, "navigator_avg_quality": 4.2, "oracle_game_quality": 5,
               "oracle_avg_quality": 4.5, "R2R_success": 1, "R2R_spl": 1.0, "R2R_oracle_success": 1,
               "R2R_oracle_spl": 1.0}


@pytest.fixture(scope="module")
def graph(conn):
    return ev.load_graph(conn, SCAN)


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


def turn(nav_idx, role, message):
    return {"nav_idx": nav_idx, "role": role, "message": message}


def ndh_val_items():
    """One game (game_idx 1) of two questions, as CVDN's README describes NDH items: the second item
    asked at b after walking a-b; after its answer the navigator walked b-c-d into the region {d}."""
    first = {"inst_idx": 10, "scan": SCAN, "target": "plant", "nav_camera": [],
             "start_pano": {"heading": 1.0, "elevation": 0.0, "pano": "a"}, "nav_history": ["a"],
             "dialog_history": [turn(0, "navigator", "where to?"), turn(0, "oracle", "straight on")],
             "game_idx": 1, "end_panos": ["d"], "planner_path": ["a", "b", "c", "d"], "player_path": ["a", "b"],
             **NDH_QUALITY}
    second = {**first, "inst_idx": 11, "start_pano": {"heading": 0.5, "elevation": 0.0, "pano": "b"},
              "nav_history": ["a", "b"], "planner_path": ["b", "c", "d"], "player_path": ["b", "c", "d"],
              "dialog_history": first["dialog_history"] + [turn(1, "navigator", "now?"), turn(1, "oracle", "left")]}
    return [first, second]


# --------------------------------------------------------------------------- NDH (CVDN)


def test_ndh_val_file_loads_and_a_cvdn_result_file_is_scored(tmp_path, conn):
    ann = _write(tmp_path / "NDH_val_seen.json", ndh_val_items())
    episodes = ev.load_episodes(ann, conn)
    # the navigator's path on from each start to the game's end: nav_history + player_path of its last question
    assert [(e["instr_id"], e["path"]) for e in episodes] == [("10", list("abcd")), ("11", list("bcd"))]
    assert episodes[1]["instruction"] == "where to? straight on now? left Find the plant."  # the target last
    # CVDN's agent writes {"inst_idx": int, "trajectory": [(viewpoint, heading, elevation), ...]}
    preds = _write(tmp_path / "cvdn.json", [
        {"inst_idx": 10, "trajectory": [["a", 1.0, 0.0], ["b", 1.57, 0.0], ["c", 0.0, 0.0]]},
        {"inst_idx": 11, "trajectory": [["b", 0.5, 0.0], ["c", 0.0, 0.0], ["d", 0.0, 0.0]]}])
    (summary,), rows = ev.evaluate_files(preds, [ann], conn)
    # 10: E = {d}, d_E(a) = 10, ends at c (3): GP 7, SR 0, TL 7. 11: d_E(b) = 7, ends at d: GP 7, SR 1, SPL 7/7.
    assert [(r["instr_id"], r["TL"], r["GP"], r["SR"], r["SPL"]) for r in rows] == \
        [("10", 7.0, 7.0, 0.0, 0.0), ("11", 7.0, 7.0, 1.0, 1.0)]
    assert (summary["SR"], summary["SPL"], summary["GP"]) == (50.0, 50.0, 7.0)


def test_ndh_pre_encoded_nav_steps_are_read(tmp_path, conn):
    """PanoGen's fork reads nav_steps[nav_idx:] (cvdn/env.py): an item carrying them uses them."""
    item = {**ndh_val_items()[1], "inst_idx": 12, "game_idx": 2, "nav_steps": list("abcde")[:4], "nav_idx": 1,
            "player_path": ["b", "c"]}
    (episode,) = ev.load_episodes(_write(tmp_path / "NDH_train.json", [item]), conn)
    assert episode["path"] == list("bcd")


def test_ndh_test_file_without_training_fields_gets_predictions_not_scores(tmp_path, conn):
    item = {k: v for k, v in ndh_val_items()[1].items() if k not in NDH_TRAINING and k not in NDH_QUALITY}
    assert set(item) == set(NDH_ALWAYS) | {"nav_camera"}
    ann = _write(tmp_path / "NDH_test.json", [item])
    (episode,) = ev.load_episodes(ann, conn)
    assert ev.load_episodes(_write(tmp_path / "test.json", [item]), conn) == [episode]  # CVDN's own file name
    with pytest.raises(PanogenError, match="item 0: missing field 'game_idx'"):  # not the test split
        ev.load_episodes(_write(tmp_path / "NDH_val_seen.json", [item]), conn)
    assert episode["path"] == ["b"] and "end_panos" not in episode
    for agent in ("oracle", "random"):  # no goal, no reference: both stand at the start
        (pred,) = ev.agent_predictions([episode], conn, agent)
        assert pred == {"instr_id": "11", "trajectory": [["b", 0.5, 0.0]]}
    sub = tmp_path / "submission.json"
    ev.write_submission(sub, [pred])
    assert ev.load_predictions(sub, [episode], conn) == [pred]
    with pytest.raises(PanogenError, match="test-split episode, whose goal is hidden"):
        ev.evaluate_files(sub, [ann], conn)


# --------------------------------------------------------------------------- R2R, R4R: DUET's result files


def test_r2r_scored_alike_from_duet_and_leaderboard_files(tmp_path, conn):
    item = {"distance": 10.0, "scan": SCAN, "path_id": 4, "path": list("abcd"), "heading": 0.0,
            "instructions": ["go to d"]}
    ann = _write(tmp_path / "R2R_val_unseen.json", [item])
    # DUET's get_results: one list of viewpoints per action (the start first), a multi-hop move's nodes in order
    duet = _write(tmp_path / "duet.json", [{"instr_id": "4_0", "trajectory": [["a"], ["b", "c"], ["d"]]}])
    board = _write(tmp_path / "board.json", [{"instr_id": "4_0", "trajectory": [[v, 0.0, 0.0] for v in "abcd"]}])
    (s_duet,), rows_duet = ev.evaluate_files(duet, [ann], conn)
    (s_board,), rows_board = ev.evaluate_files(board, [ann], conn)
    assert rows_duet == rows_board and (s_duet["TL"], s_duet["SR"], s_duet["SPL"], s_duet["nDTW"]) == \
        (10.0, 100.0, 100.0, 100.0)
    bad = _write(tmp_path / "mixed.json", [{"instr_id": "4_0", "trajectory": [["a"], ["b", 0.0, 0.0]]}])
    with pytest.raises(PanogenError, match=r"field 'trajectory'\[1\] must be a list of viewpoint ids"):
        ev.load_predictions(bad)


def test_r4r_both_spl_forms_and_the_table_prints_both(tmp_path, conn):
    # R4R's joined reference a-b-e-b-c: L(R) = 13, d(s, g) = d(a, c) = 7 (google-research's r4r fields)
    item = {"distance": 13.0, "scan": SCAN, "path_id": 0, "path": list("abebc"), "heading": 0.0,
            "instructions": ["x"], "shortest_path_distance": 7.0, "shortest_path": list("abc"),
            "first_path_id": 1, "second_path_id": 2}
    ann = _write(tmp_path / "R4R_val_unseen.json", [item])
    preds = _write(tmp_path / "duet.json", [{"instr_id": "0_0", "trajectory": [["a"], ["b"], ["e"], ["b"], ["c"],
                                                                                ["d"], ["c"]]}])
    (summary,), _ = ev.evaluate_files(preds, [ann], conn)
    # TL = 3 + 3 + 3 + 4 + 3 + 3 = 19, ends at c: SPL official 7 / 19, reference 13 / 19
    assert summary["TL"] == 19.0
    assert summary["SPL_official"] == pytest.approx(100 * 7 / 19) and summary["SPL_reference"] == pytest.approx(
        100 * 13 / 19)
    scores = tmp_path / "scores.csv"
    pd.DataFrame([{**summary, "split": s} for s in ("val_seen", "val_unseen")]).to_csv(scores, index=False)
    table, _ = build_table([("DUET", "duet")], lambda exp, seed: scores, [0], columns=TASK_COLUMNS["R4R"])
    assert table.loc[0, "val_unseen SPL[official]"] == f"{100 * 7 / 19:.2f}"
    assert table.loc[0, "val_unseen SPL[reference]"] == f"{100 * 13 / 19:.2f}"


# --------------------------------------------------------------------------- REVERIE and BBoxes

BOXES = {f"{SCAN}_c": {"3": {"name": "plant", "visible_pos": [12], "bbox2d": [[1, 2, 3, 4]]}},
         f"{SCAN}_d": {"3": {"name": "plant", "visible_pos": [14, 15], "bbox2d": [[1, 2, 3, 4], [5, 6, 7, 8]]},
                       "9": {"name": "lamp", "visible_pos": [3], "bbox2d": [[0, 0, 1, 1]]}},
         f"{SCAN}_e": {"3": {"name": "plant", "visible_pos": [], "bbox2d": []}}}


def test_bboxes_give_the_viewpoints_each_object_is_seen_from(tmp_path):
    assert load_bboxes(_write(tmp_path / "BBoxes.json", BOXES)) == {(SCAN, "3"): ["c", "d"], (SCAN, "9"): ["d"]}


def test_reverie_val_scored_from_a_duet_result_file(tmp_path, conn):
    _write(tmp_path / "BBoxes.json", BOXES)
    item = {"distance": 7.0, "scan": SCAN, "path_id": 7, "path": list("abc"), "heading": 0.0,
            "instructions": ["water the plant", "find the plant"], "objId": 3, "id": "7_3"}
    assert set(item) == REVERIE_FIELDS
    ann = _write(tmp_path / "REVERIE_val_unseen.json", [item])
    episodes = ev.load_episodes(ann, conn)  # BBoxes.json beside it
    assert [(e["instr_id"], e["visible_from"]) for e in episodes] == [("7_3_0", ["c", "d"]), ("7_3_1", ["c", "d"])]
    preds = _write(tmp_path / "duet.json", [  # DUET's reverie get_results: trajectory and pred_objid
        {"instr_id": "7_3_0", "trajectory": [["a"], ["b", "c"]], "pred_objid": 3},
        {"instr_id": "7_3_1", "trajectory": [["a"], ["b"], ["e"]], "pred_objid": 9}])
    (summary,), rows = ev.evaluate_files(preds, [ann], conn)
    # 0: ends at c, which sees 3; L(R) = TL = 7: SPL 1, grounded. 1: ends at e (sees nothing), TL 6.
    assert [(r["SR"], r["SPL"], r["RGS"], r["RGSPL"], r["TL"]) for r in rows] == [(1.0, 1.0, 1.0, 1.0, 7.0),
                                                                                 (0.0, 0.0, 0.0, 0.0, 6.0)]
    assert (summary["SR"], summary["RGS"], summary["RGSPL"]) == (50.0, 50.0, 50.0)


def test_reverie_test_file_with_ids_gets_predictions(tmp_path, conn):
    item = {"id": "7_3", "scan": SCAN, "path": ["a"], "heading": 0.25, "instructions": ["water the plant", "go"]}
    ann = _write(tmp_path / "REVERIE_test.json", [item, {**item, "id": "8_3"}])
    episodes = ev.load_episodes(ann, conn, bboxes=_write(tmp_path / "BBoxes.json", BOXES))
    assert [e["instr_id"] for e in episodes] == ["7_3_0", "7_3_1", "8_3_0", "8_3_1"]  # DUET's "{id}_{j}"
    preds = ev.agent_predictions(episodes, conn, "oracle", bboxes=tmp_path / "BBoxes.json")
    # no goal or reference: the start, pointing at nothing (a sees no object); the leaderboard's pred_objid
    assert all(p["trajectory"] == [["a", 0.25, 0.0]] and p["pred_objid"] == -1 for p in preds)
    with pytest.raises(PanogenError, match="whose goal is hidden"):
        ev.score_predictions(preds, episodes, conn)


# --------------------------------------------------------------------------- the teachers of CVDN and REVERIE


def test_ndh_teacher_follows_the_navigator_half_the_time_else_a_random_end(conn, graph):
    """PanoGen's cvdn/env.py: the navigator's path on (nav_steps[nav_idx:]) when rand() > 0.5, else the
    shortest path to an end viewpoint drawn uniformly; the teacher then heads to that path's end."""
    from panogenpp.agent.env import goal_nodes, teacher_path

    episode = {**ev.ndh_episodes(ndh_val_items())[0], "end_panos": ["c", "e"]}
    counts = Counter("".join(teacher_path(graph, episode, rng(0, "test", k), 0.5, True)["path"]) for k in range(400))
    assert set(counts) == {"abcd", "abc", "abe"}
    assert 0.4 < counts["abcd"] / 400 < 0.6 and 0.5 < counts["abc"] / counts["abe"] < 2
    assert teacher_path(graph, episode, rng(0, "x"), 1.0, True)["path"] == list("abcd")
    assert goal_nodes(teacher_path(graph, episode, rng(0, "x"), 0.0, True))[0] in {"c", "e"}


def test_reverie_teacher_heads_to_the_path_end_or_a_drawn_viewpoint_that_sees_the_target(graph):
    """DUET's reverie/agent_obj.py teaches and forces the stop at gt_path[-1]; --multi_endpoints redraws
    it among the viewpoints that see the target (env.py); grounding is taught where the target is seen."""
    from panogenpp.agent.env import goal_nodes, teacher_path

    episode = {"scan": SCAN, "instr_id": "7_3_0", "path": list("abc"), "objId": 3, "visible_from": ["c", "d"]}
    assert goal_nodes(episode) == ["c"]
    assert teacher_path(graph, episode, rng(0, "x"), 0.5, False) is episode
    ends = {teacher_path(graph, episode, rng(0, "t", k), 0.5, True)["path"][-1] for k in range(50)}
    assert ends == {"c", "d"}
    r2r = {"scan": SCAN, "instr_id": "1_0", "path": list("abe")}
    assert teacher_path(graph, r2r, rng(0, "x"), 0.5, True) is r2r and goal_nodes(r2r) == ["e"]


# --------------------------------------------------------------------------- the world's own files


def _keys(path):
    return [set(item) for item in json.loads(path.read_text())]


def test_world_files_are_in_the_upstream_layouts(world_dir):
    ann = world_dir / "annotations"
    for split in ("train", "val_seen", "val_unseen", "test"):
        assert all(k == R2R_FIELDS for k in _keys(ann / f"R2R_{split}.json")), split
        ndh = _keys(ann / f"NDH_{split}.json")
        if split == "test":
            assert all(set(NDH_ALWAYS) <= k and not k & set(NDH_TRAINING) for k in ndh)
            assert all(k == REVERIE_TEST_FIELDS for k in _keys(ann / f"REVERIE_{split}.json"))
        else:
            assert all(set(NDH_ALWAYS) | set(NDH_TRAINING) <= k and "planner_nav_steps" not in k for k in ndh)
            assert all(k == REVERIE_FIELDS for k in _keys(ann / f"REVERIE_{split}.json"))
            assert all(R2R_FIELDS <= k for k in _keys(ann / f"R4R_{split}.json"))
    boxes = json.loads((ann / "BBoxes.json").read_text())
    assert all(set(box) >= {"name", "visible_pos", "bbox2d"} for entry in boxes.values() for box in entry.values())


@pytest.mark.parametrize("task", ["R2R", "R4R", "NDH", "REVERIE"])
def test_world_val_files_score_duet_and_cvdn_result_files(world_dir, tmp_path, task):
    """The shortest-path oracle's predictions, written as DUET's result files (CVDN's for NDH),
    score SR 100 on the world's validation files; its test files get predictions and no scores."""
    ann, conn = world_dir / "annotations", world_dir / "connectivity"
    # the tiny world may join no R4R paths in a val split: the first split that has some
    path = next(p for p in (ann / f"{task}_{s}.json" for s in ("val_unseen", "val_seen", "train"))
                if json.loads(p.read_text()))
    episodes = ev.load_episodes(path, conn)
    preds = ev.agent_predictions(episodes, conn, "oracle", bboxes=ann / "BBoxes.json")
    for p in preds:
        p["trajectory"] = [[p["trajectory"][0][0]]] + [[v] for v, _, _ in p["trajectory"][1:]]
        if task == "NDH":
            p["inst_idx"] = int(p.pop("instr_id"))
    (summary,), _ = ev.evaluate_files(_write(tmp_path / "preds.json", preds), [path], conn)
    assert summary["SR"] == 100.0 and summary["n"] == len(episodes)
    if task in ("NDH", "REVERIE"):
        test = ev.load_episodes(ann / f"{task}_test.json", conn)
        preds = ev.agent_predictions(test, conn, "random", seed=0, bboxes=ann / "BBoxes.json")
        assert len(preds) == len(test) and all(len(p["trajectory"]) == 1 for p in preds)
        with pytest.raises(PanogenError, match="whose goal is hidden"):
            ev.score_predictions(preds, test, conn)
    assert np.isfinite(summary["TL"])
