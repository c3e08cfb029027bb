"""Inpainting masks of the paper's Table 4. 1 = to be generated, 0 = kept (diffusers' convention).

PRM  keeps a centre crop (128x128 on a 512x512 view, scaled with the view size), masks the rest
SRM  random rectangles covering 10-50% of the area
ERM  random rectangles covering 50-90% of the area
HIM  one half of the image (left, right, top or bottom)
"""

from __future__ import annotations

import numpy as np

STRATEGIES = ("PRM", "SRM", "ERM", "HIM")
COVERAGE = {"SRM": (0.1, 0.5), "ERM": (0.5, 0.9)}
PRM_CROP = 128 / 512  # the kept centre crop's side, as a fraction of the view's side


def centre_crop(height: int, width: int) -> tuple[int, int, int, int]:
    """(top, left, crop height, crop width) of PRM's kept centre crop."""
    ch, cw = max(1, round(height * PRM_CROP)), max(1, round(width * PRM_CROP))
    return (height - ch) // 2, (width - cw) // 2, ch, cw


def make_mask(strategy: str, height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """(height, width) float32 mask for one view."""
    m = np.ones((height, width), np.float32) if strategy == "PRM" else np.zeros((height, width), np.float32)
    if strategy == "PRM":
        top, left, ch, cw = centre_crop(height, width)
        m[top:top + ch, left:left + cw] = 0
    elif strategy == "HIM":
        side = int(rng.integers(4))
        if side == 0:
            m[:, : width // 2] = 1
        elif side == 1:
            m[:, width // 2:] = 1
        elif side == 2:
            m[: height // 2] = 1
        else:
            m[height // 2:] = 1
    elif strategy in COVERAGE:
        lo, hi = COVERAGE[strategy]
        target = rng.uniform(lo, hi)
        for _ in range(200):
            h = int(rng.integers(max(1, height // 5), max(2, int(height * 0.8)) + 1))
            w = int(rng.integers(max(1, width // 5), max(2, int(width * 0.8)) + 1))
            y, x = int(rng.integers(0, height - h + 1)), int(rng.integers(0, width - w + 1))
            trial = m.copy()
            trial[y:y + h, x:x + w] = 1
            if trial.mean() <= hi:
                m = trial
            if m.mean() >= target:
                break
        if m.mean() < lo:  # rare: grow a last rectangle from the corner until the lower bound holds
            rows = int(np.ceil(lo * height))
            m[:rows] = np.maximum(m[:rows], 1)
    else:
        raise ValueError(f"unknown mask strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}")
    return m
