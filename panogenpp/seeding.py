"""Every random draw is seeded from (global seed, stage, scan, viewpoint, ...).

Python's hash() is salted per process, so keys are hashed with SHA-256: the same keys give
the same stream in every process, locally or on a cluster node.
"""

from __future__ import annotations

import hashlib

import numpy as np


def derive_seed(seed: int, *keys: object) -> int:
    text = "\x1f".join([str(int(seed)), *map(str, keys)])
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def rng(seed: int, *keys: object) -> np.random.Generator:
    return np.random.default_rng(derive_seed(seed, *keys))
