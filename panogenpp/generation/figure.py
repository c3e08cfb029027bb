"""Side-by-side figure: original, PanoGen, PanoGen++ inpainting and outpainting panoramas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from ..errors import PanogenError, rebuild_command
from ..io import atomic_path

LABELS = {"original": "original", "panogen": "PanoGen", "inpaint": "PanoGen++ inpainting",
          "outpaint": "PanoGen++ outpainting"}


def read_rgba(path: Path, output: Path) -> np.ndarray:
    """A stitched panorama as floats in [0, 1], alpha kept (0 where no view covers it)."""
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGBA")).astype(float) / 255
    except (UnidentifiedImageError, OSError, SyntaxError) as exc:
        raise PanogenError(f"{path}: not a readable image ({exc});"
                           f" stitch it again: {rebuild_command(output)}") from None


def comparison_figure(panoramas_dir: str | Path, sets: list[str], scans: list[str], rows: int, out: str | Path) -> None:
    """A grid: one row per panorama (the first `rows` generated in every set), one column per set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    root = Path(panoramas_dir)
    picks = []
    for scan in scans:
        common = set.intersection(*[{p.stem for p in (root / s / scan).glob("*.png")} for s in sets])
        picks += [(scan, vp) for vp in sorted(common)]
    picks = picks[:rows]
    if not picks:
        raise PanogenError(f"{root}: no panorama present in every set ({', '.join(sets)}) of scans {', '.join(scans)}; "
                           f"stitch them again: {rebuild_command(*(root / s / scan for s in sets for scan in scans))}")
    fig, axes = plt.subplots(len(picks), len(sets), figsize=(3.2 * len(sets), 1.8 * len(picks)), squeeze=False)
    for r, (scan, vp) in enumerate(picks):
        for c, s in enumerate(sets):
            rgba = read_rgba(root / s / scan / f"{vp}.png", root / s / scan)
            if c == 0:
                size = rgba.shape[:2]
            elif rgba.shape[:2] != size:  # a row compares one place: the sets' panoramas share the first's size
                raise PanogenError(f"{root / s / scan / f'{vp}.png'}: panorama is {rgba.shape[1]}x{rgba.shape[0]}, "
                                   f"the {sets[0]} one is {size[1]}x{size[0]}; stitch it again: "
                                   f"{rebuild_command(root / s / scan)}")
            # uncovered bands (alpha 0) shown in grey
            rgb = rgba[..., :3] * rgba[..., 3:] + 0.5 * (1 - rgba[..., 3:])
            ax = axes[r][c]
            ax.imshow(rgb)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(LABELS.get(s, s), fontsize=9)
            if c == 0:
                ax.set_ylabel(f"{scan}\n{vp[:8]}", fontsize=7)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
