import hashlib
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import yaml
from PIL import Image

from panogenpp import geometry as G
from panogenpp.mp3d import ScanGraph, load_connectivity, load_r2r, load_scans, write_connectivity, write_r2r
from panogenpp.world import house_of, plan, scan_paths
from panogenpp.world.layout import CAMERA_H, CLASS_ID, MAX_EDGE, MIN_SPACING, ROOM_TYPES, generate_house, line_of_sight
from panogenpp.world.render import Renderer

ROOT = Path(__file__).resolve().parents[1]
HOUSE_CFG = {"viewpoints": [12, 24], "two_floor_prob": 0.3, "room_finishes": False}


@pytest.fixture(scope="module")
def houses():
    return [generate_house(3, "train", k, "warm", HOUSE_CFG) for k in range(12)]


def _graphs(world_dir, test_config):
    return {e["scan"]: ScanGraph(load_connectivity(scan_paths(world_dir, e["scan"])["connectivity"]), e["scan"])
            for e in plan(test_config["seed"], test_config["world"])}


def test_houses_have_room_variety_floors_and_stairs(houses):
    types = {r.type for h in houses for r in h.rooms}
    assert len(types & set(ROOM_TYPES)) >= 8, types
    two = [h for h in houses if h.floors == 2]
    assert two, "some houses must have two floors"
    for h in two:
        assert (h.cls == CLASS_ID["stairs"]).sum() == 12
        zs = {round(v.floor_z, 3) for v in h.viewpoints}
        assert {0.0, 3.0} <= zs  # viewpoints on both floors, joined through the stairs


def test_each_room_type_has_its_own_furniture(houses):
    by_type = {}
    for h in houses:
        for o in h.objects:
            by_type.setdefault(h.rooms[o["room"]].type, set()).add(o["class"])
    assert "bed" in by_type["bedroom"] and "toilet" in by_type["bathroom"]
    assert "sofa" in by_type["living room"] and {"stove", "refrigerator"} <= by_type["kitchen"]
    assert "bed" not in by_type["kitchen"] and "toilet" not in by_type.get("living room", set())


@pytest.mark.parametrize("room_type, room, main, compact", [
    ("dining room", (2.6, 4.2), "dining table", (1.0, 1.2)), ("bedroom", (2.2, 2.2), "bed", (0.9, 0.9))])
def test_a_room_too_small_for_its_furniture_gets_the_compact_one(room_type, room, main, compact):
    """A 2.6 m wide dining room has no place for the full set (1.9 m deep with 0.6 m kept round it:
    3.1 m), a 2.2 m bedroom none for a double bed with two nightstands (2.0 m along the wall at
    least): each gets its compact version against a wall (a 1.0-1.2 m table for two, a 0.9 m single
    bed) inside its walls. A 5 m room keeps the full ones (tables 1.4-1.9 m, beds 1.0-1.8 m wide)."""
    from panogenpp.world.layout import WALL_T, Room, _Boxes, _furnish

    def furnish(w, h, seed):
        room = Room(0, room_type, 0, (0.0, 0.0, w, h), 0.0, 2.7)
        boxes = _Boxes()
        objects, _ = _furnish(np.random.default_rng(seed), boxes, [room], [])
        lo, hi, _, cls, _ = boxes.arrays()
        lo, hi = lo[cls == CLASS_ID[main]], hi[cls == CLASS_ID[main]]
        assert main in {o["class"] for o in objects}, seed
        assert lo[:, :2].min() >= WALL_T / 2 - 1e-9 and hi[:, 0].max() <= w - WALL_T / 2 + 1e-9
        size = hi[:, :2].max(0) - lo[:, :2].min(0)
        return size.max() if main == "dining table" else size.min()  # table length, bed width

    narrow = [furnish(*room, seed) for seed in range(8)]
    assert all(compact[0] - 1e-9 <= v <= compact[1] + 1e-9 for v in narrow), narrow
    wide = [furnish(5.0, 5.0, seed) for seed in range(8)]
    assert all(v >= compact[1] + 0.1 - 1e-9 for v in wide), wide


def test_graphs_connected_symmetric_and_spaced(houses):
    for h in houses:
        u = h.unobstructed
        assert np.array_equal(u, u.T) and not u.diagonal().any()
        assert nx.is_connected(nx.from_numpy_array(u.astype(int)))
        assert np.all(h.visible[u]), "unobstructed implies visible"
        pos = np.array([v.position for v in h.viewpoints])
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        assert d[u].max() <= MAX_EDGE + 1e-9 and d[u].min() >= MIN_SPACING - 1e-9
        for v in h.viewpoints:
            assert v.position[2] - v.floor_z == pytest.approx(CAMERA_H, abs=0.06)


def _point_in_boxes(p, lo, hi):
    return np.any(np.all((p[:, None] > lo[None]) & (p[:, None] < hi[None]), axis=2), axis=1)


def test_no_edge_passes_through_a_wall(houses):
    for h in houses:
        walls = (h.cls == CLASS_ID["wall"])
        lo, hi = h.lo[walls], h.hi[walls]
        pos = np.array([v.position for v in h.viewpoints])
        ts = np.linspace(0, 1, 400)[:, None]
        for i, j in zip(*np.nonzero(np.triu(h.unobstructed))):
            pts = pos[i] + ts * (pos[j] - pos[i])  # dense samples along the edge at camera height
            assert not _point_in_boxes(pts, lo, hi).any(), (h.scan, i, j)


def test_line_of_sight_sees_walls():
    # a wall box between two cameras blocks; beside them it does not
    pos = np.array([[0.0, 0, 1.5], [4.0, 0, 1.5], [0.0, 3, 1.5]])
    lo, hi = np.array([[1.9, -1, 0]]), np.array([[2.1, 1, 3]])
    los = line_of_sight(pos, np.zeros(3), lo, hi)
    assert not los[0, 1] and los[0, 2]
    assert np.array_equal(los, los.T)


def test_connectivity_files_match_format(world_dir, test_config):
    for scan, g in _graphs(world_dir, test_config).items():
        vps = load_connectivity(scan_paths(world_dir, scan)["connectivity"])
        for v in vps:
            assert re.fullmatch(r"[0-9a-f]{32}", v.image_id)
            assert np.allclose(v.rotation @ v.rotation.T, np.eye(3), atol=1e-6)
            assert v.pose[12:] == (0.0, 0.0, 0.0, 1.0)
            assert 1.4 < v.height < 1.6
        assert g.is_connected()
        yaw = [G.heading_elevation(v.rotation @ G.FACE_AXES[3, 0])[0] for v in vps]
        assert np.ptp(yaw) > 1.0, "poses carry a random yaw per viewpoint"
        # skybox "up" (-y in its frame) against world up
        tilt = [math.degrees(math.acos((v.rotation @ [0, -1, 0])[2])) for v in vps]
        assert 0.1 < np.mean(tilt) < 1.5, "about a degree of tilt"


def test_skybox_files_have_matterport_names_and_sizes(world_dir, test_config):
    size = test_config["world"]["skybox"]["size"]
    for e in plan(test_config["seed"], test_config["world"]):
        p = scan_paths(world_dir, e["scan"])
        for v in load_connectivity(p["connectivity"]):
            for f in range(6):
                with Image.open(p["skybox"] / f"{v.image_id}_skybox{f}_sami.jpg") as im:
                    assert im.size == (size, size) and im.mode == "RGB"
            with Image.open(p["skybox"] / f"{v.image_id}_skybox_small.jpg") as im:
                assert im.size == (6 * (size // 2), size // 2)


def test_metadata_has_36_views_with_rooms_and_objects(world_dir, test_config):
    for e in plan(test_config["seed"], test_config["world"]):
        meta = json.loads(scan_paths(world_dir, e["scan"])["metadata"].read_text())
        assert meta["split"] == e["split"] and meta["style"]["family"] == e["family"]
        for vp, views in meta["views"].items():
            assert [v["view"] for v in views] == list(range(36))
            for v in views:
                assert v["room"] in ROOM_TYPES
                assert 0.95 < sum(v["objects"].values()) <= 1.0 + 1e-3  # only specks < 0.2% dropped; 4-digit rounding
            # looking down (views 0-11) sees the floor, looking up (24-35) the ceiling

            def mean(cls, vs):
                return np.mean([sum(v["objects"].get(c, 0) for c in cls) for v in vs])
            ground = ("floor", "rug", "stairs")
            assert mean(ground, views[:12]) > 0.1 and mean(["floor", "rug"], views[24:]) < 0.02
            # above: the ceiling, or at the foot of a two-floor house's stairs their flight overhead
            assert mean(["ceiling", "light", "stairs"], views[24:]) > 0.03 and mean(["ceiling"], views[:12]) < 0.01


def test_houses_draw_from_the_population(test_config):
    """The test world splits by house (the default's protocol): every house's family from families.all."""
    cfg = test_config["world"]
    assert cfg["split"] == "house"
    assert {e["family"] for e in plan(test_config["seed"], cfg)} <= set(cfg["families"]["all"])
    default = yaml.safe_load((ROOT / "config.yaml").read_text())["world"]["families"]
    assert set(default["all"]) == set(default["train"]) | set(default["heldout"])
    assert not set(default["train"]) & set(default["heldout"])  # the style protocol: no look on both sides


def test_episodes_are_shortest_paths_of_at_least_5m(world_dir, test_config):
    graphs = _graphs(world_dir, test_config)
    scans = load_scans(world_dir / "connectivity" / "scans.txt")
    splits = json.loads((world_dir / "annotations" / "splits.json").read_text())
    ids = []
    for split in ("train", "val_seen", "val_unseen", "test"):
        items = load_r2r(world_dir / "annotations" / f"R2R_{split}.json", scans)
        assert items, split
        for it in items:
            g = graphs[it["scan"]]
            assert it["scan"] in splits[split]
            path = it["path"]
            assert 4 <= len(path) <= 7
            assert all(g.graph.has_edge(a, b) for a, b in zip(path, path[1:]))
            assert g.path_length(path) == pytest.approx(g.distance(path[0], path[-1]), abs=1e-6)
            assert it["distance"] == pytest.approx(g.distance(path[0], path[-1]), abs=1e-5) and it["distance"] >= 5.0
            assert len(it["instructions"]) == 3 and len(set(it["instructions"])) >= 2
            assert 0 <= it["heading"] < 2 * math.pi
            ids.append(it["path_id"])
    assert len(ids) == len(set(ids))
    train = {(i["scan"], i["path"][0], i["path"][-1]) for i in load_r2r(world_dir / "annotations" / "R2R_train.json")}
    seen = {(i["scan"], i["path"][0], i["path"][-1]) for i in load_r2r(world_dir / "annotations" / "R2R_val_seen.json")}
    assert not train & seen, "val_seen has new paths in the training houses"
    assert set(splits["val_unseen"]).isdisjoint(splits["train"])


def test_ndh_items_are_cvdn_games_whose_dialog_leads_along_a_shortest_path(world_dir, test_config):
    """NDH_{split}.json pass the evaluator's validation (as a CVDN download would) in NDH's layout
    (the test split without its training-time fields); the end region is one whole room holding
    the target; the navigator's way, nav_history then player_path, is a shortest path from the
    game's start into the region, the dialog's stretches two moves each along it; the planner
    path is the next 5 steps of it."""
    from panogenpp.eval import load_episodes
    from panogenpp.mp3d import NDH_TRAINING, load_ndh

    graphs = _graphs(world_dir, test_config)
    splits = json.loads((world_dir / "annotations" / "splits.json").read_text())
    ids = []
    for split in ("train", "val_seen", "val_unseen", "test"):
        path = world_dir / "annotations" / f"NDH_{split}.json"
        items = load_ndh(path)
        assert items and len(load_episodes(path, world_dir / "connectivity")) == len(items), split
        for it in items:
            assert it["scan"] in splits[split]
            start, history, turns = it["start_pano"]["pano"], it["nav_history"], it["dialog_history"]
            assert history[-1] == start and len(history) % 2 == 1  # two moves per answer
            assert [t["role"] for t in turns] == ["navigator", "oracle"] * ((len(history) + 1) // 2)
            assert [t["nav_idx"] for t in turns[::2]] == list(range(0, len(history), 2))  # where each was asked
            ids.append(it["inst_idx"])
            if split == "test":
                assert not set(NDH_TRAINING) & set(it), "the test split hides its training-time fields"
                continue
            g, meta = graphs[it["scan"]], json.loads(scan_paths(world_dir, it["scan"])["metadata"].read_text())
            room_of = {v["image_id"]: v["room"] for v in meta["viewpoints"]}
            (room,) = {room_of[e] for e in it["end_panos"]}
            assert set(it["end_panos"]) == {v for v in g.nodes if room_of[v] == room}  # the whole room
            assert it["target"] in {o["class"] for o in meta["objects"] if o["room"] == room}
            assert it["target"] in turns[0]["message"]
            d_e = lambda v: min(g.distance(v, e) for e in it["end_panos"])  # noqa: E731
            player = it["player_path"]
            assert player[0] == start and player[-1] in it["end_panos"]
            assert it["planner_path"] == player[:6]
            way = history + player[1:]
            assert all(g.graph.has_edge(a, b) for a, b in zip(way, way[1:]))
            assert g.path_length(way) == pytest.approx(d_e(way[0]), abs=1e-6) and d_e(way[0]) >= 5.0
            assert start not in it["end_panos"]
    assert len(ids) == len(set(ids))


def test_each_instruction_names_rooms_or_objects_on_its_path(world_dir, test_config):
    for e in plan(test_config["seed"], test_config["world"]):
        meta = json.loads(scan_paths(world_dir, e["scan"])["metadata"].read_text())
        room_of = {v["image_id"]: meta["rooms"][v["room"]]["type"] for v in meta["viewpoints"]}
        vroom = {v["image_id"]: v["room"] for v in meta["viewpoints"]}
        for split in ("train", "val_seen", "val_unseen", "test"):
            for it in load_r2r(world_dir / "annotations" / f"R2R_{split}.json"):
                if it["scan"] != e["scan"]:
                    continue
                names = {room_of[p] for p in it["path"]}
                names |= {o["class"] for o in meta["objects"] if o["room"] in {vroom[p] for p in it["path"]}}
                for text in it["instructions"]:
                    assert any(n in text.lower() for n in names if n != "stairs" or "stairs" in text), text


def test_r4r_joins_paths_like_r4r(world_dir, test_config):
    graphs = _graphs(world_dir, test_config)
    r2r = {i["path_id"]: i for i in load_r2r(world_dir / "annotations" / "R2R_train.json")}
    r4r = load_r2r(world_dir / "annotations" / "R4R_train.json")
    assert r4r
    for it in r4r:
        a, b = r2r[it["first_path_id"]], r2r[it["second_path_id"]]
        g = graphs[it["scan"]]
        gap = g.distance(a["path"][-1], b["path"][0])
        assert gap <= 3.0
        assert it["path"][:len(a["path"]) - 1] == a["path"][:-1] and it["path"][-(len(b["path"]) - 1):] == b["path"][1:]
        assert it["distance"] == pytest.approx(a["distance"] + gap + b["distance"], abs=1e-5)
        assert (len(it["instructions"]) == 9
                and it["instructions"][0] == f"{a['instructions'][0]} {b['instructions'][0]}")


def test_every_format_round_trips(world_dir, test_config, tmp_path):
    for e in plan(test_config["seed"], test_config["world"]):
        src = scan_paths(world_dir, e["scan"])["connectivity"]
        write_connectivity(tmp_path / src.name, load_connectivity(src))
        assert (tmp_path / src.name).read_bytes() == src.read_bytes()
    for f in sorted((world_dir / "annotations").glob("R*_*.json")):
        write_r2r(tmp_path / f.name, load_r2r(f))
        assert (tmp_path / f.name).read_bytes() == f.read_bytes(), f.name


def _digest(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.workflow  # the whole test world again in another process: the slow tier
def test_same_seed_same_bytes_across_processes(world_dir, test_config, tmp_path):
    cfg = dict(test_config)
    cfg_path = tmp_path / "cfg.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "again"
    # another process, another hash seed: the same bytes as the fixture's in-process world
    env = {"PYTHONHASHSEED": "123", "PATH": "/usr/bin:/bin"}
    subprocess.run([sys.executable, "-m", "panogenpp.world", "--config", str(cfg_path), "--out", str(out)],
                   check=True, env=env, capture_output=True)
    assert _digest(out) == _digest(world_dir)


def test_skybox_faces_agree_with_direct_perspective_render(houses):
    h = houses[0]
    r = Renderer(h)
    size = 128
    for vp in (0, len(h.viewpoints) // 2):
        faces = np.stack(r.skybox(vp, size)).astype(np.float64)
        rot = h.viewpoints[vp].rotation
        for heading, elev in ((0.3, 0.0), (2.0, -0.5), (4.0, 0.6)):
            direct, _, _ = r.perspective(vp, heading, elev, 80, 60, math.radians(60))
            dirs = G.perspective_rays(heading, elev, 80, 60, math.radians(60))

            def via(R):
                face, u, v = G.cube_lookup(dirs @ R)  # world -> skybox frame: R^T d
                col = np.clip(((u + 1) / 2 * size).astype(int), 0, size - 1)
                row = np.clip(((v + 1) / 2 * size).astype(int), 0, size - 1)
                return faces[face, row, col]

            def psnr(a):
                return 10 * np.log10(255 ** 2 / np.mean((a - direct.astype(np.float64)) ** 2))

            good = psnr(via(rot))
            assert good > 20, good
            # a reader that ignores the pose's rotation gets a different picture
            assert psnr(via(np.eye(3))) < good - 6


def test_room_finishes_give_each_room_its_walls_and_floor():
    """With world.room_finishes the rays from a viewpoint straight down and to the walls of its room
    hit that room type's finish (ROOM_FINISHES), from both sides of a shared wall; the layout, the
    viewpoints and the other materials are those of the same house without finishes."""
    from panogenpp.world.styles import MATERIAL_ID, MATERIALS, ROOM_FINISHES

    checked = {"floor": set(), "wall": set()}
    for k in range(8):
        plain = generate_house(3, "train", k, "warm", HOUSE_CFG)
        house = generate_house(3, "train", k, "warm", {**HOUSE_CFG, "room_finishes": True})
        assert [v.image_id for v in house.viewpoints] == [v.image_id for v in plain.viewpoints]
        assert np.array_equal(house.unobstructed, plain.unobstructed)
        n_old = MATERIAL_ID["light"] + 1  # the materials a house without finishes uses
        assert np.array_equal(house.style.colors[:n_old], plain.style.colors[:n_old])
        assert house.style.to_json()["finishes"]["bedroom"] == {"wall": "wallpaper", "floor": "carpet"}
        assert "finishes" not in plain.style.to_json()
        r = Renderer(house)
        for i, v in enumerate(house.viewpoints):
            room = house.rooms[v.room]
            if v.doorway is not None or room.type == "stairs":
                continue
            wall, floor = ROOM_FINISHES[room.type]
            down = np.array([[[0.0, 0.0, -1.0]]])
            box, _, _ = r.cast(v.position, down)
            if house.cls[box[0, 0]] == CLASS_ID["floor"]:
                assert MATERIALS[house.mat[box[0, 0]]] == floor, (room.type, k)
                checked["floor"].add(room.type)
            for d in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                ray = np.array([[[d[0], d[1], 0.3]]]) / np.hypot(1, 0.3)  # above the furniture
                box, t, _ = r.cast(v.position, ray)
                b = box[0, 0]
                hit = v.position + t[0, 0] * ray[0, 0]
                x0, y0, x1, y1 = room.rect
                own = x0 - 0.07 < hit[0] < x1 + 0.07 and y0 - 0.07 < hit[1] < y1 + 0.07
                if b >= 0 and house.cls[b] == CLASS_ID["wall"] and own and hit[2] < room.z1:
                    assert MATERIALS[house.mat[b]] == wall, (room.type, k, d)
                    checked["wall"].add(room.type)
    assert {"bedroom", "kitchen", "bathroom", "living room"} <= checked["floor"], checked
    assert {"bedroom", "kitchen", "bathroom", "living room"} <= checked["wall"], checked


# ----------------------------------------------------------------------------- REVERIE

SPLIT_NAMES = ("train", "val_seen", "val_unseen", "test")


@pytest.fixture(scope="module")
def world_houses(test_config):
    """The test world's houses as the world drew them (the same seed and config as world_dir's)."""
    cfg = test_config["world"]
    return {e["scan"]: house_of(test_config["seed"], cfg, e) for e in plan(test_config["seed"], cfg)}


def _meta(world_dir, scan):
    return json.loads(scan_paths(world_dir, scan)["metadata"].read_text())


def test_a_placement_gives_one_instance_per_connected_group_of_its_class():
    """A 5 m bedroom gets the double bed: its four boxes are one bed, its two nightstands two;
    a 5 m dining room's set is one table (top and legs) and four chairs (seat and back each)."""
    from panogenpp.world.layout import CLASSES, Room, _Boxes, _furnish

    for room_type, expected in (("bedroom", {"bed": [4], "nightstand": [1, 1], "lamp": [1]}),
                                ("dining room", {"dining table": [5], "chair": [2, 2, 2, 2]})):
        boxes = _Boxes()
        _furnish(np.random.default_rng(0), boxes, [Room(0, room_type, 0, (0.0, 0.0, 5.0, 5.0), 0.0, 2.7)], [])
        lo, hi, _, cls, _ = boxes.arrays()
        obj = boxes.box_obj()
        inst = boxes.instances
        assert [o["id"] for o in inst] == list(range(len(inst))) and (obj >= 0).all()
        for c, n_boxes in expected.items():  # the boxes of each instance of the class
            assert [(obj == o["id"]).sum() for o in inst if o["class"] == c] == n_boxes, (room_type, c)
        for o in inst:  # an instance is the union of its boxes, all of its class
            m = obj == o["id"]
            assert {CLASSES[c] for c in cls[m]} == {o["class"]}
            assert np.allclose(lo[m].min(0), o["lo"]) and np.allclose(hi[m].max(0), o["hi"])


def test_only_furniture_boxes_belong_to_instances(houses):
    building = [CLASS_ID[c] for c in ("wall", "floor", "ceiling", "door", "window", "stairs", "light")]
    for h in houses:
        assert len(h.box_obj) == len(h.lo)
        assert np.array_equal(h.box_obj < 0, np.isin(h.cls, building)), h.scan
        beds = [o for o in h.instances if o["class"] == "bed"]
        assert len(beds) == sum(o["class"] == "bed" for o in h.objects)  # one bed per bed placement


def test_reverie_files_load_as_reverie_and_end_where_their_target_is_boxed(world_dir, test_config):
    """REVERIE_{split}.json and BBoxes.json pass the evaluator's validation (as REVERIE's download
    would): as many paths per house as R2R, shortest paths as R2R's, each ending at a viewpoint
    from which its target is boxed; path_ids unique across the splits. The test split as REVERIE's:
    `id`, the start, heading and instructions only (DUET's instr_id "{id}_{j}")."""
    from panogenpp.eval import load_episodes

    graphs = _graphs(world_dir, test_config)
    ann = world_dir / "annotations"
    splits = json.loads((ann / "splits.json").read_text())
    ids = []
    for split in SPLIT_NAMES:
        items = load_r2r(ann / f"REVERIE_{split}.json")
        episodes = load_episodes(ann / f"REVERIE_{split}.json", world_dir / "connectivity")
        assert len(items) == test_config["world"]["episodes"][split] * len(splits[split]) > 0, split
        assert len(episodes) == 3 * len(items)
        if split == "test":
            assert all(set(it) == {"id", "scan", "path", "heading", "instructions"} and len(it["path"]) == 1
                       for it in items)
            assert [ep["instr_id"] for ep in episodes] == [f"{it['id']}_{j}" for it in items for j in range(3)]
            continue
        for ep in episodes:
            assert ep["path"][-1] in ep["visible_from"] and ep["instr_id"].startswith(f"{ep['path_id']}_{ep['objId']}_")
        for it in items:
            g, path = graphs[it["scan"]], it["path"]
            assert it["scan"] in splits[split] and it["id"] == f"{it['path_id']}_{it['objId']}"
            assert 4 <= len(path) <= 7 and g.path_length(path) == pytest.approx(g.distance(path[0], path[-1]), abs=1e-6)
            assert it["distance"] == pytest.approx(g.distance(path[0], path[-1]), abs=1e-5) and it["distance"] >= 5.0
            assert len(set(it["instructions"])) == 3 and 0 <= it["heading"] < 2 * math.pi
            ids.append(it["path_id"])
    assert len(ids) == len(set(ids))
    boxes = json.loads((ann / "BBoxes.json").read_text())
    assert sorted(boxes) == sorted(f"{s}_{v}" for s, g in graphs.items() for v in g.nodes)  # every viewpoint


def test_reverie_commands_name_the_target_its_room_and_its_floor(world_dir):
    for split in SPLIT_NAMES[:-1]:  # the test split hides its targets
        for it in load_r2r(world_dir / "annotations" / f"REVERIE_{split}.json"):
            meta = _meta(world_dir, it["scan"])
            target = meta["instances"][it["objId"]]
            room = meta["rooms"][target["room"]]
            start = meta["rooms"][next(v["room"] for v in meta["viewpoints"] if v["image_id"] == it["path"][0])]
            for text in it["instructions"]:
                assert target["class"] in text and room["type"] in text, text
                up = "upstairs" in text or "floor above" in text
                down = "downstairs" in text or "floor below" in text
                assert (up, down) == (room["floor"] > start["floor"], room["floor"] < start["floor"]), text


def test_boxes_list_what_is_within_3m_and_in_sight(world_dir, world_houses):
    """Every boxed object's centre is at most 3 m from the camera; re-rendering two viewpoints'
    36 views at the metadata's size, an object with pixels in a view is boxed there exactly when
    it is within 3 m (and farther objects in sight exist, so the range matters)."""
    from panogenpp.world.build import META_SIZE

    far_seen = 0
    for scan, h in world_houses.items():
        bboxes = _meta(world_dir, scan)["bboxes"]
        centres = np.array([np.add(o["lo"], o["hi"]) / 2 for o in h.instances])
        r = Renderer(h)
        for i, v in enumerate(h.viewpoints):
            dist = np.linalg.norm(centres - v.position, axis=1)
            assert all(dist[int(o)] <= 3.0 for o in bboxes[v.image_id]), (scan, i)
            if i not in (0, len(h.viewpoints) // 2):
                continue
            for ix in range(36):
                _, _, _, box = r.perspective(i, *map(float, G.view_angles(ix)), *META_SIZE, math.radians(60),
                                             shade=False, boxes=True)
                seen = set(h.box_obj[box[box >= 0]]) - {-1}
                boxed = {int(o) for o, b in bboxes[v.image_id].items() if ix in b["visible_pos"]}
                assert boxed == {o for o in seen if dist[o] <= 3.0}, (scan, i, ix)
                far_seen += len(seen - boxed)
    assert far_seen > 0


def test_boxes_cover_their_objects_at_twice_the_resolution(world_dir, world_houses):
    """Each box of a sample (every fourth viewpoint), scaled to a 128x96 render of its view, holds
    its object there. The 64x48 box bounds the rays that hit the object; the 128x96 rays lie a
    quarter of a 64x48 pixel beside those, so a silhouette's edge found between two 64x48 rays
    shows at most one 128x96 pixel past the box (the 1 px margin), and a side of the box can lose
    up to one 128x96 pixel, which for the smallest boxes checked (3x3 at 64x48, 6x6 here) makes a
    4x4 bounding box of the mask: an area ratio of 36/16 = 2.25. Slivers thinner than that slip
    between the 64x48 rays along their length, so only boxes of 3x3 pixels or more are checked;
    90 % leaves room for pieces of the object showing through gaps narrower than a pixel."""
    checked = 0
    for scan, h in world_houses.items():
        bboxes = _meta(world_dir, scan)["bboxes"]
        r = Renderer(h)
        for i, v in list(enumerate(h.viewpoints))[::4]:
            by_view = {}
            for o, b in bboxes[v.image_id].items():
                for ix, (x, y, w, hh) in zip(b["visible_pos"], b["bbox2d"]):
                    if w >= 30 and hh >= 30:  # REVERIE's 640x480 pixels: 3x3 of the metadata's
                        by_view.setdefault(ix, []).append((int(o), np.array([x, y, x + w, y + hh]) / 5))
            for ix, entries in by_view.items():
                _, _, _, box = r.perspective(i, *map(float, G.view_angles(ix)), 128, 96, math.radians(60),
                                             shade=False, boxes=True)
                obj = np.where(box >= 0, h.box_obj[box], -1)
                for o, (c0, r0, c1, r1) in entries:
                    rows, cols = np.nonzero(obj == o)
                    assert len(rows), (scan, i, ix, o)
                    inside = (cols >= c0 - 1) & (cols < c1 + 1) & (rows >= r0 - 1) & (rows < r1 + 1)
                    assert inside.mean() >= 0.9, (scan, i, ix, o, inside.mean())
                    mask_box = (np.ptp(cols) + 1) * (np.ptp(rows) + 1)
                    assert (c1 - c0) * (r1 - r0) <= 2.25 * mask_box, (scan, i, ix, o)
                    checked += 1
    assert checked >= 100
