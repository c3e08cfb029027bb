"""Write the synthetic world in the Matterport3D / R2R file layout.

    {data}/connectivity/{scan}_connectivity.json, scans.txt
    {data}/v1/scans/{scan}/matterport_skybox_images/{pano}_skybox{0..5}_sami.jpg (+ _skybox_small.jpg)
    {data}/v1/scans/{scan}/world_metadata.json   rooms, objects and their instances, style, per-view
                                                 metadata, each viewpoint's object boxes
    {data}/annotations/R2R_{split}.json, R4R_{split}.json, NDH_{split}.json, REVERIE_{split}.json
    {data}/annotations/BBoxes.json (REVERIE's object boxes), splits.json
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image

from .. import geometry
from ..errors import PanogenError, exit_on_error, read_json, rebuild_command
from ..io import atomic_dir, progress_bar, write_json
from ..mp3d import ScanGraph, Viewpoint, load_connectivity, write_connectivity, write_r2r, write_scans
from ..seeding import rng as make_rng
from .episodes import make_ndh, make_r2r, make_r4r, make_reverie, ndh_test_item, reverie_test_item
from .layout import House, generate_house, scan_id
from .render import Renderer, class_fractions
from .styles import draw_style

SPLITS = ("train", "val_unseen", "test")
EPISODE_SPLITS = ("train", "val_seen", "val_unseen", "test")
R4R_SPLITS = ("train", "val_seen", "val_unseen")
META_SIZE = (64, 48)  # per-view metadata is measured on a small render of each of the 36 views
REVERIE_SIZE = (640, 480)  # REVERIE's boxes are in pixels of its 640x480 views: 10x the metadata's
BOX_RANGE = 3.0  # metres from the camera to an object's centre: REVERIE boxes only objects this close
POPULATION = "house"  # the id stream of the house protocol's houses: no split among a house's keys


def plan(seed: int, wcfg: dict) -> list[dict]:
    """The world's scans: id, split, index and style family, cheap enough for DAG building.

    world.split "house" (R2R's protocol): the houses are one population, house i drawn from (seed, i)
    alone with its family from world.families.all, and a seeded permutation deals them to the splits,
    so no split's houses are chosen by look; index is the house's number in the population.
    "style" (a domain-shift world): each split's houses drawn apart, the training ones from
    world.families.train and the others from world.families.heldout; index counts within the split."""
    if wcfg["split"] == "style":
        return [_entry(seed, split, split, k, split_families(wcfg, split))
                for split in SPLITS for k in range(wcfg["houses"][split])]
    counts = [wcfg["houses"][split] for split in SPLITS]
    order = make_rng(seed, "split", POPULATION).permutation(sum(counts))
    ends = np.cumsum(counts)
    return [_entry(seed, POPULATION, split, int(i), split_families(wcfg, split))
            for split, end, n in zip(SPLITS, ends, counts) for i in sorted(order[end - n:end])]


def _entry(seed: int, stream: str, split: str, index: int, families: list[str]) -> dict:
    family = families[int(make_rng(seed, "family", stream, index).integers(len(families)))]
    return {"scan": scan_id(seed, stream, index), "split": split, "index": index, "family": family}


def house_of(seed: int, wcfg: dict, entry: dict) -> House:
    """The house of a plan() entry. Under the house protocol its draws key on (seed, index) alone, so
    its look and layout do not depend on the split it was dealt to; the split is only recorded."""
    stream = POPULATION if wcfg["split"] == "house" else entry["split"]
    return replace(generate_house(seed, stream, entry["index"], entry["family"], wcfg), split=entry["split"])


def split_families(wcfg: dict, split: str) -> list[str]:
    """The style families plan() draws a house of this split from."""
    if wcfg["split"] == "house":
        return wcfg["families"]["all"]
    return wcfg["families"]["train" if split == "train" else "heldout"]


def restyled_house(seed: int, wcfg: dict, entry: dict) -> House:
    """A plan entry's house as write_scan builds it, in another style of the same distribution: a family
    from the list plan() drew the house's from, then its palettes, materials, finishes and lighting, all
    seeded from (seed, "restyle", scan); rooms, furniture and viewpoints unchanged (panogenpp.controls)."""
    house = house_of(seed, wcfg, entry)
    g = make_rng(seed, "restyle", house.scan)
    families = split_families(wcfg, entry["split"])
    family = families[int(g.integers(len(families)))]
    return replace(house, style=draw_style(g, family, bool(wcfg["room_finishes"])))


def write_skybox(renderer: Renderer, vp: int, sky: dict, folder: Path) -> None:
    """Viewpoint vp's six skybox faces (and, with sky's small, the strip of half-size faces) as
    Matterport3D's JPEG files in folder, at sky's size, supersampling and quality."""
    image_id = renderer.house.viewpoints[vp].image_id
    faces = renderer.skybox(vp, sky["size"], sky["supersample"])
    for f, img in enumerate(faces):
        Image.fromarray(img).save(folder / f"{image_id}_skybox{f}_sami.jpg", quality=sky["jpeg_quality"])
    if sky["small"]:
        half = max(1, sky["size"] // 2)
        small = np.concatenate([np.asarray(Image.fromarray(f).resize((half, half), Image.BILINEAR))
                                for f in faces], 1)
        Image.fromarray(small).save(folder / f"{image_id}_skybox_small.jpg", quality=sky["jpeg_quality"])


def scan_paths(data_dir: str | Path, scan: str) -> dict[str, Path]:
    d = Path(data_dir)
    return {
        "connectivity": d / "connectivity" / f"{scan}_connectivity.json",
        "skybox": d / "v1" / "scans" / scan / "matterport_skybox_images",
        "metadata": d / "v1" / "scans" / scan / "world_metadata.json",
    }


META_KEYS = ("style", "rooms", "objects", "instances", "viewpoints", "views", "bboxes")


def load_metadata(data_dir: str | Path, scan: str, viewpoints: list[Viewpoint] | None = None,
                  keys: tuple[str, ...] = META_KEYS) -> dict:
    """A scan's world_metadata.json, checked: readable JSON with the keys its reader uses, of this
    scan, and (given the scan's connectivity) describing its viewpoints, so a spoilt file is one
    line that names it and the command that writes it again, not a KeyError further on."""
    path = scan_paths(data_dir, scan)["metadata"]
    if not path.is_file():
        raise PanogenError(f"{path}: world metadata not found; run the world rule "
                           "(python -m panogenpp.world) or pass the right --data-dir")
    rebuild = rebuild_command(path)
    meta = read_json(path, f"rebuild the corrupt world metadata: {rebuild}")
    missing = [k for k in ("scan", *keys) if k not in meta] if isinstance(meta, dict) else ["scan", *keys]
    if missing:
        raise PanogenError(f"{path}: corrupt world metadata (no {', '.join(missing)}); rebuild it: {rebuild}")
    if meta["scan"] != scan:
        raise PanogenError(f"{path}: the world metadata of scan {meta['scan']}, not of {scan}; rebuild it: {rebuild}")
    if viewpoints is not None:
        known = {v["image_id"] for v in meta["viewpoints"] if isinstance(v, dict) and "image_id" in v}
        unknown = sorted(v.image_id for v in viewpoints if v.image_id not in known)
        if unknown:
            raise PanogenError(f"{path}: no metadata for viewpoint {unknown[0]} of the scan's connectivity "
                               f"({len(unknown)} in all); the world's files disagree: rebuild it: {rebuild}")
    return meta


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
    views, bboxes = {}, {}
    w, h = META_SIZE
    px = REVERIE_SIZE[0] // w  # REVERIE pixels per metadata pixel
    centres = np.array([np.add(o["lo"], o["hi"]) / 2 for o in house.instances]).reshape(-1, 3)
    for i, v in enumerate(house.viewpoints):
        per_view, boxes = [], {}
        near = np.linalg.norm(centres - v.position, axis=1) <= BOX_RANGE
        for ix in range(geometry.N_VIEWS):
            hd, el = geometry.view_angles(ix)
            _, cls, room, box = renderer.perspective(i, float(hd), float(el), w, h, math.radians(60), shade=False,
                                                     boxes=True)
            objects, rooms = class_fractions(cls, room, house)
            per_view.append({"view": ix, "room": house.rooms[v.room].type,
                             "objects": {k: f for k, f in sorted(objects.items(), key=lambda kv: -kv[1]) if f >= 0.002},
                             "rooms": rooms})
            obj = np.where(box >= 0, house.box_obj[box], -1)
            for o in np.unique(obj[obj >= 0]):
                if near[o]:  # REVERIE's box of the object in this view: its pixels' bounds, [x, y, w, h]
                    rows, cols = np.nonzero(obj == o)
                    entry = boxes.setdefault(int(o), {"name": house.instances[o]["class"], "visible_pos": [],
                                                      "bbox2d": []})
                    entry["visible_pos"].append(ix)
                    entry["bbox2d"].append([int(px * cols.min()), int(px * rows.min()),
                                            int(px * (np.ptp(cols) + 1)), int(px * (np.ptp(rows) + 1))])
        views[v.image_id] = per_view
        bboxes[v.image_id] = {str(o): boxes[o] for o in sorted(boxes)}
    return {
        "scan": house.scan,
        "split": house.split,
        "floors": house.floors,
        "style": house.style.to_json(),
        "rooms": [{"index": r.index, "type": r.type, "floor": r.floor, "rect": [round(x, 4) for x in r.rect],
                   "z0": r.z0, "z1": r.z1} for r in house.rooms],
        "objects": house.objects,
        "instances": [{**o, "lo": [round(x, 4) for x in o["lo"]], "hi": [round(x, 4) for x in o["hi"]]}
                      for o in house.instances],
        "viewpoints": [{"image_id": v.image_id, "position": [round(float(x), 6) for x in v.position],
                        "floor_z": v.floor_z, "room": v.room, "doorway": v.doorway} for v in house.viewpoints],
        "views": views,
        "bboxes": bboxes,
        "meta": house.meta,
    }


def write_scan(seed: int, wcfg: dict, entry: dict, data_dir: str | Path, progress: bool = True) -> None:
    """Generate, render and write one house. Each output is complete or absent."""
    house = house_of(seed, wcfg, entry)
    if house.scan != entry["scan"]:
        raise PanogenError(f"world: planned scan {entry['scan']} but generated {house.scan}")
    paths = scan_paths(data_dir, house.scan)
    renderer = Renderer(house)
    sky = wcfg["skybox"]
    with atomic_dir(paths["skybox"]) as tmp:
        for i in progress_bar(range(len(house.viewpoints)), desc=f"render {house.scan}", progress=progress):
            write_skybox(renderer, i, sky, tmp)
    write_json(paths["metadata"], _house_meta(house, renderer))
    write_connectivity(paths["connectivity"], _connectivity(house))


def _per_house(seed: int, entries: list[dict], n_paths: dict, stream: str, make) -> dict[str, list[dict]]:
    """Items of every split from make(scan, n, rng, exclude), each house drawing from its own
    stream (seed, stream, scan): train and then val_seen (other (start, goal) pairs) in the
    training houses, val_unseen and test in theirs."""
    out = {s: [] for s in EPISODE_SPLITS}
    for e in entries:
        scan = e["scan"]
        rng = make_rng(seed, stream, scan)
        if e["split"] == "train":
            train = make(scan, n_paths["train"], rng, frozenset())
            out["train"] += train
            out["val_seen"] += make(scan, n_paths["val_seen"], rng, {(it["path"][0], it["path"][-1]) for it in train})
        else:
            out[e["split"]] += make(scan, n_paths[e["split"]], rng, frozenset())
    return out


def write_annotations(seed: int, wcfg: dict, data_dir: str | Path) -> None:
    """R2R, R4R, CVDN/NDH and REVERIE episodes for every split, REVERIE's BBoxes.json, scans.txt
    and splits.json."""
    data_dir = Path(data_dir)
    entries = plan(seed, wcfg)
    graphs, metas = {}, {}
    for e in entries:
        viewpoints = load_connectivity(scan_paths(data_dir, e["scan"])["connectivity"])
        graphs[e["scan"]] = ScanGraph(viewpoints, scan=e["scan"])
        metas[e["scan"]] = load_metadata(data_dir, e["scan"], viewpoints)
    n_paths = wcfg["episodes"]
    r2r = _per_house(seed, entries, n_paths, "episodes",
                     lambda scan, n, rng, used: make_r2r(graphs[scan], metas[scan], n, rng, exclude=used))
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
        # the test splits as the benchmarks release them: their goals hidden
        write_r2r(ann / f"NDH_{split}.json", [ndh_test_item(it) for it in ndh[split]] if split == "test"
                  else ndh[split])
    # REVERIE: as many paths per house as R2R, from a stream of its own (R2R's files stay as they were)
    reverie = _per_house(seed, entries, n_paths, "reverie",
                         lambda scan, n, rng, used: make_reverie(graphs[scan], metas[scan], n, rng, exclude=used))
    path_id = 0  # unique across the splits, as REVERIE's are
    for split in EPISODE_SPLITS:
        for it in reverie[split]:
            it.update(path_id=path_id, id=f"{path_id}_{it['objId']}")
            path_id += 1
        write_r2r(ann / f"REVERIE_{split}.json",
                  [reverie_test_item(it) for it in reverie[split]] if split == "test" else reverie[split])
    write_json(ann / "BBoxes.json", {f"{e['scan']}_{v['image_id']}": metas[e["scan"]]["bboxes"][v["image_id"]]
                                     for e in entries for v in metas[e["scan"]]["viewpoints"]})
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
