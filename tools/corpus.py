"""The generic image-caption corpus the tiny base diffusion models are pre-trained on.

Stand-in for web-scale pre-training (LAION for Stable Diffusion): houses from the same procedural
generator as the workflow's world, but drawn with *generic* style families ("vivid", "random",
"dark", "monochrome", "industrial") outside the population of the workflow's world (warm, classic,
rustic, modern, pastel, which world.split: style divides between training and held-out houses).
The later LoRA domain adaptation then has an appearance gap to close. Views are rendered at random
headings and elevations (not only the 36 discretised ones) and captioned from the renderer's
class/room fractions by the world captioner (`panogenpp.captions.world.world_caption`).

A separate held-out set of TARGET-domain views (the five workflow families, seeds disjoint from
the workflow's) measures the VAE's reconstruction; it is never trained on.

Everything is deterministic from (seed, "pretrain_corpus", split, house index). The cache (.npz) keeps
the options it was rendered with, so a changed config re-renders instead of reusing another corpus.
"""

from __future__ import annotations

import json
import math
import os
import sys
import zipfile
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from tqdm import tqdm

from panogenpp.captions.world import world_caption
from panogenpp.errors import PanogenError
from panogenpp.seeding import rng as make_rng
from panogenpp.world.layout import LAYOUT_VERSION, generate_house
from panogenpp.world.render import Renderer, class_fractions

GENERIC_FAMILIES = ("vivid", "random", "dark", "monochrome", "industrial")
TARGET_FAMILIES = ("warm", "classic", "rustic", "modern", "pastel")
WORLD_CFG = {"viewpoints": [12, 24], "two_floor_prob": 0.3}
META_FIELDS = ("captions", "families", "scans")


def _render_house(args) -> tuple[list[np.ndarray], list[str], str, str]:
    seed, split, k, family, n_views, width, height, vfov_deg, max_elev_deg, supersample, room_finishes = args
    house = generate_house(seed, split, k, family, {**WORLD_CFG, "room_finishes": room_finishes})
    renderer = Renderer(house)
    style = house.style.to_json()
    rng = make_rng(seed, "pretrain_corpus", split, k)
    images, captions = [], []
    for _ in range(n_views):
        vp = int(rng.integers(len(house.viewpoints)))
        heading = float(rng.uniform(0, 2 * math.pi))
        elevation = math.radians(float(rng.uniform(-max_elev_deg, max_elev_deg)))
        rgb, cls, room = renderer.perspective(vp, heading, elevation, width, height, math.radians(vfov_deg),
                                              supersample=supersample)
        # class ids are rendered at the supersampled size; fractions do not care
        objects, rooms = class_fractions(cls, room, house)
        view = {"room": house.rooms[house.viewpoints[vp].room].type,
                "objects": {c: f for c, f in objects.items() if f >= 0.002}, "rooms": rooms}
        images.append(rgb)
        captions.append(world_caption(view, style, rng))
    return images, captions, family, house.scan


def render_corpus(seed: int, split: str, n_images: int, families: tuple[str, ...], views_per_house: int = 8,
                  width: int = 128, height: int = 96, vfov_deg: float = 60.0, max_elev_deg: float = 35.0,
                  supersample: int = 2, room_finishes: bool = False, workers: int = 1,
                  progress: bool = True) -> dict:
    """Render n_images captioned views; house k uses families[k % len(families)]. room_finishes: walls and
    floors by room type, as world.room_finishes does for the workflow's houses."""
    n_houses = -(-n_images // views_per_house)
    jobs = [(seed, split, k, families[k % len(families)], views_per_house, width, height, vfov_deg,
             max_elev_deg, supersample, room_finishes) for k in range(n_houses)]
    out = {"images": [], "captions": [], "families": [], "scans": []}
    bar = tqdm(total=n_houses, desc=f"corpus {split}", disable=not progress)

    def take(res):
        imgs, caps, fam, scan = res
        out["images"] += imgs
        out["captions"] += caps
        out["families"] += [fam] * len(imgs)
        out["scans"] += [scan] * len(imgs)
        bar.update(1)

    if workers > 1:
        with get_context("fork").Pool(workers) as pool:
            for res in pool.imap(_render_house, jobs, chunksize=4):  # ordered: deterministic
                take(res)
    else:
        for job in jobs:
            take(_render_house(job))
    bar.close()
    return {"images": np.stack(out["images"][:n_images]).astype(np.uint8),
            **{k: np.array(out[k][:n_images]) for k in META_FIELDS}}


def save_corpus(path: str | Path, corpus: dict) -> None:
    """Write atomically (temporary name, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **corpus)
    os.replace(tmp, path)


def load_corpus(path: str | Path) -> dict:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            corpus = {k: z[k] for k in ("images", *META_FIELDS)}
    except (OSError, ValueError, KeyError) as e:
        raise PanogenError(f"{path}: corrupt or incomplete corpus cache ({e}); delete it to re-render") from None
    return corpus


def _options(kwargs: dict) -> str:
    """The cache key: the render options and the version of the house drawing."""
    return json.dumps({"layout_version": LAYOUT_VERSION, **{k: list(v) if isinstance(v, tuple) else v
                                                             for k, v in kwargs.items()}}, sort_keys=True)


def load_or_render(path: str | Path, workers: int = 1, progress: bool = True, **kwargs) -> dict:
    """The cached corpus at path, rendered (render_corpus(**kwargs)) and cached when absent or when it was
    rendered with other options (the cache stores them; a cache without them, or unreadable, is re-rendered)."""
    path = Path(path)
    options = _options(kwargs)
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                cached = str(z["options"]) if "options" in z.files else "none stored"
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:  # a cache is derived data: redo it
            cached = f"unreadable: {e}"
        if cached == options:
            return load_corpus(path)
        print(f"{path}: cache rendered with other options ({cached}); re-rendering", file=sys.stderr, flush=True)
    corpus = render_corpus(workers=workers, progress=progress, **kwargs)
    save_corpus(path, {**corpus, "options": np.array(options)})
    return corpus


def corpus_from_config(cc: dict, part: str, progress: bool = True) -> dict:
    """The corpus of one part ("generic", "heldout") of a pre-training config's `corpus` section, cached at
    {cache_dir}/{part}.npz."""
    p = cc[part]
    return load_or_render(Path(cc["cache_dir"]) / f"{part}.npz", workers=cc["workers"], progress=progress,
                          seed=p["seed"], split=p["split"], n_images=p["n_images"], families=tuple(p["families"]),
                          views_per_house=p["views_per_house"], room_finishes=bool(p["room_finishes"]),
                          **{k: cc[k] for k in ("width", "height", "vfov_deg", "max_elev_deg", "supersample")})


__all__ = ["GENERIC_FAMILIES", "TARGET_FAMILIES", "render_corpus", "corpus_from_config", "load_or_render",
           "load_corpus", "save_corpus"]
