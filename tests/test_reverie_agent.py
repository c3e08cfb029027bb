"""REVERIE: object features (crops of BBoxes.json's boxes, DUET's layout), DUET's object tokens and
grounding head, the OG pre-training task, pred_objid predictions and the sanity agents' grounding,
on the tiny test world's REVERIE files."""

from __future__ import annotations

import copy
import json
import math

import h5py
import numpy as np
import pytest
import torch

from panogenpp.agent import finetune, pretrain
from panogenpp.agent.env import Features
from panogenpp.agent.model import DUET, LOC_DIM
from panogenpp.agent.walk import box_feats
from panogenpp.agent.training import build_agent, episodes_and_graphs
from panogenpp.errors import PanogenError
from panogenpp.eval import agent_predictions, aggregate, load_episodes, score_predictions
from panogenpp.features.objects import BOX_FRAME, ObjectReader, box_direction, crop, encode_objects
from panogenpp.seeding import rng
from test_agent_model import FEATURE_DIM, LOGITS_DIM, TINY, agent_world  # noqa: F401  (agent_world: fixture)
from test_agent_train import CFG


class MeanColour:
    """An encoder stand-in whose row is the mean colour of the image (and its size), so a crop's
    features say which pixels it took."""

    dim, dtype = 5, torch.float32

    def encode(self, images):
        images = np.asarray(images, np.float32)
        return np.array([[*im.reshape(-1, 3).mean(0), im.shape[1], im.shape[0]] for im in images], np.float32)

    def attrs(self):
        return {"encoder": "mean-colour", "feature_dim": 5, "logits_dim": 0}


def test_box_direction_by_hand():
    vfov = math.radians(60)
    # the image centre of view 13 (heading 30 degrees, level) looks along the view's own axis
    h, e = box_direction(13, [300, 220, 40, 40], vfov)
    assert math.isclose(h, math.radians(30), abs_tol=1e-9) and math.isclose(e, 0.0, abs_tol=1e-9)
    # the middle of the right edge of view 12 (heading 0): x = (W/H) tan 30, so atan(4/3 * tan 30)
    h, e = box_direction(12, [630, 230, 20, 20], vfov)
    assert math.isclose(h, math.atan(4 / 3 * math.tan(vfov / 2)), abs_tol=1e-9) and abs(e) < 1e-9
    # the top edge of a level view is 30 degrees up; a view looking 30 degrees down (ix 0) sees level there
    _, e = box_direction(12, [310, -10, 20, 20], vfov)
    assert math.isclose(e, vfov / 2, abs_tol=1e-9)
    _, e = box_direction(0, [310, -10, 20, 20], vfov)
    assert abs(e) < 1e-9


def test_crop_scales_the_640x480_box_to_the_view():
    view = np.zeros((48, 64, 3), np.uint8)
    view[12:24, 16:32] = 200  # the box [160, 120, 160, 120] at a tenth of the size
    part = crop(view, [160, 120, 160, 120])
    assert part.shape == (12, 16, 3) and (part == 200).all()
    assert crop(view, [639, 479, 0.5, 0.5]).shape == (1, 1, 3)  # at least one pixel, inside the view


def test_object_features_crop_each_box_where_it_is_largest(tmp_path):
    from panogenpp.views import view_path

    views = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    folder = tmp_path / "views" / "scanA"
    from PIL import Image

    for vp, colour in (("a" * 32, 50), ("b" * 32, 90)):
        for ix in range(36):
            im = np.full((48, 64, 3), colour, np.uint8)
            if vp[0] == "a" and ix == 14:
                im[24:48, 32:64] = 250  # object 7's larger box, in view 14
            p = view_path(folder, vp, ix, "png")
            p.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(im).save(p)
    boxes = {f"scanA_{'a' * 32}": {"7": {"name": "lamp", "visible_pos": [13, 14],
                                         "bbox2d": [[0, 0, 10, 10], [320, 240, 320, 240]]},
                                   "3": {"name": "bed", "visible_pos": [], "bbox2d": []}},
             f"scanA_{'b' * 32}": {}}
    (tmp_path / "BBoxes.json").write_text(json.dumps(boxes))
    n = encode_objects(MeanColour(), {"scanA": folder}, tmp_path / "BBoxes.json", tmp_path / "obj.h5", views, False)
    assert n == 2
    with h5py.File(tmp_path / "obj.h5") as f:
        a = f[f"scanA_{'a' * 32}"]
        assert a.shape == (1, 5) and list(a.attrs["obj_ids"]) == [7] and list(a.attrs["views"]) == [14]
        assert np.allclose(a[0], [250, 250, 250, 32, 24])  # the crop of view 14's box, 32 x 24 pixels
        assert np.allclose(a.attrs["bboxes"], [[320, 240, 320, 240]]) and np.allclose(a.attrs["sizes"], [[320, 240]])
        assert np.allclose(a.attrs["directions"], [box_direction(14, [320, 240, 320, 240], math.radians(60))])
        assert f[f"scanA_{'b' * 32}"].shape == (0, 5)  # nothing visible: an empty dataset, still there
    feats, ids, directions, sizes = ObjectReader(tmp_path / "obj.h5").get("scanA", "a" * 32)
    assert feats.shape == (1, 5) and ids.tolist() == [7] and directions.shape == (1, 2)
    assert sizes.tolist() == [[320, 240]]  # width, height in the 640 x 480 frame, as DUET's `sizes`
    assert BOX_FRAME == (640, 480)


def test_an_object_file_without_box_sizes_is_one_line(tmp_path):
    with h5py.File(tmp_path / "old.h5", "w") as f:
        f.create_dataset("scanA_" + "a" * 32, data=np.zeros((1, 5), np.float32)).attrs.update(
            {"obj_ids": np.array([7]), "directions": np.zeros((1, 2), np.float32)})
    with pytest.raises(PanogenError, match=rf"old.h5: scanA_a{{32}} has no sizes attribute \(DUET's layout: obj_ids, "
                                           r"directions, sizes\); rebuild it"):
        ObjectReader(tmp_path / "old.h5").get("scanA", "a" * 32)


# -------------------------------------------------------------------------- the agent

CLASS_DIM = FEATURE_DIM + LOGITS_DIM


@pytest.fixture(scope="module")
def reverie_world(agent_world, tmp_path_factory):
    """Object features of the test world's BBoxes.json: a fixed vector per class plus noise (so
    the instruction's object word can be matched to its object), for the original set and "gen"."""
    world = agent_world["world"]
    boxes = json.loads((world / "annotations" / "BBoxes.json").read_text())
    out = tmp_path_factory.mktemp("objects")
    paths = {}
    for name, path in agent_world["features"].items():
        with h5py.File(path) as src:
            keys = list(src)
        paths[name] = out / f"{name}.h5"
        with h5py.File(paths[name], "w") as f:
            for k in keys:
                objs = [(int(o), b) for o, b in boxes.get(k, {}).items() if b["visible_pos"]]
                rows = [rng(0, "class", b["name"]).normal(size=CLASS_DIM) * 2
                        + rng(0, "noise", name, k, o).normal(size=CLASS_DIM) * 0.3 for o, b in objs]
                ds = f.create_dataset(k, data=np.array(rows, np.float32).reshape(-1, CLASS_DIM))
                ds.attrs["obj_ids"] = np.array([o for o, _ in objs], np.int64)
                ds.attrs["directions"] = np.array([[math.radians(30 * b["visible_pos"][0] % 360), 0.0]
                                                   for _, b in objs], np.float32).reshape(-1, 2)
                ds.attrs["sizes"] = np.array([max((x[2:] for x in b["bbox2d"]), key=np.prod) for _, b in objs],
                                             np.float32).reshape(-1, 2)
    return {**agent_world, "objects": paths}


def reverie_agent(world, cfg=TINY, split="train"):
    episodes, graphs = episodes_and_graphs([world["world"] / "annotations" / f"REVERIE_{split}.json"],
                                           world["world"] / "connectivity")
    feats = Features(world["features"], objects=world["objects"])
    return build_agent(cfg, feats, graphs, world["tok"]), episodes


def test_objects_leave_the_other_weights_as_they_were(reverie_world):
    agent, _ = reverie_agent(reverie_world)
    plain = build_agent(TINY, Features(reverie_world["features"]), agent.graphs, reverie_world["tok"])
    theirs = plain.model.state_dict()
    ours = agent.model.state_dict()
    extra = set(ours) - set(theirs)
    # DUET's objects share the views' image projection (one feature width) and take nav type 2
    assert extra and all(k.split(".")[0] == "og_head" for k in extra)
    assert all(torch.equal(ours[k], theirs[k]) for k in theirs)  # created last: the same initial draws


def test_the_agent_sees_at_most_max_objects_per_viewpoint_the_first_in_file_order(reverie_world):
    """DUET's ObjectFeatureDB keeps obj_fts[:max_objects] (reverie/data_utils.py)."""
    from panogenpp.agent.env import start_episode
    from panogenpp.config import merge

    agent, episodes = reverie_agent(reverie_world, merge(TINY, {"max_objects": 2}))
    seen = []
    for e in episodes:
        ep = start_episode(agent.graphs[e["scan"]], e)
        for node in e["path"][1:]:
            ep.move(node)
        _, ids, _, _ = agent.features.objects_at(ep.scan, ep.current, "original")
        seen.append((agent.observe(ep, 0, 0)["objects"], [int(x) for x in ids[:2]], len(ids)))
    assert all(objects == first for objects, first, _ in seen)
    assert any(n > 2 for _, _, n in seen)  # the cap cut some viewpoint's objects


def test_box_features_by_hand():
    """DUET's get_object_feature (reverie/data_utils.py): w, h = sizes; [h / 480, w / 640, their product]."""
    assert np.allclose(box_feats(np.array([[320, 240], [64, 96]], np.float32)), [[0.5, 0.5, 0.25], [0.2, 0.1, 0.02]])


def test_tokens_carry_duets_location_features_views_a_box_of_ones(reverie_world):
    """DUET's _panorama_feature_variable (r2r/agent.py, reverie/agent_obj.py): a view's location is
    its angle features then 1, 1, 1, an object's its box centre's angle features then its box
    features; one loc_linear of angle_feat_size + 3 inputs, R2R's and REVERIE's alike."""
    from panogenpp.agent.env import start_episode

    agent, episodes = reverie_agent(reverie_world)
    plain = build_agent(TINY, Features(reverie_world["features"]), agent.graphs, reverie_world["tok"])
    e = episodes[0]
    ep = start_episode(agent.graphs[e["scan"]], e)
    for node in e["path"][1:]:
        ep.move(node)
    ob, bare = agent.observe(ep, 0, 0), plain.observe(ep, 0, 0)
    n, k = ob["n_views"], len(ob["objects"])
    assert k > 0 and ob["loc"].shape == (n + k, LOC_DIM) == (n + k, 7)
    assert np.array_equal(ob["loc"][:n], bare["loc"]) and np.array_equal(ob["loc"][:n, 4:], np.ones((n, 3)))
    _, _, directions, sizes = agent.features.objects_at(ep.scan, ep.current, "original")
    w, h = sizes[:k, 0], sizes[:k, 1]
    assert np.allclose(ob["loc"][n:, 4:], np.column_stack([h / 480, w / 640, h * w / (480 * 640)]))
    dh, de = directions[:k, 0] - ep.headings[-1], directions[:k, 1]
    assert np.allclose(ob["loc"][n:, :4], np.column_stack([np.sin(dh), np.cos(dh), np.sin(de), np.cos(de)]), atol=1e-6)
    assert agent.model.loc[0].weight.shape == plain.model.loc[0].weight.shape == (TINY["model"]["hidden"], 7)


def test_object_tokens_follow_the_views_and_only_they_get_grounding_logits(reverie_world):
    agent, episodes = reverie_agent(reverie_world)
    agent.model.eval()
    batch = episodes[:4]
    ts = [len(e["path"]) - 1 for e in batch]
    g, l, maps, eps, obs = agent.history(batch, ts, 0)
    ids, att = agent.text(batch)
    res = agent.model(agent.model.encode_text(ids, att), att == 0, g, l)
    for i, ob in enumerate(obs):
        n_obj = len(ob["objects"])
        assert n_obj > 0  # the path ends where the target is seen
        assert int(batch[i]["objId"]) in ob["objects"]
        og = res["og"][i]
        on = torch.isfinite(og).nonzero().squeeze(1).tolist()
        assert on == list(range(1 + ob["n_views"], 1 + ob["n_views"] + n_obj))
        assert not l["cand"][i, 1 + ob["n_views"]:].any()  # objects are never navigable
    # a node's map embedding is the mean of its view tokens only
    out = agent.encode_panos(obs[:1])[0]
    here = 1 + maps[0].index(eps[0].current)
    assert torch.allclose(g["nodes"][0, here], out[:obs[0]["n_views"]].mean(0), atol=1e-6)
    assert not torch.allclose(g["nodes"][0, here], out.mean(0), atol=1e-3)  # the objects' tokens would move it
    assert out.shape[0] == obs[0]["n_views"] + len(obs[0]["objects"])


def test_reverie_sap_draws_and_labels_toward_the_viewpoints_that_see_the_target(reverie_world):
    """DUET's ReverieTextPathData (pretrain_src/data/dataset.py): `pos` ends at a viewpoint of pos_vps
    (our visible_from), `neg_in_gt_path` at a path node not in pos_vps, `neg_others` at a node in
    neither; get_act_labels: stop where pos_vps holds the end, else the demonstrator toward pos_vps."""
    from panogenpp.agent.env import candidates
    from panogenpp.agent.pretrain import SAP_SAMPLES, sap_samples, sap_targets

    agent, episodes = reverie_agent(reverie_world)
    r = rng(0, "sap-reverie")
    off_path_full = 0
    kinds = []
    for _ in range(20):
        walks, ts, ks = sap_samples(episodes, agent.graphs, {"full": 0.2, "prefix": 0.4, "off_path": 0.4}, r, "walk")
        kinds += ks
        for e, w, t, k in zip(episodes, walks, ts, ks):
            graph, seen, end = agent.graphs[e["scan"]], set(e["visible_from"]), w["path"][t]
            if k == "prefix":
                assert w is e and end not in seen  # every test episode has path nodes that do not see it
                continue
            assert t == len(w["path"]) - 1 and w["path"] == graph.path(e["path"][0], end)
            assert end in seen if k == "full" else end not in seen | set(e["path"])
            off_path_full += k == "full" and end not in e["path"]
    assert set(kinds) == set(SAP_SAMPLES) and off_path_full > 0  # a seeing viewpoint off the path
    # labels by hand: a path that sees the target from a neighbour of its start heads there, not along
    # the path; a path node that sees it is a stop
    e = episodes[0]
    path, graph = e["path"], agent.graphs[e["scan"]]
    aside = next(c.viewpoint for c in candidates(graph, path[0]) if c.viewpoint not in path)
    cases = [({**e, "visible_from": [aside]}, 0), ({**e, "visible_from": [path[1]]}, 1)]
    batch, ts = [c for c, _ in cases], [t for _, t in cases]
    g, l, maps, eps, obs = agent.history(batch, ts, 0)
    gt, lt = sap_targets(batch, batch, ts, ["prefix"] * 2, maps, obs, eps, agent.graphs)
    assert maps[0][gt[0] - 1] == aside != path[1] and obs[0]["nodes"][lt[0] - 1] == aside
    assert gt[1] == lt[1] == 0


def test_og_pretraining_and_finetuning_teach_the_agent_to_point_at_the_target(reverie_world, tmp_path):
    """The grounding head trained: on the training episodes, the object it points at, standing at
    the path's end, is the target far more often than a uniform guess among the objects there."""
    world = reverie_world
    ann = world["world"] / "annotations"
    cfg = copy.deepcopy(CFG)
    cfg["pretrain"].update(iterations=60, batch_size=8, checkpoint_every=60,
                           tasks={"mlm": 0, "mrm": 0, "sap": 1, "og": 3})
    pretrain(cfg, connectivity_dir=world["world"] / "connectivity", annotations=[ann / "REVERIE_train.json"],
             features=world["features"], generated=["gen"], tokenizer_dir=world["tok"], out_dir=tmp_path / "pre",
             seed=0, objects=world["objects"])
    agent, episodes = reverie_agent(world, cfg)
    from panogenpp.agent.training import load_weights

    def accuracy():
        agent.model.eval()
        hits, chance = [], []
        with torch.no_grad():
            for s in range(0, len(episodes), 16):
                batch = episodes[s:s + 16]
                g, l, maps, eps, obs = agent.history(batch, [len(e["path"]) - 1 for e in batch], 0)
                ids, att = agent.text(batch)
                og = agent.model(agent.model.encode_text(ids, att), att == 0, g, l)["og"]
                for e, ob, row in zip(batch, obs, og):
                    hits.append(ob["objects"][int(row.argmax()) - 1 - ob["n_views"]] == int(e["objId"]))
                    chance.append(1 / len(ob["objects"]))
        return float(np.mean(hits)), float(np.mean(chance))

    before, chance = accuracy()
    load_weights(agent.model, tmp_path / "pre" / "model.pt")
    after, _ = accuracy()
    print(f"grounding accuracy at the path's end: {before:.3f} untrained, {after:.3f} pre-trained, chance {chance:.3f}")
    assert chance < 0.7 and after > chance + 0.15 and after > before, (before, after, chance)

    res = finetune(cfg, connectivity_dir=world["world"] / "connectivity",
                   train_annotations=[ann / "REVERIE_train.json"],
                   val_annotations={"val_unseen": ann / "REVERIE_val_unseen.json"}, features=world["features"],
                   generated=["gen"], replace_prob=0.5, tokenizer_dir=world["tok"], init=tmp_path / "pre" / "model.pt",
                   out_dir=tmp_path / "ft", seed=0, objects=world["objects"])
    assert "rgs_val_unseen" in res["val"]
    log = (tmp_path / "ft" / "log.csv").read_text().splitlines()
    assert {"sr_val_unseen", "rgs_val_unseen"} <= set(log[0].split(","))  # RGS validated beside SR


def test_predictions_carry_pred_objid_and_score_rgs(reverie_world):
    from panogenpp.agent.finetune import greedy

    agent, episodes = reverie_agent(reverie_world, split="val_unseen")
    preds = greedy(agent, episodes, 8)
    assert all(isinstance(p["pred_objid"], int) for p in preds)
    target = {e["instr_id"]: e["objId"] for e in episodes}
    rows = score_predictions(preds, episodes, reverie_world["world"] / "connectivity")
    assert {r["instr_id"]: r["RGS"] for r in rows} == \
        {p["instr_id"]: float(p["pred_objid"] == target[p["instr_id"]]) for p in preds}
    assert "RGS" in aggregate(rows)
    # the test split (REVERIE's `id` items, no target) is predicted as well: the leaderboard's file
    agent, test = reverie_agent(reverie_world, split="test")
    preds = greedy(agent, test, 8)
    assert [p["instr_id"] for p in preds] == [e["instr_id"] for e in test] and "objId" not in test[0]
    assert all(isinstance(p["pred_objid"], int) and p["trajectory"][0][0] == e["path"][0] for p, e in zip(preds, test))


def test_the_sanity_agents_point_at_objects(world_dir):
    conn, ann = world_dir / "connectivity", world_dir / "annotations"
    episodes = load_episodes(ann / "REVERIE_val_unseen.json", conn)
    oracle = aggregate(score_predictions(agent_predictions(episodes, conn, "oracle", bboxes=ann / "BBoxes.json"),
                                         episodes, conn))
    assert oracle["SR"] == 100.0 and oracle["RGS"] == 100.0 and oracle["RGSPL"] == 100.0
    preds = agent_predictions(episodes, conn, "random", seed=3, bboxes=ann / "BBoxes.json")
    boxes = json.loads((ann / "BBoxes.json").read_text())
    for e, p in zip(episodes, preds):  # one of the objects seen where the walk ends, or -1 where none is
        seen = [int(o) for o, b in boxes[f"{e['scan']}_{p['trajectory'][-1][0]}"].items() if b["visible_pos"]]
        assert p["pred_objid"] in (seen or [-1])
    with pytest.raises(Exception, match="BBoxes.json"):
        agent_predictions(episodes, conn, "random")
