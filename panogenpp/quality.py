"""Distances between image sets: the Fréchet distance of feature means and covariances (FID's
formula), on whatever features the caller extracts."""

from __future__ import annotations

import numpy as np
from scipy import linalg


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """||mu_a - mu_b||^2 + Tr(S_a + S_b - 2 (S_a S_b)^(1/2)) of two feature sets (N, D)."""
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    sa, sb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean = linalg.sqrtm(sa @ sb)
    if not np.isfinite(covmean).all():  # near-singular product: regularise, as pytorch-fid does
        eps = np.eye(sa.shape[0]) * 1e-6
        covmean = linalg.sqrtm((sa + eps) @ (sb + eps))
    covmean = covmean.real
    return float(((mu_a - mu_b) ** 2).sum() + np.trace(sa) + np.trace(sb) - 2 * np.trace(covmean))


def thumbnail_features(images: np.ndarray, size: tuple[int, int] = (8, 6)) -> np.ndarray:
    """A stand-in feature until the workflow's image encoder exists: area-averaged RGB
    thumbnails (N, w*h*3) in [0, 1]."""
    from PIL import Image

    return np.stack([np.asarray(Image.fromarray(im).resize(size, Image.BOX), np.float64).ravel() / 255
                     for im in images])
