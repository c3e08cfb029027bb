"""Object features for REVERIE, in DUET's REVERIE layout.

One dataset per viewpoint, key "{scan}_{viewpoint}", shape (n_objects, D) float32 (n may be 0),
one row per object of the viewpoint's BBoxes.json entry (in the entry's order), from the same
encoder as the view features: the crop of the object's box in the view where that box is largest
(the first such view on a tie), the box scaled from REVERIE's 640 x 480 frame to the views' size.
Dataset attributes: `obj_ids` (n,), `directions` (n, 2) the heading and elevation (radians, world
frame as the views') of each box centre, `sizes` (n, 2) the box's width and height and `bboxes`
(n, 4) its [x, y, w, h], both in the 640 x 480 frame, `views` (n,) the view each row was cropped
from.  A generated set's file crops the same boxes out of its generated views.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import h5py
import numpy as np

from ..errors import PanogenError, check_id, rebuild_command
from ..geometry import camera_basis, heading_elevation, view_angles
from ..io import atomic_path, partial_dir, progress_bar, run_fingerprint
from ..mp3d import load_bboxes
from . import key
from .extract import read_panorama, viewpoint_folders

BOX_FRAME = (640, 480)  # REVERIE's boxes are given in the 640 x 480 views of the simulator


def box_direction(view: int, box, vfov: float) -> tuple[float, float]:
    """Heading and elevation of the centre of box [x, y, w, h] (BOX_FRAME pixels) in view `view`."""
    W, H = BOX_FRAME
    t = math.tan(vfov / 2)
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    heading, elevation = view_angles(view)
    f, r, u = camera_basis(float(heading), float(elevation))
    h, e = heading_elevation(f + (2 * cx / W - 1) * (W / H) * t * r + (1 - 2 * cy / H) * t * u)
    return float(h), float(e)


def crop(view: np.ndarray, box) -> np.ndarray:
    """The pixels of box [x, y, w, h] (BOX_FRAME) in a view of any size, at least one pixel."""
    H, W = view.shape[:2]
    sx, sy = W / BOX_FRAME[0], H / BOX_FRAME[1]
    x0, y0 = min(int(box[0] * sx), W - 1), min(int(box[1] * sy), H - 1)
    x1, y1 = (max(x0 + 1, min(W, math.ceil((box[0] + box[2]) * sx))),
              max(y0 + 1, min(H, math.ceil((box[1] + box[3]) * sy))))
    return view[y0:y1, x0:x1]


def viewpoint_objects(entry: dict, pano: np.ndarray, encoder, vfov: float):
    """(features (n, D), attributes) of one viewpoint's BBoxes.json entry {object id: box}."""
    ids, crops, attrs = [], [], {"directions": [], "sizes": [], "bboxes": [], "views": []}
    for obj_id, box in entry.items():
        if not box["visible_pos"]:
            continue
        areas = [b[2] * b[3] for b in box["bbox2d"]]
        k = int(np.argmax(areas))
        view, b = int(box["visible_pos"][k]), [float(v) for v in box["bbox2d"][k]]
        # crops differ in size: CLIP's processor resizes each one to its input
        crops.append(crop(pano[view], b))
        ids.append(int(obj_id))
        attrs["directions"].append(box_direction(view, b, vfov))
        attrs["sizes"].append(b[2:])
        attrs["bboxes"].append(b)
        attrs["views"].append(view)
    feats = np.stack([encoder.encode(c[None])[0] for c in crops]) if crops else np.zeros((0, encoder.dim), np.float32)
    out = {"obj_ids": np.asarray(ids, np.int64)}
    for name, width in (("directions", 2), ("sizes", 2), ("bboxes", 4)):
        out[name] = np.asarray(attrs[name], np.float32).reshape(-1, width)
    out["views"] = np.asarray(attrs["views"], np.int64)
    return feats.astype(np.float32), out


def load_boxes(path: str | Path) -> dict:
    """BBoxes.json as it is, once mp3d.load_bboxes has checked it."""
    load_bboxes(path)
    return json.loads(Path(path).read_text(encoding="utf-8"))


def encode_objects(encoder, folders: dict[str, str | Path], boxes_path, out, views: dict, progress: bool = True) -> int:
    """Write the object feature file `out` of one environment set (folders: scan -> its views
    folder; every viewpoint folder found gets a dataset, empty where BBoxes.json lists no visible
    object). Staged per scan like the view features, so a killed job keeps its finished scans."""
    boxes = load_boxes(boxes_path)
    settings = {"encoder": encoder.attrs(), "dtype": str(encoder.dtype), "views": views}
    stage = partial_dir(out, run_fingerprint(settings, folders=folders, boxes=boxes_path))
    shards = []
    for scan, folder in folders.items():
        shard = stage / f"{check_id(scan, 'scan', folder)}.hdf5"
        if not shard.exists():
            with atomic_path(shard) as tmp, h5py.File(tmp, "w") as f:
                for vp in progress_bar(viewpoint_folders(folder), desc=f"objects {scan}", progress=progress):
                    pano = read_panorama(folder, vp, views["format"], views["width"], views["height"],
                                         f"regenerate it: {rebuild_command(folder)}")
                    feats, attrs = viewpoint_objects(boxes.get(f"{scan}_{vp}", {}), pano, encoder,
                                                     math.radians(views["vfov"]))
                    ds = f.create_dataset(key(scan, vp), data=feats)
                    ds.attrs.update(attrs)
        shards.append(shard)
    n = 0
    with atomic_path(out) as tmp, h5py.File(tmp, "w") as dst:
        dst.attrs.update(encoder.attrs())
        for shard in shards:
            with h5py.File(shard, "r") as src:
                for k in src:
                    src.copy(src[k], dst, name=k)
                    n += 1
    shutil.rmtree(stage)
    return n


class ObjectReader:
    """One viewpoint's objects at a time: (features (n, D), obj_ids (n,), directions (n, 2), sizes (n, 2))."""

    ATTRS = ("obj_ids", "directions", "sizes")  # what the agent reads of DUET's layout

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise PanogenError(f"{self.path}: object feature file missing; run the object_features rule")
        self._file = None
        self._cache: dict = {}

    def get(self, scan: str, viewpoint: str):
        k = f"{scan}_{viewpoint}"
        if k not in self._cache:
            if self._file is None:
                self._file = h5py.File(self.path, "r")
            if k not in self._file:
                raise PanogenError(f"{self.path}: no objects for {k}; rebuild it: {rebuild_command(self.path)}")
            ds = self._file[k]
            missing = [a for a in self.ATTRS if a not in ds.attrs]
            if missing:
                raise PanogenError(f"{self.path}: {k} has no {', '.join(missing)} attribute (DUET's layout: obj_ids, "
                                   f"directions, sizes); rebuild it: {rebuild_command(self.path)}")
            self._cache[k] = (ds[...].astype(np.float32), ds.attrs["obj_ids"].astype(np.int64),
                              ds.attrs["directions"].astype(np.float32).reshape(-1, 2),
                              ds.attrs["sizes"].astype(np.float32).reshape(-1, 2))
        return self._cache[k]
