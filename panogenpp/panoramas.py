"""Stitching: 36 views -> one world-aligned equirectangular panorama.

Inverse warping: every panorama pixel is projected into each view whose image contains it and
sampled bilinearly; overlapping views are blended with a feather weight that falls to zero at
each view's border, so seams fade instead of cutting. Views cover elevations of about -60..+60
degrees; the bands above and below are marked transparent (alpha 0), not invented. The same
function stitches original and generated views.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import geometry
from .views import bilinear


@lru_cache(maxsize=8)
def _plan(pano_w: int, pano_h: int, view_w: int, view_h: int, vfov: float):
    """Per view: the panorama pixels it covers, where they land in the view, and their weights.
    Depends only on the sizes (views are world-aligned), so it is computed once."""
    d = geometry.equirect_rays(pano_w, pano_h).reshape(-1, 3)
    plan = []
    for ix in range(geometry.N_VIEWS):
        h, e = geometry.view_angles(ix)
        xn, yn, inside = geometry.project_to_view(d, float(h), float(e), view_w, view_h, vfov)
        idx = np.nonzero(inside)[0]
        col, row = geometry.normalised_to_pixel(xn[idx], yn[idx], view_w, view_h)
        weight = (1 - np.abs(xn[idx])) * (1 - np.abs(yn[idx]))
        plan.append((idx, col, row, weight))
    return plan


def stitch(views: np.ndarray, width: int, height: int, vfov_deg: float) -> np.ndarray:
    """views (36, h, w, 3) uint8 -> RGBA panorama (height, width, 4) uint8; alpha 0 = not covered."""
    n, vh, vw, _ = views.shape
    if n != geometry.N_VIEWS:
        raise ValueError(f"expected 36 views, got {n}")
    acc = np.zeros((width * height, 3))
    wsum = np.zeros(width * height)
    for ix, (idx, col, row, weight) in enumerate(_plan(width, height, vw, vh, math.radians(vfov_deg))):
        acc[idx] += bilinear(views[ix].astype(np.float64), col, row) * weight[:, None]
        wsum[idx] += weight
    covered = wsum > 1e-9
    rgb = np.zeros_like(acc)
    rgb[covered] = acc[covered] / wsum[covered, None]
    out = np.zeros((height * width, 4), np.uint8)
    out[:, :3] = np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
    out[:, 3] = np.where(covered, 255, 0)
    return out.reshape(height, width, 4)


def stitch_scan(views_dir, out_dir, width: int, height: int, vfov_deg: float, fmt: str,
                progress: bool = True) -> int:
    """{views_dir}/{viewpoint}/{ix}.{fmt} -> {out_dir}/{viewpoint}.png (RGBA). Resumable like slicing."""
    from pathlib import Path

    from PIL import Image

    from .errors import PanogenError
    from .io import atomic_path, commit_dir, partial_dir, progress_bar, run_fingerprint
    from .views import read_views

    views_dir = Path(views_dir)
    if not views_dir.is_dir():
        raise PanogenError(f"{views_dir}: views folder missing; run the views rule first")
    stage = partial_dir(out_dir, run_fingerprint({"width": width, "height": height, "vfov": vfov_deg, "format": fmt},
                                                 views=views_dir))
    done = 0
    for vp in progress_bar(sorted(p.name for p in views_dir.iterdir() if p.is_dir()), desc="stitch", progress=progress):
        target = stage / f"{vp}.png"
        if target.exists():
            continue
        pano = stitch(read_views(views_dir, vp, fmt), width, height, vfov_deg)
        with atomic_path(target) as tmp:
            Image.fromarray(pano, "RGBA").save(tmp, format="PNG")
        done += 1
    commit_dir(stage, out_dir)
    return done


def main(argv: list[str] | None = None) -> None:
    import argparse

    from .config import add_config_argument, load_config, with_options
    from .errors import exit_on_error

    ap = argparse.ArgumentParser(prog="python -m panogenpp.panoramas",
                                 description="Stitch the 36 views of each viewpoint into an equirect panorama "
                                             "(RGBA; alpha 0 above and below the views' coverage).")
    ap.add_argument("--views", required=True, help="folder {views}/{viewpoint}/{ix}.{format}")
    ap.add_argument("--out", required=True, help="output folder: {out}/{viewpoint}.png")
    ap.add_argument("--width", type=int, help="panorama width (default: the config's panoramas.width)")
    ap.add_argument("--height", type=int, help="panorama height")
    ap.add_argument("--vfov", type=float, help="the views' vertical field of view, degrees (default: views.vfov)")
    ap.add_argument("--format", choices=("png", "jpg"), help="the views' image format (default: views.format)")
    add_config_argument(ap)
    args = ap.parse_args(argv)

    def run():
        cfg = load_config(*args.config)
        p = with_options(cfg, "panoramas", width=args.width, height=args.height)
        v = with_options(cfg, "views", vfov=args.vfov, format=args.format)
        stitch_scan(args.views, args.out, p["width"], p["height"], v["vfov"], v["format"])

    exit_on_error(run)


if __name__ == "__main__":
    main()
