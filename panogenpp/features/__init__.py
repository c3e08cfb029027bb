"""View features for the agent, in DUET/PanoGen's HDF5 layout.

One dataset per viewpoint, key "{scan}_{viewpoint}", shape (36, D) float32, row = view index;
attributes scanId, viewpointId, image_w, image_h, vfov. With region-class logits (DUET's masked
region modelling targets) the row is [features, logits], as in DUET's (36, 768 + 1000) file; the
file-level attributes `encoder`, `feature_dim`, `logits_dim` (and `logits`, `logits_classes`, see
`encoders.ClipEncoder.attrs`) say where the logits start: row[:feature_dim], row[feature_dim:].

Shards are written per scan and merged; `FeatureReader` opens the file lazily in each process and
reads one viewpoint at a time, so many training processes never each hold a full copy in RAM.
"""

from __future__ import annotations

import functools
import os
from collections import OrderedDict
from pathlib import Path

import h5py
import numpy as np

from ..errors import PanogenError, check_id
from ..io import atomic_path

N_VIEWS = 36


def key(scan: str, viewpoint: str) -> str:
    return f"{check_id(scan, 'scan', 'features')}_{check_id(viewpoint, 'viewpoint', 'features')}"


def write_shard(path: str | Path, items, image_w: int, image_h: int, vfov: float, attrs: dict | None = None) -> int:
    """items: iterable of (scan, viewpoint, features (36, D)); attrs: file-level attributes (the
    encoder's, whose feature_dim + logits_dim must equal D). Written atomically; returns the count."""
    n = 0
    attrs = dict(attrs or {})
    width = attrs["feature_dim"] + attrs["logits_dim"] if "feature_dim" in attrs else None
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs.update(attrs)
            for scan, vp, feats in items:
                feats = np.asarray(feats, dtype=np.float32)
                if feats.ndim != 2 or feats.shape[0] != N_VIEWS or (width is not None and feats.shape[1] != width):
                    want = f"(36, {width})" if width is not None else "(36, D)"
                    raise PanogenError(f"{path}: features of {scan}_{vp} have shape {feats.shape}, expected {want}")
                ds = f.create_dataset(key(scan, vp), data=feats)
                ds.attrs.update({"scanId": scan, "viewpointId": vp, "image_w": image_w, "image_h": image_h,
                                 "vfov": float(vfov)})
                n += 1
    return n


def merge_shards(shards, out: str | Path) -> int:
    """One HDF5 file from per-scan shards (keys must not repeat; file attributes, i.e. the encoder,
    must agree)."""
    n, first = 0, None
    with atomic_path(out) as tmp:
        with h5py.File(tmp, "w") as dst:
            for shard in shards:
                with _open(shard) as src:
                    attrs = {k: _plain(v) for k, v in src.attrs.items()}
                    if first is None:
                        first = attrs
                        dst.attrs.update(src.attrs)
                    elif attrs != first:
                        raise PanogenError(f"{shard}: written by another encoder ({_who(attrs)}) than the other shards "
                                           f"({_who(first)}); delete the stale shards and rerun the features rule")
                    width = attrs["feature_dim"] + attrs["logits_dim"] if "feature_dim" in attrs else None
                    for k in src:
                        if k in dst:
                            raise PanogenError(f"{shard}: key {k} is already in another shard")
                        shape = src[k].shape if isinstance(src[k], h5py.Dataset) else None
                        if shape is None or len(shape) != 2 or shape[0] != N_VIEWS or width not in (None, shape[1]):
                            raise PanogenError(f"{shard}: features of {k} have shape {shape}, expected "
                                               f"(36, {width if width is not None else 'D'}); delete the shard "
                                               "and rerun the features rule")
                        src.copy(src[k], dst, name=k)
                        n += 1
    return n


def _open(path) -> h5py.File:
    try:
        return h5py.File(path, "r")
    except (OSError, FileNotFoundError) as exc:
        raise PanogenError(f"{path}: not a readable HDF5 feature file ({exc});"
                           f" delete it and rerun the features rule") from None


def _who(attrs: dict) -> str:
    return f"{attrs.get('encoder')!r} {attrs.get('encoder_weights', '')}".strip()


def _plain(v):
    return v.tolist() if isinstance(v, np.ndarray) else v


CACHE_BYTES = 64 * 2**20  # a reader's LRU cache: about 260 of DUET's viewpoints (254 KB), a small world's every one


class FeatureReader:
    """Read-only, lazily opened (once per process, so it is fork-safe), with an LRU cache of CACHE_BYTES."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.exists():
            raise PanogenError(f"{self.path}: feature file missing; run the features rule")
        self._file = None
        self._pid = None
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()

    def _h5(self) -> h5py.File:
        if self._file is None or self._pid != os.getpid():
            self._file = _open(self.path)
            self._pid = os.getpid()
            self._cache.clear()
        return self._file

    def keys(self) -> list[str]:
        return list(self._h5().keys())

    def __contains__(self, k: str) -> bool:
        return k in self._h5()

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        k = f"{scan}_{viewpoint}"
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        f = self._h5()
        rebuild = "delete it and rerun the features rule"
        if k not in f:
            raise PanogenError(f"{self.path}: no features for {k}; {rebuild}")
        a = f[k][...].astype(np.float32)
        if a.shape != (N_VIEWS, self.dim):  # row i is view i
            raise PanogenError(f"{self.path}: features of {k} have shape {a.shape},"
                               f" expected ({N_VIEWS}, {self.dim}); {rebuild}")
        finite = np.isfinite(a).all(axis=1)
        if not finite.all():  # an encoder never writes NaN or inf; one would spread through every score
            raise PanogenError(f"{self.path}: features of {k}: row {int(np.argmin(finite))} (a view) holds a NaN or "
                               f"infinite value; {rebuild}")
        self._cache[k] = a
        if len(self._cache) * a.nbytes > CACHE_BYTES:
            self._cache.popitem(last=False)
        return a

    @functools.cached_property
    def dim(self) -> int:  # cached: every cache miss of get() checks it
        f = self._h5()
        first = next(iter(f.keys()), None)
        if first is None:
            raise PanogenError(f"{self.path}: no viewpoints (an HDF5 file without features); delete it and rerun "
                               "the features rule")
        return f[first].shape[1]

    @property
    def attrs(self) -> dict:
        """File-level attributes: encoder, feature_dim, logits_dim, logits, logits_classes."""
        return {k: _plain(v) for k, v in self._h5().attrs.items()}

    @property
    def feature_dim(self) -> int:
        """Columns of image features; the logits (if any) are the columns after them."""
        return int(self.attrs.get("feature_dim", self.dim))

    @property
    def logits_dim(self) -> int:
        return int(self.attrs.get("logits_dim", 0))
