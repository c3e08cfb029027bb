"""The controls that bracket what a generated set can give the agent (issue 44): two generated sets
written in the generated sets' layout, {out}/{viewpoint}/{ix}.png and generation.json, so that
panoramas, features, agents and tables take them as they take a diffusion set.

restyled (positive control, setting `restyle`): the world renders each covered viewpoint again in
another style drawn from the house's own distribution (panogenpp.world.build.restyled_house): new
palettes, materials, finishes and lighting, the same rooms, furniture and camera poses. Its views
take the originals' path: skybox faces at world.skybox's size written as its JPEG files, sliced by
the views rule's Slicer through the connectivity file's pose, so only the appearance differs. It
needs the procedural world (world: null, real data, has no renderer).

shuffled (negative control, setting `shuffle`): each covered viewpoint's 36 views are the original
views of another covered viewpoint (of any generated scan, never its own): a seeded derangement over
the covered viewpoints of all scans, the right appearance at the wrong place. It works on real data.

The covered viewpoints are the diffusion sets' (panogenpp.generation.select_viewpoints). Each scan is
staged and resumable as a generated scan is (generate_scan), and committed by commit_scan.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from . import geometry
from .errors import PanogenError
from .generation import commit_scan
from .io import atomic_dir, partial_dir, progress_bar, run_fingerprint
from .seeding import rng
from .views import JPG_QUALITY, Slicer, load_faces, read_views, view_path


def _write_record(folder: Path, record: dict) -> None:
    (folder / "generation.json").write_text(json.dumps(record, indent=1) + "\n")


def restyle_scan(name: str, seed: int, wcfg: dict | None, entry: dict, viewpoints: list, covered: list[str],
                 views_cfg: dict, out_dir: str | Path, progress: bool = True) -> int:
    """Write the restyled views of a scan's covered viewpoints (viewpoints: its connectivity, whose poses
    the originals were sliced through) into the staging folder of out_dir; returns how many now."""
    from .world.build import restyled_house, write_skybox
    from .world.render import Renderer

    if wcfg is None:
        raise PanogenError(f"generate.extra_sets.{name}: a restyle control renders the procedural world again, "
                           "and world is null (real data); leave it out of experiments.extra_rows and the targets")
    source = views_cfg["source"]
    if source == "equirect":
        raise PanogenError(f"generate.extra_sets.{name}: views.source equirect: the world writes skyboxes only; "
                           "use skybox or skybox_small")
    by_id = {v.image_id: v for v in viewpoints}
    stage = partial_dir(out_dir, run_fingerprint(
        {"set": name, "setting": "restyle", "seed": seed, "world": wcfg, "entry": entry, "views": views_cfg,
         "viewpoints": [[vp, np.asarray(by_id[vp].rotation).tolist()] for vp in covered]}))
    house = restyled_house(seed, wcfg, entry)
    index = {v.image_id: i for i, v in enumerate(house.viewpoints)}
    renderer, slicer = Renderer(house), Slicer(views_cfg["width"], views_cfg["height"], views_cfg["vfov"])
    done = 0
    for vp in progress_bar(covered, desc=f"{name} {entry['scan']}", progress=progress):
        if (stage / vp / "generation.json").exists():
            continue
        with tempfile.TemporaryDirectory(dir=stage, prefix=".skybox.") as sky:  # the files the world writes
            write_skybox(renderer, index[vp], wcfg["skybox"], Path(sky))
            views = slicer.from_cube(load_faces(sky, vp, source), by_id[vp].rotation)
        with atomic_dir(stage / vp) as tmp:
            for ix, img in enumerate(views):
                if views_cfg["format"] == "jpg":  # as the views rule stores the originals
                    img = _jpeg_round_trip(img)
                Image.fromarray(img).save(tmp / f"{ix}.png")
            _write_record(tmp, {"set": name, "setting": "restyle", "seed": seed, "scan": entry["scan"],
                                "viewpoint": vp, "style": house.style.to_json()})
        done += 1
    return done


def _jpeg_round_trip(img: np.ndarray) -> np.ndarray:
    import io

    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="JPEG", quality=JPG_QUALITY)
    return np.asarray(Image.open(buf).convert("RGB"))


def shuffle_sources(seed: int, covered: dict[str, list[str]]) -> dict[tuple[str, str], tuple[str, str]]:
    """(scan, viewpoint) -> the (scan, viewpoint) whose original views it gets: a uniform derangement
    (no viewpoint keeps its own) of every covered viewpoint of every scan, seeded from (seed, "shuffle")."""
    keys = [(scan, vp) for scan in sorted(covered) for vp in sorted(covered[scan])]
    if len(keys) < 2:
        raise PanogenError(f"shuffle control: {len(keys)} covered viewpoint(s); a viewpoint can only get another "
                           "one's views with 2 or more (generate.splits, generate.max_per_scan)")
    g = rng(seed, "shuffle")
    while True:  # rejection: a uniform permutation without a fixed point (about e draws)
        perm = g.permutation(len(keys))
        if not np.any(perm == np.arange(len(keys))):
            return {k: keys[int(j)] for k, j in zip(keys, perm)}


def shuffle_scan(name: str, seed: int, scan: str, sources: dict, views_dir: str | Path, fmt: str,
                 out_dir: str | Path) -> int:
    """Write a scan's shuffled viewpoints (sources: shuffle_sources) into out_dir's staging folder: the
    source's png views copied byte for byte, jpg ones decoded into png (their pixels unchanged)."""
    mine = {vp: src for (s, vp), src in sources.items() if s == scan}
    stage = partial_dir(out_dir, run_fingerprint(
        {"set": name, "setting": "shuffle", "seed": seed, "format": fmt,
         "sources": [[vp, *mine[vp]] for vp in sorted(mine)]},
        views=sorted({str(Path(views_dir) / s) for s, _ in mine.values()})))
    done = 0
    for vp, (src_scan, src_vp) in sorted(mine.items()):
        if (stage / vp / "generation.json").exists():
            continue
        folder = Path(views_dir) / src_scan
        views = read_views(folder, src_vp, fmt)  # all there, readable and of one size, before any is copied
        with atomic_dir(stage / vp) as tmp:
            for ix in range(geometry.N_VIEWS):
                if fmt == "png":
                    shutil.copyfile(view_path(folder, src_vp, ix, fmt), tmp / f"{ix}.png")
                else:
                    Image.fromarray(views[ix]).save(tmp / f"{ix}.png")
            _write_record(tmp, {"set": name, "setting": "shuffle", "seed": seed, "scan": scan, "viewpoint": vp,
                                "source": {"scan": src_scan, "viewpoint": src_vp}})
        done += 1
    return done


def commit_scans(out_dirs) -> None:
    """Every scan of a job appears together, once all are finished (as a job of generate's)."""
    for out_dir in out_dirs:
        commit_scan(out_dir)
