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
from panogenpp.world import plan, scan_paths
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
            assert mean(["ceiling", "light"], views[24:]) > 0.03 and mean(["ceiling"], views[:12]) < 0.01


def test_heldout_houses_use_other_styles(test_config):
    cfg = test_config["world"]
    for e in plan(test_config["seed"], cfg):
        fams = cfg["families"]["train" if e["split"] == "train" else "heldout"]
        assert e["family"] in fams
    assert not set(cfg["families"]["train"]) & set(cfg["families"]["heldout"])
    default = yaml.safe_load((ROOT / "config.yaml").read_text())["world"]["families"]
    assert not set(default["train"]) & set(default["heldout"])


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
    """NDH_{split}.json pass the evaluator's validation (as a CVDN download would); the end region
    is one whole room holding the target; the dialog's stretches, joined, are a shortest path from
    the game's start toward the region, and the item starts where the last answer's stretch starts."""
    from panogenpp.eval import load_episodes
    from panogenpp.mp3d import load_ndh

    graphs = _graphs(world_dir, test_config)
    splits = json.loads((world_dir / "annotations" / "splits.json").read_text())
    ids = []
    for split in ("train", "val_seen", "val_unseen", "test"):
        path = world_dir / "annotations" / f"NDH_{split}.json"
        items = load_ndh(path)
        assert items and len(load_episodes(path, world_dir / "connectivity")) == len(items), split
        for it in items:
            g, meta = graphs[it["scan"]], json.loads(scan_paths(world_dir, it["scan"])["metadata"].read_text())
            assert it["scan"] in splits[split]
            room_of = {v["image_id"]: v["room"] for v in meta["viewpoints"]}
            (room,) = {room_of[e] for e in it["end_panos"]}
            assert set(it["end_panos"]) == {v for v in g.nodes if room_of[v] == room}  # the whole room
            assert it["target"] in {o["class"] for o in meta["objects"] if o["room"] == room}
            start = it["start_pano"]["pano"]
            d_e = lambda v: min(g.distance(v, e) for e in it["end_panos"])  # noqa: E731
            planner = it["planner_nav_steps"]
            assert planner[0] == start and planner[-1] in it["end_panos"]
            assert g.path_length(planner) == pytest.approx(d_e(start), abs=1e-6)  # a shortest way in
            turns = it["dialog_history"]
            assert [t["role"] for t in turns] == ["navigator", "oracle"] * (it["nav_idx"] + 1)
            assert it["target"] in turns[0]["message"]
            # the answers so far covered two moves each, along a shortest path from the game's start
            walked = it["player_path"]
            assert walked[-1] == start and len(walked) - 1 == 2 * it["nav_idx"]
            way = walked + planner[1:]
            assert all(g.graph.has_edge(a, b) for a, b in zip(way, way[1:]))
            assert g.path_length(way) == pytest.approx(d_e(way[0]), abs=1e-6) and d_e(way[0]) >= 5.0
            assert start not in it["end_panos"]
            ids.append(it["inst_idx"])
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
        assert len(it["instructions"]) == 9 and it["instructions"][0] == f"{a['instructions'][0]} {b['instructions'][0]}"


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
