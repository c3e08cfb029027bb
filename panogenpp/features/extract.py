"""Feature shards: the 36 views of every viewpoint folder of one scan, encoded into one HDF5 shard;
a set's shards, encoded in one job and merged.

The same code serves the original views (`{work}/views/{scan}`) and a generated set
(`{work}/generated/{set}/{scan}`, which holds only the generated viewpoints): every viewpoint
folder found is encoded, in sorted order, so a shard's bytes depend on its inputs only.

A generated set's views are encoded at the frame they were drawn at (`generate.frame`, `frame`
here): each is resized back to it first. PanoGen's features (EnvEdit's precompute script, which
its README points to) put each saved 512 x 512 output through CLIP's preprocessing, whose resize
and 224 x 224 centre crop then see the whole square; a 640 x 480 view's centre crop sees its
middle 75 % of the width, as CLIP sees the original views.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from ..errors import PanogenError, check_id, rebuild_command
from ..generation import resize
from ..geometry import N_VIEWS
from ..io import partial_dir, progress_bar, run_fingerprint
from ..views import read_rgb, view_path
from . import merge_shards, write_shard
from .encoders import ClipEncoder


def encoder_from_config(fcfg: dict) -> ClipEncoder:
    """The encoder of the config's `features` section."""
    return ClipEncoder(fcfg["encoder"], pre_projection=fcfg["pre_projection"], logits=fcfg["logits"],
                       logits_model=fcfg["logits_model"], device=fcfg["device"], dtype=fcfg["dtype"],
                       batch_size=fcfg["batch_size"], prompt=fcfg["prompt"], crops=fcfg["crops"],
                       zero_shot_classes=fcfg["zero_shot_classes"])


def viewpoint_folders(folder: str | Path) -> list[str]:
    """Viewpoint ids of a views-layout folder (sub-folders; hidden staging folders are skipped)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PanogenError(f"{folder}: views folder missing; run the views (or generate) rule for this scan")
    vps = sorted(p.name for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    return [check_id(v, "viewpoint", folder) for v in vps]


def read_panorama(folder: str | Path, viewpoint: str, fmt: str, width: int, height: int, fix: str) -> np.ndarray:
    """The 36 views (36, H, W, 3) uint8 of one viewpoint, each checked against the configured size."""
    views = []
    for ix in range(N_VIEWS):
        path = view_path(folder, viewpoint, ix, fmt)
        im = read_rgb(path, fix)
        if im.shape[:2] != (height, width):
            raise PanogenError(f"{path}: view is {im.shape[1]}x{im.shape[0]}, the config says "
                               f"{width}x{height} (views.width/height); {fix}")
        views.append(im)
    return np.stack(views)


def encode_scan(encoder: ClipEncoder, folder: str | Path, scan: str, out: str | Path, views: dict,
                frame: list[int] | None, progress: bool = True) -> int:
    """Write the shard `out` for every viewpoint folder of `folder` (one scan). views: the config's
    `views` section (format, width, height, vfov; they also become the DUET attributes); frame:
    [width, height] each view is resized to before encoding (a generated set's generate.frame), or
    None: as it is. Returns the number of viewpoints."""
    check_id(scan, "scan", folder)
    vps = viewpoint_folders(folder)
    if not vps:
        raise PanogenError(f"{folder}: no viewpoint folders; rebuild it: {rebuild_command(folder)}")
    fix = f"regenerate it: {rebuild_command(folder)}"

    def items():
        for vp in progress_bar(vps, desc=f"features {scan}", progress=progress):
            pano = read_panorama(folder, vp, views["format"], views["width"], views["height"], fix)
            if frame is not None:
                pano = np.stack([resize(view, tuple(frame)) for view in pano])
            yield scan, vp, encoder.encode(pano)

    encoded_at = list(frame) if frame is not None else [views["width"], views["height"]]
    return write_shard(out, items(), views["width"], views["height"], views["vfov"],
                       attrs={**encoder.attrs(), "encoded_at": encoded_at})


def encode_set(encoder: ClipEncoder, folders: dict[str, str | Path], out: str | Path, views: dict,
               frame: list[int] | None, progress: bool = True) -> int:
    """Write the feature file `out` of one environment set: folders maps each scan to its views
    folder. One process encodes every scan (its start-up and the model load cost more than a
    scan's encoding), each into a shard staged in `.{out}.partial/`, so a killed job keeps its
    finished scans; then the shards are merged in the order of `folders`. frame: see encode_scan.
    Returns the viewpoints."""
    settings = {"encoder": encoder.attrs(), "dtype": str(encoder.dtype), "views": views, "frame": frame}
    stage = partial_dir(out, run_fingerprint(settings, folders=folders))
    shards = []
    for scan, folder in folders.items():
        shard = stage / f"{check_id(scan, 'scan', folder)}.hdf5"
        if not shard.exists():
            encode_scan(encoder, folder, scan, shard, views, frame, progress)
        shards.append(shard)
    n = merge_shards(shards, out)
    shutil.rmtree(stage)
    return n
