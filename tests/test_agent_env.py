"""The agent's navigation environment: candidates of a hand-made viewpoint, graph navigation,
the pseudo interactive demonstrator and generated-environment replacement."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from panogenpp.agent.env import Features, candidates, expert_next, start_episode, teacher_next, token_count
from panogenpp.features import write_shard
from panogenpp.mp3d import ScanGraph, Viewpoint

SCAN = "scanA"


def make_graph(positions: dict, edges: set, excluded=()) -> ScanGraph:
    ids = list(positions)
    vps = []
    for vid in ids:
        x, y, z = positions[vid]
        flags = tuple((vid, o) in edges or (o, vid) in edges for o in ids)
        vps.append(Viewpoint(vid, (1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1), vid not in excluded,
                             flags, flags, 1.5))
    return ScanGraph(vps, scan=SCAN)


# o at the origin; b straight ahead (+y); c to the west and 20 degrees down; d at heading 150
# degrees, elevation atan(0.5 / 2) = 14.04 degrees (nearer the horizon row than the upper one);
# e is visible but obstructed, f excluded.
STAR = {"o": (0, 0, 0), "b": (0, 2, 0), "c": (-2, 0, -2 * math.tan(math.radians(20))),
        "d": (1, -math.sqrt(3), 0.5), "e": (2, 0, 0), "f": (0, -3, 0)}
STAR_EDGES = {("o", "b"), ("o", "c"), ("o", "d"), ("o", "f")}


def test_candidates_of_a_hand_made_viewpoint():
    g = make_graph(STAR, STAR_EDGES, excluded={"f"})
    cands = {c.viewpoint: c for c in candidates(g, "o")}
    assert list(cands) == ["b", "c", "d"]  # e obstructed, f excluded
    # view index = 12 * (elevation row) + heading / 30 degrees, nearest centre
    assert cands["b"].view_index == 12 + 0
    assert cands["c"].view_index == 0 + 9      # heading 270, elevation -20 -> lower row
    assert cands["d"].view_index == 12 + 5     # heading 150, elevation 14.04 -> horizon row
    assert cands["c"].distance == pytest.approx(math.hypot(2, 2 * math.tan(math.radians(20))))
    # agent looking at heading 90 degrees, elevation 0: relative angles (positive = right / up)
    h = math.pi / 2
    assert cands["b"].relative(h) == pytest.approx((-math.pi / 2, 0.0))
    assert cands["c"].relative(h) == pytest.approx((-math.pi, math.radians(-20)))  # wrapped into [-pi, pi)
    assert cands["d"].relative(h) == pytest.approx((math.radians(60), math.atan2(0.5, 2.0)))
    assert cands["d"].relative(h, math.radians(30))[1] == pytest.approx(math.atan2(0.5, 2.0) - math.radians(30))
    assert token_count(g, "o") == 3 + 36 - 3


# S-B-G is the shortest way to G (1.5 + 2.5 = 4); S-A is the nearer first step but A-G is 4.12.
LINE = {"S": (0, 0, 0), "A": (1, 0, 0), "B": (0, 1.5, 0), "G": (0, 4, 0)}
LINE_EDGES = {("S", "A"), ("S", "B"), ("B", "G"), ("A", "G")}


def test_expert_choice_and_moves_on_a_hand_made_graph():
    g = make_graph(LINE, LINE_EDGES)
    ep = start_episode(g, {"scan": SCAN, "instr_id": "1_0", "path": ["S", "B", "G"], "heading": 0.0})
    assert ep.map_nodes() == ["S", "A", "B"]
    assert expert_next(g, ep, ["G"]) == "B"        # 1.5 + 2.5 < 1 + sqrt(17)
    assert expert_next(g, ep, ["A"]) == "A"
    ep.move("B")
    assert ep.map_nodes() == ["S", "B", "A", "G"]
    assert expert_next(g, ep, ["G"]) == "G"
    # A is only known from S: going there from B walks back through S, which is recorded
    ep.move("A")
    assert ep.path == ["S", "B", "S", "A"]
    assert ep.headings == pytest.approx([0.0, 0.0, math.pi, math.pi / 2])
    assert list(ep.visited) == ["S", "B", "A"]
    ep.move("G")  # A-G is known now (A was visited): the direct edge, 4.12 < A-S-B-G = 5.0
    assert ep.path[-2:] == ["A", "G"]
    assert expert_next(g, ep, ["G"]) is None        # at the goal: stop
    assert ep.trajectory()[-1][0] == "G" and ep.trajectory()[0] == ["S", 0.0, 0.0]


def test_teacher_forcing_follows_the_annotated_path_where_it_is_not_the_shortest():
    # an R4R-like path S-A-G: the demonstrator would take B (S-B-G is shorter), the teacher takes A
    g = make_graph(LINE, LINE_EDGES)
    path = ["S", "A", "G"]
    ep = start_episode(g, {"scan": SCAN, "instr_id": "1_0", "path": path, "heading": 0.0})
    assert expert_next(g, ep, ["G"]) == "B" and teacher_next(g, ep, path, 0, [path[-1]]) == "A"
    ep.move("A")
    assert teacher_next(g, ep, path, 1, [path[-1]]) == "G"
    ep.move("G")
    assert teacher_next(g, ep, path, 2, [path[-1]]) is None             # the path's end: stop
    # the teacher walks the path from its start, the demonstrator only toward the goal
    loop = ["G", "A", "S"]
    ep = start_episode(g, {"scan": SCAN, "instr_id": "2_0", "path": loop, "heading": 0.0})
    assert teacher_next(g, ep, loop, 0, [loop[-1]]) == "A"
    # off the path (at S where the path says A) or onto a visited node: the demonstrator's choice
    ep = start_episode(g, {"scan": SCAN, "instr_id": "3_0", "path": path, "heading": 0.0})
    assert teacher_next(g, ep, path, 1, [path[-1]]) == expert_next(g, ep, ["G"]) == "B"
    crossing = ["S", "B", "S", "A"]                          # comes back through S, a visited node
    ep = start_episode(g, {"scan": SCAN, "instr_id": "4_0", "path": crossing, "heading": 0.0})
    ep.move("B")
    assert teacher_next(g, ep, crossing, 1, [crossing[-1]]) == expert_next(g, ep, ["A"]) == "A"
    # CVDN's end region: stop in any of it, else head for its nearest member
    ep = start_episode(g, {"scan": SCAN, "instr_id": "5", "path": ["S"], "heading": 0.0})
    assert expert_next(g, ep, ["G", "S"]) is None and expert_next(g, ep, ["G", "A"]) == "A"


def feature_file(path, viewpoints, value, logits=0):
    rows = [(SCAN, vp, np.full((36, 4 + logits), value, np.float32)) for vp in viewpoints]
    write_shard(path, rows, 64, 48, 60)
    with h5py.File(path, "a") as f:
        f.attrs["feature_dim"], f.attrs["logits_dim"] = 4, logits


@pytest.fixture
def feats(tmp_path):
    feature_file(tmp_path / "orig.h5", LINE, 0.0, logits=2)
    feature_file(tmp_path / "gen.h5", ["S", "B"], 1.0, logits=2)  # the generated set lacks A and G
    return {"original": tmp_path / "orig.h5", "gen": tmp_path / "gen.h5"}


def seen(f: Features, vp, instr="1_0", steps=range(20), iteration=0):
    return [f.observe(SCAN, vp, instr, s, iteration)[3] for s in steps]


def test_replacement_probability_zero_and_one(feats):
    never = Features(feats, ["gen"], replace_prob=0.0)
    always = Features(feats, ["gen"], replace_prob=1.0)
    assert never.feature_dim == 4 and never.logits_dim == 2
    for vp in LINE:
        assert set(seen(never, vp)) == {"original"}
        assert set(seen(always, vp)) == ({"gen"} if vp in ("S", "B") else {"original"})
    pano, cand, targets, name = always.observe(SCAN, "S", "1_0", 0)
    assert pano.shape == (36, 4) and targets.shape == (36, 2) and name == "gen"
    # the generated set's features, the original's class targets (PanoGen's MRM under augmentation)
    assert (pano == 1).all() and (cand == 1).all() and (targets == 0).all()
    kept = Features(feats, ["gen"], replace_prob=1.0, replace_candidates=False)
    pano, cand, _, _ = kept.observe(SCAN, "S", "1_0", 0)
    assert (pano == 1).all() and (cand == 0).all()  # PanoGen's behaviour: candidate views stay original


def test_the_replaced_share_of_observations_is_p_where_every_viewpoint_has_a_generated_panorama(feats):
    """Viewpoint S has a generated panorama: its observations are replaced with probability p (2,000
    of them: binomial sd 1.1 points); viewpoint A has none, so it lowers the share of a walk over both."""
    for p in (0.1, 0.5, 0.8):
        f = Features(feats, ["gen"], replace_prob=p, seed=5)
        seen(f, "S", steps=range(2000))
        assert f.observed == 2000 and abs(f.replaced_share - p) < 0.035, (p, f.replaced_share)
    both = Features(feats, ["gen"], replace_prob=0.5, seed=5)
    seen(both, "S", steps=range(1000))
    seen(both, "A", steps=range(1000))
    assert abs(both.replaced_share - 0.25) < 0.03 and Features(feats, ["gen"]).replaced_share == 0.0


def test_replacement_per_step_or_per_episode_is_seeded(feats):
    per_step = Features(feats, ["gen"], replace_prob=0.5, seed=3)
    draws = seen(per_step, "S", steps=range(40))
    assert set(draws) == {"original", "gen"}                       # re-drawn at each step
    assert draws == seen(Features(feats, ["gen"], replace_prob=0.5, seed=3), "S", steps=range(40))
    assert draws != seen(Features(feats, ["gen"], replace_prob=0.5, seed=4), "S", steps=range(40))
    per_episode = Features(feats, ["gen"], replace_prob=0.5, keep_per_episode=True, seed=3)
    episodes = [seen(per_episode, "S", instr=f"{k}_0") + seen(per_episode, "B", instr=f"{k}_0") for k in range(20)]
    assert all(len(set(e)) == 1 for e in episodes)                 # one draw for the whole episode
    assert {e[0] for e in episodes} == {"original", "gen"}


def test_bad_feature_configuration_is_one_clear_error(feats, tmp_path):
    from panogenpp.errors import PanogenError

    with pytest.raises(PanogenError, match="no 'original' feature file"):
        Features({"gen": feats["gen"]})
    with pytest.raises(PanogenError, match="generated set 'other' has no feature file"):
        Features(feats, ["other"])
    write_shard(tmp_path / "wide.h5", [(SCAN, "S", np.zeros((36, 9), np.float32))], 64, 48, 60)
    with pytest.raises(PanogenError, match="same encoder"):
        Features({**feats, "wide": tmp_path / "wide.h5"}, ["wide"])
    with pytest.raises(PanogenError, match="no features for scanA_A"):
        Features({"original": feats["gen"]}).observe(SCAN, "A", "1_0", 0)
