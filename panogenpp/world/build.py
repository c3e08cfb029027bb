"""Write the synthetic world in the Matterport3D / R2R file layout.

    {data}/connectivity/{scan}_connectivity.json, scans.txt
    {data}/v1/scans/{scan}/matterport_skybox_images/{pano}_skybox{0..5}_sami.jpg (+ _skybox_small.jpg)
    {data}/v1/scans/{scan}/world_metadata.json   rooms, objects, style, per-view metadata
    {data}/annotations/R2R_{split}.json, R4R_{split}.json, splits.json
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from .. import geometry
from ..errors import PanogenError, exit_on_error
from ..io import atomic_dir, write_json
from ..mp3d import ScanGraph, Viewpoint, load_connectivity, write_connectivity, write_r2r, write_scans
from ..seeding import rng as make_rng
from .episodes import make_ndh, make_r2r, make_r4r
from .layout import House, generate_house, scan_id
from .render import Renderer, class_fractions

SPLITS = ("train", "val_unseen", "test")
EPISODE_SPLITS = ("train", "val_seen", "val_unseen", "test")
R4R_SPLITS = ("train", "val_seen", "val_unseen")
META_SIZE = (64, 48)  # per-view metadata is measured on a small render of each of the 36 views


def plan(seed: int, wcfg: dict) -> list[dict]:
    """The world's scans: id, split, index and style family, cheap enough for DAG building."""
    out = []
    for split in SPLITS:
        families = wcfg["families"]["train" if split == "train" else "heldout"]
        for k in range(wcfg["houses"][split]):
            family = families[int(make_rng(seed, "family", split, k).integers(len(families)))]
            out.append({"scan": scan_id(seed, split, k), "split": split, "index": k, "family": family})
    return out


def scan_paths(data_dir: str | Path, scan: str) -> dict[str, Path]:
    d = Path(data_dir)
    return {
        "connectivity": d / "connectivity" / f"{scan}_connectivity.json",
        "skybox": d / "v1" / "scans" / scan / "matterport_skybox_images",
        "metadata": d / "v1" / "scans" / scan / "world_metadata.json",
    }


def _connectivity(house: House) -> list[Viewpoint]:
    vps = []
    for i, v in enumerate(house.viewpoints):
        pose = np.eye(4)
        pose[:3, :3] = v.rotation
        pose[:3, 3] = v.position
        vps.append(Viewpoint(
            image_id=v.image_id,
            pose=tuple(round(float(x), 9) for x in pose.ravel()),
            included=True,
            visible=tuple(bool(x) for x in house.visible[i]),
            unobstructed=tuple(bool(x) for x in house.unobstructed[i]),
            height=round(float(v.position[2] - v.floor_z), 6),
        ))
    return vps


def _house_meta(house: House, renderer: Renderer) -> dict:
    views = {}
    w, h = META_SIZE
    for i, v in enumerate(house.viewpoints):
        per_view = []
        for ix in range(geometry.N_VIEWS):
            hd, el = geometry.view_angles(ix)
            _, cls, room = renderer.perspective(i, float(hd), float(el), w, h, math.radians(60), shade=False)
            objects, rooms = class_fractions(cls, room, house)
            per_view.append({"view": ix, "room": house.rooms[v.room].type,
                             "objects": {k: f for k, f in sorted(objects.items(), key=lambda kv: -kv[1]) if f >= 0.002},
                             "rooms": rooms})
        views[v.image_id] = per_view
    return {
        "scan": house.scan,
        "split": house.split,
        "floors": house.floors,
        "style": house.style.to_json(),
        "rooms": [{"index": r.index, "type": r.type, "floor": r.floor, "rect": [round(x, 4) for x in r.rect],
                   "z0": r.z0, "z1": r.z1} for r in house.rooms],
        "objects": house.objects,
        "viewpoints": [{"image_id": v.image_id, "position": [round(float(x), 6) for x in v.position],
                        "floor_z": v.floor_z, "room": v.room, "doorway": v.doorway} for v in house.viewpoints],
        "views": views,
        "meta": house.meta,
    }


def write_scan(seed: int, wcfg: dict, entry: dict, data_dir: str | Path, progress: bool = True) -> None:
    """Generate, render and write one house. Each output is complete or absent."""
    house = generate_house(seed, entry["split"], entry["index"], entry["family"], wcfg)
    if house.scan != entry["scan"]:
        raise PanogenError(f"world: planned scan {entry['scan']} but generated {house.scan}")
    paths = scan_paths(data_dir, house.scan)
    renderer = Renderer(house)
    sky = wcfg["skybox"]
    with atomic_dir(paths["skybox"]) as tmp:
        for i, v in enumerate(tqdm(house.viewpoints, desc=f"render {house.scan}", disable=not progress)):
            faces = renderer.skybox(i, sky["size"], sky["supersample"])
            for f, img in enumerate(faces):
                Image.fromarray(img).save(tmp / f"{v.image_id}_skybox{f}_sami.jpg", quality=sky["jpeg_quality"])
            if sky["small"]:
                half = max(1, sky["size"] // 2)
                small = np.concatenate([np.asarray(Image.fromarray(f).resize((half, half), Image.BILINEAR)) for f in faces], 1)
                Image.fromarray(small).save(tmp / f"{v.image_id}_skybox_small.jpg", quality=sky["jpeg_quality"])
    write_json(paths["metadata"], _house_meta(house, renderer))
    write_connectivity(paths["connectivity"], _connectivity(house))


def write_annotations(seed: int, wcfg: dict, data_dir: str | Path) -> None:
    """R2R, R4R and CVDN/NDH episodes for every split, plus scans.txt and splits.json."""
    import json

    data_dir = Path(data_dir)
    entries = plan(seed, wcfg)
    graphs, metas = {}, {}
    for e in entries:
        p = scan_paths(data_dir, e["scan"])
        graphs[e["scan"]] = ScanGraph(load_connectivity(p["connectivity"]), scan=e["scan"])
        metas[e["scan"]] = json.loads(p["metadata"].read_text())
    n_paths = wcfg["episodes"]
    r2r = {s: [] for s in EPISODE_SPLITS}
    for e in entries:
        scan = e["scan"]
        rng = make_rng(seed, "episodes", scan)
        if e["split"] == "train":
            train = make_r2r(graphs[scan], metas[scan], n_paths["train"], rng)
            used = {(it["path"][0], it["path"][-1]) for it in train}
            r2r["train"] += train
            r2r["val_seen"] += make_r2r(graphs[scan], metas[scan], n_paths["val_seen"], rng, exclude=used)
        else:
            r2r[e["split"]] += make_r2r(graphs[scan], metas[scan], n_paths[e["split"]], rng)
    path_id = 0
    for split in EPISODE_SPLITS:
        for it in r2r[split]:
            it["path_id"] = path_id
            path_id += 1
    ann = data_dir / "annotations"
    for split in EPISODE_SPLITS:
        write_r2r(ann / f"R2R_{split}.json", r2r[split])
    for split in R4R_SPLITS:
        joined = make_r4r(r2r[split], graphs, wcfg["r4r"]["threshold"])
        cap = wcfg["r4r"]["max_paths"]
        if len(joined) > cap:  # keep a deterministic sample so the embedded world stays small
            keep = np.sort(make_rng(seed, "r4r", split).permutation(len(joined))[:cap])
            joined = [joined[i] for i in keep]
            for i, it in enumerate(joined):
                it["path_id"] = i
        write_r2r(ann / f"R4R_{split}.json", joined)
    ndh = {s: [] for s in EPISODE_SPLITS}  # CVDN: as many games per house as R2R paths, val_seen in train houses
    for e in entries:
        rng = make_rng(seed, "ndh", e["scan"])
        for split in ("train", "val_seen") if e["split"] == "train" else (e["split"],):
            ndh[split] += make_ndh(graphs[e["scan"]], metas[e["scan"]], n_paths[split], rng)
    game = 0  # one item per game here; unique across the splits, as instr_ids are in R2R
    for split in EPISODE_SPLITS:
        for it in ndh[split]:
            it.update(inst_idx=game, game_idx=game)
            game += 1
        write_r2r(ann / f"NDH_{split}.json", ndh[split])
    write_scans(data_dir / "connectivity" / "scans.txt", [e["scan"] for e in entries])
    splits = {s: [e["scan"] for e in entries if e["split"] == s] for s in SPLITS}
    splits["val_seen"] = splits["train"]
    write_json(ann / "splits.json", {s: splits[s] for s in EPISODE_SPLITS}, indent=1)


def main(argv: list[str] | None = None) -> None:
    from ..config import add_config_argument, load_config

    ap = argparse.ArgumentParser(prog="python -m panogenpp.world",
                                 description="Write the procedural world in Matterport3D/R2R formats.")
    ap.add_argument("--out", help="data folder (default: the config's data_dir)")
    ap.add_argument("--scan", action="append", help="only this scan (repeatable); default all, then annotations")
    add_config_argument(ap)
    args = ap.parse_args(argv)

    def run():
        cfg = load_config(*args.config)
        if cfg["world"] is None:
            raise PanogenError(f"{' + '.join(args.config)}: world is null (real data): no procedural world to write")
        out = args.out or cfg["data_dir"]
        entries = plan(cfg["seed"], cfg["world"])
        known = {e["scan"]: e for e in entries}
        for scan in args.scan or list(known):
            if scan not in known:
                raise PanogenError(f"--scan {scan}: not a scan of this world; known: {', '.join(known)}")
            write_scan(cfg["seed"], cfg["world"], known[scan], out)
        if not args.scan:
            write_annotations(cfg["seed"], cfg["world"], out)

    exit_on_error(run)
