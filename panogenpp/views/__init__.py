"""Slicing: skybox faces (or an equirect panorama) -> the 36 discretised views of a viewpoint.

The simulator's camera (docs/FORMATS.md): 12 headings x 3 elevations, 30 degrees apart, heading 0
along world +y turning right. The 36 views' world ray directions depend only on the view size,
so they are computed once; a viewpoint only rotates them into its skybox frame (R^T d) before
the cube (or equirect) lookup. Sampling is bilinear within a face.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from .. import geometry
from ..errors import PanogenError, rebuild_command

SOURCES = ("skybox", "skybox_small", "equirect")
JPG_QUALITY = 95  # views.format jpg


def read_rgb(path: Path, fix: str) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except FileNotFoundError:
        raise PanogenError(f"{path}: missing; {fix}") from None
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise PanogenError(f"{path}: not a readable image ({exc}); {fix}") from None


def load_faces(skybox_dir: str | Path, pano: str, source: str = "skybox") -> np.ndarray:
    """The six faces (6, S, S, 3) of a panorama, from the `_sami.jpg` files or `_skybox_small.jpg`."""
    d = Path(skybox_dir)
    fix = "re-download or regenerate the scan's matterport_skybox_images"
    if source == "skybox_small":
        path = d / f"{pano}_skybox_small.jpg"
        img = read_rgb(path, fix)
        h, w, _ = img.shape
        if w != 6 * h:
            raise PanogenError(f"{path}: {w}x{h} is not six square faces side by side (width = 6 x height); {fix}")
        return img.reshape(h, 6, h, 3).transpose(1, 0, 2, 3)
    faces = [read_rgb(d / f"{pano}_skybox{i}_sami.jpg", fix) for i in range(6)]
    # the size most faces have (a square one): the face named is the one that differs, whichever it is
    sizes = Counter(f.shape[0] for f in faces if f.shape[0] == f.shape[1])
    size, count = sizes.most_common(1)[0] if sizes else (None, 0)
    for i, f in enumerate(faces):
        if f.shape[:2] != (size, size):
            expected = f"expected {size}x{size} like {count} of the 6 faces" if size else "no face is square"
            raise PanogenError(f"{d / f'{pano}_skybox{i}_sami.jpg'}: face is {f.shape[1]}x{f.shape[0]}, "
                               f"{expected} (faces are square and equal); {fix}")
    return np.stack(faces)


def load_equirect(path: str | Path) -> np.ndarray:
    fix = "equirect panoramas must be 2:1 (width = 2 x height)"
    img = read_rgb(Path(path), "check the equirect folder")
    h, w, _ = img.shape
    if w != 2 * h:
        raise PanogenError(f"{path}: {w}x{h} has the wrong aspect ratio; {fix}")
    return img


def bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray, wrap_x: bool = False) -> np.ndarray:
    """Bilinear samples (float) of img (H, W, C) at pixel coordinates x, y (pixel centres at
    integers); edges clamp, or wrap horizontally (equirects)."""
    H, W = img.shape[-3:-1]
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    if wrap_x:
        xa, xb = x0 % W, (x0 + 1) % W
    else:
        xa, xb = np.clip(x0, 0, W - 1), np.clip(x0 + 1, 0, W - 1)
    ya, yb = np.clip(y0, 0, H - 1), np.clip(y0 + 1, 0, H - 1)
    top = img[ya, xa] * (1 - fx) + img[ya, xb] * fx
    bot = img[yb, xa] * (1 - fx) + img[yb, xb] * fx
    return top * (1 - fy) + bot * fy


class Slicer:
    """The 36 views at a fixed size and field of view."""

    def __init__(self, width: int, height: int, vfov_deg: float):
        self.width, self.height, self.vfov = width, height, math.radians(vfov_deg)
        dirs = []
        for ix in range(geometry.N_VIEWS):
            h, e = geometry.view_angles(ix)
            dirs.append(geometry.perspective_rays(float(h), float(e), width, height, self.vfov))
        self.dirs = np.stack(dirs).astype(np.float32)  # (36, H, W, 3), world frame
        # (36, 3, H*W): components contiguous, so projections come out as (18, N) rows
        self._dirs_t = np.ascontiguousarray(self.dirs.reshape(geometry.N_VIEWS, -1, 3).transpose(0, 2, 1))

    def from_cube(self, faces: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """faces (6, S, S, 3) uint8, rotation R (skybox frame -> world) -> views (36, H, W, 3) uint8."""
        S = faces.shape[1]
        packed = _pack(faces.reshape(-1, 3))
        # world ray -> (forward, right, down) components for all six faces at once: axes . R^T
        proj = (geometry.FACE_AXES.reshape(18, 3) @ rotation.T).astype(np.float32)  # (18, 3)
        n = self.height * self.width
        cols = np.arange(n)
        views = np.empty((geometry.N_VIEWS, n, 3), np.uint8)
        for ix in range(geometry.N_VIEWS):
            p = proj @ self._dirs_t[ix]  # (18, N): rows (forward, right, down) of faces 0..5
            face = p[0::3].argmax(axis=0)  # the face whose forward axis is most aligned
            flat = p.reshape(-1)
            fwd, right, down = (np.take(flat, (3 * face + k) * n + cols) for k in range(3))
            x = (right / fwd + 1) * (S / 2) - 0.5
            y = (down / fwd + 1) * (S / 2) - 0.5
            views[ix] = _unpack(_sample_faces(packed, face, S, x, y))
        return views.reshape(geometry.N_VIEWS, self.height, self.width, 3)

    def from_equirect(self, pano: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """An equirect panorama in the skybox frame (geometry.SKYBOX_BASIS) -> 36 views."""
        H, W = pano.shape[:2]
        out = np.empty((geometry.N_VIEWS, self.height, self.width, 3), np.uint8)
        for ix in range(geometry.N_VIEWS):
            d = self.dirs[ix].astype(np.float64) @ rotation
            col, row = geometry.equirect_pixel(d, W, H, geometry.SKYBOX_BASIS)
            out[ix] = np.clip(bilinear(pano, col - 0.5, row - 0.5, wrap_x=True) + 0.5, 0, 255).astype(np.uint8)
        return out


# Bilinear sampling in integer arithmetic on pixels packed as R | G << 16 | B << 32 in a uint64:
# one multiply-add blends all three channels, 8-bit weights keep each 16-bit field from overflowing.
_FIELDS = np.uint64(0x000000FF00FF00FF)
_HALF = np.uint64(0x0000008000800080)


def _pack(rgb: np.ndarray) -> np.ndarray:
    out = np.zeros(len(rgb), "<u8")
    b = out.view(np.uint8).reshape(-1, 8)
    b[:, 0], b[:, 2], b[:, 4] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    return out


def _unpack(p: np.ndarray) -> np.ndarray:
    return p.astype("<u8").view(np.uint8).reshape(-1, 8)[:, [0, 2, 4]]


def _lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Per-channel (a * (256 - w) + b * w) / 256, rounded; w in 0..256."""
    return ((a * (np.uint64(256) - w) + b * w + _HALF) >> np.uint64(8)) & _FIELDS


def _sample_faces(packed: np.ndarray, face: np.ndarray, S: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples (taps clamped inside each pixel's face) -> packed pixels."""
    x0 = np.floor(x)
    y0 = np.floor(y)
    wx = np.rint((x - x0) * 256).astype(np.uint64)
    wy = np.rint((y - y0) * 256).astype(np.uint64)
    idx = np.int64 if 6 * S * S >= 2 ** 31 else np.int32
    xa = np.clip(x0, 0, S - 1).astype(idx)
    xb = np.minimum(xa + (x0 >= 0), S - 1)
    ya = np.clip(y0, 0, S - 1).astype(idx)
    yb = np.minimum(ya + (y0 >= 0), S - 1)
    base = face.astype(idx) * (S * S)
    row_a, row_b = base + ya * S, base + yb * S
    top = _lerp(np.take(packed, row_a + xa), np.take(packed, row_a + xb), wx)
    bot = _lerp(np.take(packed, row_b + xa), np.take(packed, row_b + xb), wx)
    return _lerp(top, bot, wy)


def rebuild_views(scan_folder: str | Path) -> str:
    """The fix for a spoilt file in a scan's finished views folder: a plain rerun would not rewrite it."""
    return f"rebuild the scan's views: {rebuild_command(scan_folder)}"


def view_path(folder: str | Path, viewpoint: str, ix: int, fmt: str) -> Path:
    return Path(folder) / viewpoint / f"{ix}.{fmt}"


def read_views(folder: str | Path, viewpoint: str, fmt: str) -> np.ndarray:
    """The 36 views (36, H, W, 3) of one viewpoint from the views layout, all of view 0's size."""
    fix = rebuild_views(folder)
    views = []
    for ix in range(geometry.N_VIEWS):
        path = view_path(folder, viewpoint, ix, fmt)
        views.append(read_rgb(path, fix))
        if views[-1].shape != views[0].shape:
            (h, w), (h0, w0) = views[-1].shape[:2], views[0].shape[:2]
            raise PanogenError(f"{path}: view is {w}x{h}, view 0 of the viewpoint is {w0}x{h0} (a viewpoint's "
                               f"36 views have one size); {fix}")
    return np.stack(views)


def slice_scan(viewpoints, images_dir: str | Path, out_dir: str | Path, source: str, width: int,
               height: int, vfov: float, fmt: str = "png", progress: bool = True) -> int:
    """Write {out_dir}/{viewpoint}/{ix}.{fmt} for every included viewpoint.

    Resumable: viewpoints are staged in a partial folder, each written atomically, and finished
    ones are skipped on restart; the folder is renamed to out_dir at the end. Returns the number
    of viewpoints sliced in this call."""

    from ..io import atomic_dir, commit_dir, partial_dir, progress_bar, run_fingerprint

    if source not in SOURCES:
        raise PanogenError(f"views.source: {source!r} is not one of {', '.join(SOURCES)}")
    slicer = Slicer(width, height, vfov)
    # settings only: a face rewritten in place (a corrupt download fixed) keeps the other viewpoints
    stage = partial_dir(out_dir, run_fingerprint(
        {"source": source, "width": width, "height": height, "vfov": vfov, "format": fmt,
         "viewpoints": [[v.image_id, np.asarray(v.rotation).tolist()] for v in viewpoints if v.included]}))
    done = 0
    for vp in progress_bar([v for v in viewpoints if v.included],
                           desc=f"views {Path(out_dir).name}", progress=progress):
        if (stage / vp.image_id).is_dir():
            continue
        if source == "equirect":
            pano = load_equirect(_equirect_file(images_dir, vp.image_id))
            views = slicer.from_equirect(pano, vp.rotation)
        else:
            views = slicer.from_cube(load_faces(images_dir, vp.image_id, source), vp.rotation)
        with atomic_dir(stage / vp.image_id) as tmp:
            for ix, img in enumerate(views):
                Image.fromarray(img).save(tmp / f"{ix}.{fmt}", **({"quality": JPG_QUALITY} if fmt == "jpg" else {}))
        done += 1
    commit_dir(stage, out_dir)
    return done


def _equirect_file(folder: str | Path, pano: str) -> Path:
    for ext in ("jpg", "png"):
        p = Path(folder) / f"{pano}.{ext}"
        if p.exists():
            return p
    raise PanogenError(f"{Path(folder) / (pano + '.jpg')}: missing equirect panorama (.jpg or .png); "
                       "put one per viewpoint in the scan's equirect_images folder")


def main(argv: list[str] | None = None) -> None:
    import argparse

    from ..config import add_config_argument, load_config, with_options
    from ..errors import exit_on_error
    from ..mp3d import load_connectivity

    ap = argparse.ArgumentParser(prog="python -m panogenpp.views",
                                 description="Slice skyboxes (or equirect panoramas) into the 36 R2R views.")
    ap.add_argument("--connectivity", required=True, help="{scan}_connectivity.json (poses of the viewpoints)")
    ap.add_argument("--images", required=True, help="folder with {pano}_skybox{0..5}_sami.jpg, "
                    "{pano}_skybox_small.jpg or {pano}.jpg equirects")
    ap.add_argument("--out", required=True, help="output folder: {out}/{viewpoint}/{ix}.{format}")
    ap.add_argument("--source", choices=SOURCES)
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--vfov", type=float, help="vertical field of view, degrees")
    ap.add_argument("--format", choices=("png", "jpg"))
    add_config_argument(ap)  # its views section (R2R's real views: configs/real.yaml, 640x480 jpg)
    args = ap.parse_args(argv)

    def run():
        v = with_options(load_config(*args.config), "views", source=args.source, width=args.width,
                         height=args.height, vfov=args.vfov, format=args.format)
        slice_scan(load_connectivity(args.connectivity), args.images, args.out, v["source"], v["width"], v["height"],
                   v["vfov"], v["format"])

    exit_on_error(run)
