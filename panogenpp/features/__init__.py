"""View features for the agent, in DUET/PanoGen's HDF5 layout.

One dataset per viewpoint, key "{scan}_{viewpoint}", shape (36, D) float32, row = view index;
attributes scanId, viewpointId, image_w, image_h, vfov. With ImageNet logits (DUET's masked region
modelling targets) the row is [features, 1000 logits], as in DUET's (36, 768 + 1000) file.

Shards are written per scan and merged; `FeatureReader` opens the file lazily in each process and
reads one viewpoint at a time, so many training processes never each hold a full copy in RAM.
"""

from __future__ import annotations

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


def write_shard(path: str | Path, items, image_w: int, image_h: int, vfov: float) -> int:
    """items: iterable of (scan, viewpoint, features (36, D)). Written atomically; returns the count."""
    n = 0
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for scan, vp, feats in items:
                feats = np.asarray(feats, dtype=np.float32)
                if feats.ndim != 2 or feats.shape[0] != N_VIEWS:
                    raise PanogenError(f"{path}: features of {scan}_{vp} have shape {feats.shape}, expected (36, D)")
                ds = f.create_dataset(key(scan, vp), data=feats)
                ds.attrs.update({"scanId": scan, "viewpointId": vp, "image_w": image_w, "image_h": image_h,
                                 "vfov": float(vfov)})
                n += 1
    return n


def merge_shards(shards, out: str | Path) -> int:
    """One HDF5 file from per-scan shards (keys must not repeat)."""
    n = 0
    with atomic_path(out) as tmp:
        with h5py.File(tmp, "w") as dst:
            for shard in shards:
                with h5py.File(shard, "r") as src:
                    for k in src:
                        if k in dst:
                            raise PanogenError(f"{shard}: key {k} is already in another shard")
                        src.copy(src[k], dst, name=k)
                        n += 1
    return n


class FeatureReader:
    """Read-only, lazily opened (once per process, so it is fork-safe), with a small LRU cache."""

    def __init__(self, path: str | Path, cache: int = 256):
        self.path = Path(path)
        if not self.path.exists():
            raise PanogenError(f"{self.path}: feature file missing; run the features rule")
        self._file = None
        self._pid = None
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()
        self._size = cache

    def _h5(self) -> h5py.File:
        if self._file is None or self._pid != os.getpid():
            self._file = h5py.File(self.path, "r")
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
        if k not in f:
            raise PanogenError(f"{self.path}: no features for {k}; regenerate the features of scan {scan}")
        a = f[k][...].astype(np.float32)
        self._cache[k] = a
        if len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return a

    @property
    def dim(self) -> int:
        f = self._h5()
        return f[next(iter(f.keys()))].shape[1]
