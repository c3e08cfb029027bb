"""A static, offline viewer of the environments: every scan's viewpoints, the original panorama
beside each generated set's, the 36 views with their captions, and steps to a neighbour or along
an R2R path.

It opens from the file system (no server, no network): Chromium blocks fetch() of local files and
treats a local image as another origin, whose pixels a canvas may not read. So the data is a
script (`data.js`, `window.VIEWER_DATA = ...`) and each panorama a script holding its JPEG as a
data: URL (`panoramas/{set}/{scan}/{viewpoint}.js`), which the page's own equirect-to-perspective
renderer (static/viewer.js) may read; the 36 views, only shown, are plain JPEG sheets
(`views/{set}/{scan}/{viewpoint}.jpg`, 12 headings across, elevations +30, 0, -30 down).
"""

from __future__ import annotations

import base64
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
from PIL import Image

from ..captions.jsonl import N_VIEWS, read_captions
from ..errors import PanogenError, rebuild_command
from ..generation.figure import read_rgba
from ..io import atomic_dir
from ..mp3d import load_graph, load_r2r
from ..views import read_views

STATIC = Path(__file__).parent / "static"
JPEG_QUALITY = 90
VIEW_WIDTH = 160  # the views' sheet shows thumbnails: real 640 x 480 views are cut to this width
HEADINGS = 12  # the 36 views: 12 headings x 3 elevations (FORMATS.md section 3)
GREY = 0.5  # what no view covers (alpha 0), as the generation figure shows it


def _move_heading(graph, u: str, v: str) -> float:
    """Heading in degrees, 0..360, of the step u -> v (FORMATS.md section 3: atan2(t_x, t_y))."""
    t = graph.positions[v] - graph.positions[u]
    return math.degrees(math.atan2(t[0], t[1])) % 360


def _panorama_viewpoints(panoramas_dir: Path, set_name: str, scan: str) -> list[str]:
    folder = panoramas_dir / set_name / scan
    if not folder.is_dir():
        raise PanogenError(f"{folder}: panorama folder missing; stitch it: {rebuild_command(folder)}")
    return sorted(p.stem for p in folder.glob("*.png"))


def _scan_paths(annotation_files, scans) -> dict[str, list[dict]]:
    """Each scan's R2R paths of two viewpoints or more (a one-viewpoint path has no step)."""
    paths: dict[str, list[dict]] = {scan: [] for scan in scans}
    for file in map(Path, annotation_files):
        split = file.stem.removeprefix("R2R_")
        for item in load_r2r(file):
            if item["scan"] in paths and len(item["path"]) > 1:
                paths[item["scan"]].append({"split": split, "path_id": item["path_id"], "path": item["path"],
                                            "instruction": item["instructions"][0] if item["instructions"] else ""})
    return paths


def _captions(caption_file: Path, scan: str) -> dict[str, list[str]]:
    """viewpoint -> its 36 captions in view order ("" for a view the file lacks)."""
    out: dict[str, list[str]] = {}
    for record in read_captions(caption_file):
        if record["scan"] != scan:
            raise PanogenError(f"{caption_file}: a record of scan {record['scan']!r} in the file of scan {scan}; "
                               f"caption the scan again: {rebuild_command(caption_file)}")
        out.setdefault(record["viewpoint"], [""] * N_VIEWS)[record["view"]] = record["caption"]
    return out


def viewer_data(sets: dict[str, str], scans: dict[str, str], panoramas_dir, connectivity_dir,
                caption_files: dict[str, str | Path], annotation_files) -> dict:
    """What the page shows: `sets` (id -> label, "original" first), per scan (`scans`: id -> split)
    its viewpoints (those of the original panoramas), each with its navigable neighbours (and the
    heading of the step to each), the sets stitched there and its captions, and the scan's R2R paths."""
    panoramas_dir = Path(panoramas_dir)
    paths = _scan_paths(annotation_files, scans)
    out = {"sets": [{"id": s, "label": label} for s, label in sets.items()], "scans": {}}
    for scan, split in scans.items():
        graph = load_graph(connectivity_dir, scan)
        shown = _panorama_viewpoints(panoramas_dir, "original", scan)
        for vp in shown:
            if vp not in graph.viewpoints:
                folder = panoramas_dir / "original" / scan
                raise PanogenError(f"{folder / (vp + '.png')}: viewpoint {vp} is not an included viewpoint of "
                                   f"{connectivity_dir}/{scan}_connectivity.json; stitch the scan again: "
                                   f"{rebuild_command(folder)}")
        # a generated set has panoramas of its generated scans only (the rule's inputs): none elsewhere
        present = {s: set(_panorama_viewpoints(panoramas_dir, s, scan))
                   if s == "original" or (panoramas_dir / s / scan).is_dir() else set() for s in sets}
        captions = _captions(Path(caption_files[scan]), scan) if scan in caption_files else {}
        viewpoints = {}
        for vp in shown:
            viewpoints[vp] = {
                "neighbours": [{"id": n, "heading": round(_move_heading(graph, vp, n), 1)}
                               for n in graph.neighbours(vp) if n in present["original"]],
                "sets": [s for s in sets if vp in present[s]],
                "captions": captions.get(vp),
            }
        out["scans"][scan] = {"split": split, "viewpoints": viewpoints,
                              "paths": [p for p in paths[scan] if all(v in viewpoints for v in p["path"])]}
    return out


def _jpeg(rgb: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="JPEG", quality=JPEG_QUALITY)
    return buffer.getvalue()


def panorama_script(panorama: Path, key: str) -> str:
    """The panorama, composited onto grey, as a JPEG data: URL handed to the page's loader."""
    rgba = read_rgba(panorama, panorama.parent)
    rgb = rgba[..., :3] * rgba[..., 3:] + GREY * (1 - rgba[..., 3:])
    url = "data:image/jpeg;base64," + base64.b64encode(_jpeg((rgb * 255 + 0.5).astype(np.uint8))).decode("ascii")
    return f"viewerPanorama({json.dumps(key)}, {json.dumps(url)});\n"


def views_sheet(views: np.ndarray) -> np.ndarray:
    """(36, h, w, 3) -> one image of 12 headings across and 3 rows, the +30 degree views on top."""
    n, h, w, _ = views.shape
    if w > VIEW_WIDTH:
        size = (VIEW_WIDTH, round(h * VIEW_WIDTH / w))
        views = np.stack([np.asarray(Image.fromarray(v).resize(size, Image.BILINEAR)) for v in views])
        h, w = size[1], size[0]
    rows = n // HEADINGS  # view ix has elevation row ix // 12 (0: -30 degrees), heading ix % 12
    grid = views.reshape(rows, HEADINGS, h, w, 3)[::-1]
    return grid.transpose(0, 2, 1, 3, 4).reshape(rows * h, HEADINGS * w, 3)


def build_viewer(out_dir, note: str, sets: dict[str, str], scans: dict[str, str], panoramas_dir,
                 views_dirs: dict[str, dict], views_format: str, connectivity_dir,
                 caption_files: dict[str, str | Path], annotation_files) -> dict:
    """Write the viewer folder (index.html, viewer.js, data.js, the panoramas and the views' sheets)
    atomically, with `note` (e.g. why no generated set is shown) on the page; `views_dirs[set][scan]`
    is a scan's views folder in a set. Returns the data."""
    data = viewer_data(sets, scans, panoramas_dir, connectivity_dir, caption_files, annotation_files)
    data["note"] = note
    with atomic_dir(out_dir) as tmp:
        for name in ("index.html", "viewer.js"):
            shutil.copy(STATIC / name, tmp / name)
        for scan, entry in data["scans"].items():
            for vp, info in entry["viewpoints"].items():
                for s in info["sets"]:
                    pano = tmp / "panoramas" / s / scan / f"{vp}.js"
                    pano.parent.mkdir(parents=True, exist_ok=True)
                    pano.write_text(panorama_script(Path(panoramas_dir) / s / scan / f"{vp}.png", f"{s}/{scan}/{vp}"))
                    fmt = views_format if s == "original" else "png"  # generated views are PNG (rule generate)
                    sheet = tmp / "views" / s / scan / f"{vp}.jpg"
                    sheet.parent.mkdir(parents=True, exist_ok=True)
                    sheet.write_bytes(_jpeg(views_sheet(read_views(views_dirs[s][scan], vp, fmt))))
        (tmp / "data.js").write_text("window.VIEWER_DATA = " + json.dumps(data, ensure_ascii=False) + ";\n")
    return data
