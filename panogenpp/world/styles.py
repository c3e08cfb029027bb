"""House styles: palettes, surface materials and lighting.

A house's look is drawn from a style family. The default world draws every house's family from one
population (config world.families.all, split: house), as R2R's houses are one population; the style
protocol (split: style) gives training and held-out houses different families, a domain-shift world.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

# Surface pattern kinds understood by the renderer.
KINDS = (
    "paint", "wallpaper", "wood", "tile", "fabric", "stone", "plain",
    "books", "art", "glass", "mirror", "foliage", "rug", "light",
)
KIND_ID = {k: i for i, k in enumerate(KINDS)}


@dataclass(frozen=True)
class Family:
    """Ranges a style is drawn from. Hues in [0, 1), value/saturation in [0, 1]."""

    wall_hues: tuple[tuple[float, float], ...]
    wall_sat: tuple[float, float]
    wall_val: tuple[float, float]
    wall_kinds: tuple[str, ...]
    floor_kinds: tuple[str, ...]
    wood_hue: tuple[float, float]
    wood_val: tuple[float, float]
    fabric_hues: tuple[tuple[float, float], ...]
    fabric_sat: tuple[float, float]
    light_rgb: tuple[float, float, float]
    light_power: tuple[float, float]
    ambient: tuple[float, float]


FAMILIES: dict[str, Family] = {
    # the world's population (world.families.all); the style protocol trains on these three, warm and traditional
    "warm": Family(((0.06, 0.14),), (0.15, 0.35), (0.75, 0.92), ("paint", "paint", "wallpaper"),
                   ("wood", "wood", "rug"), (0.06, 0.1), (0.45, 0.7), ((0.0, 0.1), (0.55, 0.65)),
                   (0.35, 0.6), (1.0, 0.86, 0.68), (0.9, 1.2), (0.3, 0.4)),
    "classic": Family(((0.25, 0.42), (0.55, 0.62)), (0.12, 0.3), (0.6, 0.85), ("paint", "wallpaper"),
                      ("wood", "tile"), (0.03, 0.08), (0.25, 0.45), ((0.95, 1.0), (0.3, 0.4)),
                      (0.4, 0.7), (1.0, 0.9, 0.78), (0.8, 1.1), (0.28, 0.36)),
    "rustic": Family(((0.02, 0.08),), (0.35, 0.55), (0.55, 0.8), ("paint", "stone"),
                     ("wood", "stone"), (0.05, 0.09), (0.3, 0.55), ((0.08, 0.14), (0.0, 0.04)),
                     (0.4, 0.65), (1.0, 0.82, 0.6), (0.9, 1.2), (0.3, 0.38)),
    # and holds out these two, cool and modern
    "modern": Family(((0.55, 0.7),), (0.0, 0.08), (0.8, 0.97), ("paint", "plain"),
                     ("stone", "tile"), (0.1, 0.14), (0.75, 0.9), ((0.55, 0.7), (0.0, 1.0)),
                     (0.0, 0.2), (0.82, 0.9, 1.0), (1.0, 1.35), (0.38, 0.48)),
    "pastel": Family(((0.8, 0.95), (0.42, 0.5)), (0.18, 0.35), (0.82, 0.95), ("paint", "wallpaper"),
                     ("tile", "wood"), (0.1, 0.13), (0.82, 0.95), ((0.85, 0.95), (0.45, 0.52)),
                     (0.25, 0.45), (0.9, 0.94, 1.0), (1.0, 1.3), (0.36, 0.46)),
    # in no default world: a generic corpus family (tools/corpus.py) a world may still name
    "industrial": Family(((0.0, 1.0),), (0.0, 0.05), (0.35, 0.55), ("stone", "plain"),
                         ("stone",), (0.05, 0.1), (0.15, 0.3), ((0.0, 1.0),),
                         (0.5, 0.8), (0.95, 0.95, 1.0), (1.1, 1.4), (0.25, 0.35)),
    # generic families: the stand-in for web-scale pre-training data (panogenpp.diffusion.corpus);
    # looks outside the world's population above
    "vivid": Family(((0.0, 1.0),), (0.55, 0.9), (0.55, 0.9), ("paint", "wallpaper", "tile"),
                    ("tile", "rug", "plain", "paint"), (0.0, 1.0), (0.3, 0.8), ((0.0, 1.0),),
                    (0.6, 0.95), (1.0, 1.0, 1.0), (1.0, 1.3), (0.3, 0.4)),
    "random": Family(((0.0, 1.0),), (0.0, 0.8), (0.2, 0.95),
                     ("paint", "wallpaper", "wood", "tile", "fabric", "stone", "plain"),
                     ("paint", "wallpaper", "wood", "tile", "fabric", "stone", "plain", "rug"),
                     (0.0, 1.0), (0.15, 0.9), ((0.0, 1.0),), (0.0, 0.9), (0.95, 0.95, 0.95),
                     (0.7, 1.4), (0.2, 0.45)),
    "dark": Family(((0.0, 1.0),), (0.1, 0.5), (0.15, 0.4), ("paint", "wallpaper", "stone", "wood"),
                   ("wood", "stone", "tile", "rug"), (0.0, 0.12), (0.1, 0.3), ((0.0, 1.0),),
                   (0.3, 0.8), (1.0, 0.75, 0.5), (0.6, 0.9), (0.15, 0.25)),
    "monochrome": Family(((0.0, 1.0),), (0.0, 0.04), (0.3, 0.95), ("paint", "plain", "tile"),
                         ("tile", "plain", "stone", "paint"), (0.0, 1.0), (0.2, 0.9), ((0.0, 1.0),),
                         (0.0, 0.05), (1.0, 1.0, 1.0), (0.8, 1.3), (0.25, 0.45)),
}

# Materials every house defines; furniture templates refer to these names.
MATERIALS = (
    "wall", "wall_accent", "floor", "floor_wet", "ceiling", "trim", "wood", "wood_dark",
    "fabric", "fabric2", "bedding", "ceramic", "metal", "stone", "black", "glass", "mirror",
    "foliage", "art", "books", "rug", "light",
    "wall_tile", "wallpaper", "panel", "carpet",  # room finishes (ROOM_FINISHES)
)
MATERIAL_ID = {m: i for i, m in enumerate(MATERIALS)}

# Room finishes: (wall material, floor material) per room type, as real homes are finished (tiled
# kitchens and bathrooms, carpeted and papered bedrooms, a panelled study), so that a view's room
# type shows in its walls and floor and not only in its furniture. A world option
# (world.room_finishes); without it every room has the house's "wall" and wet rooms "floor_wet",
# which is what the generic pre-training corpus (panogenpp.diffusion.corpus) is drawn with.
WET_ROOMS = ("bathroom", "laundry room", "kitchen")  # floors in "floor_wet" without room finishes
ROOM_FINISHES = {
    "living room": ("wall", "floor"),
    "dining room": ("wall_accent", "floor"),
    "hallway": ("wall", "floor_wet"),
    "stairs": ("wall", "floor"),
    "closet": ("wall", "floor"),  # the closed space beside the stairs
    "kitchen": ("wall_tile", "floor_wet"),
    "bathroom": ("wall_tile", "floor_wet"),
    "laundry room": ("wall_tile", "floor_wet"),
    "bedroom": ("wallpaper", "carpet"),
    "office": ("panel", "carpet"),
}


@dataclass(frozen=True)
class Style:
    family: str
    kinds: np.ndarray  # (M,) int: pattern kind per material
    colors: np.ndarray  # (M, 3) float in [0, 1]
    scales: np.ndarray  # (M,) float: pattern size in metres
    light_rgb: np.ndarray  # (3,)
    light_power: float
    ambient: float
    room_finishes: bool = False

    def to_json(self) -> dict:
        finishes = {"finishes": {t: {"wall": w, "floor": f} for t, (w, f) in ROOM_FINISHES.items()}} \
            if self.room_finishes else {}
        return {
            "family": self.family,
            "materials": {
                m: {"kind": KINDS[int(self.kinds[i])], "rgb": [round(float(c), 4) for c in self.colors[i]]}
                for i, m in enumerate(MATERIALS)
            },
            "light_rgb": [round(float(c), 4) for c in self.light_rgb],
            "light_power": round(self.light_power, 4),
            "ambient": round(self.ambient, 4),
            **finishes,
        }


def _hsv(rng: np.random.Generator, hues, sat, val) -> np.ndarray:
    lo, hi = hues[rng.integers(len(hues))]
    h = rng.uniform(lo, hi) % 1.0
    return np.array(colorsys.hsv_to_rgb(h, rng.uniform(*sat), rng.uniform(*val)))


def draw_style(rng: np.random.Generator, family_name: str, room_finishes: bool = False) -> Style:
    fam = FAMILIES[family_name]
    u = rng.uniform
    wall = _hsv(rng, fam.wall_hues, fam.wall_sat, fam.wall_val)
    wood = np.array(colorsys.hsv_to_rgb(u(*fam.wood_hue), u(0.45, 0.7), u(*fam.wood_val)))
    spec = {
        "wall": (rng.choice(fam.wall_kinds), wall, 0.15),
        "wall_accent": ("paint", _hsv(rng, fam.wall_hues, (fam.wall_sat[1], fam.wall_sat[1] + 0.2), fam.wall_val), 0.5),
        "floor": (rng.choice(fam.floor_kinds),
                  wood if u() < 0.6 else _hsv(rng, fam.wall_hues, (0.05, 0.25), (0.4, 0.7)), 0.18),
        "floor_wet": ("tile", _hsv(rng, fam.wall_hues, (0.0, 0.15), (0.65, 0.9)), 0.4),
        "ceiling": ("paint", np.full(3, u(0.86, 0.96)), 1.0),
        "trim": ("plain", np.full(3, u(0.85, 0.97)) if u() < 0.6 else wood * 0.8, 1.0),
        "wood": ("wood", wood, 0.12),
        "wood_dark": ("wood", wood * 0.55, 0.12),
        "fabric": ("fabric", _hsv(rng, fam.fabric_hues, fam.fabric_sat, (0.35, 0.75)), 0.05),
        "fabric2": ("fabric", _hsv(rng, fam.fabric_hues, fam.fabric_sat, (0.45, 0.85)), 0.05),
        "bedding": ("fabric", _hsv(rng, fam.fabric_hues, (0.0, fam.fabric_sat[0]), (0.8, 0.95)), 0.08),
        "ceramic": ("plain", np.array([0.93, 0.93, 0.92]), 1.0),
        "metal": ("plain", np.full(3, u(0.6, 0.8)), 1.0),
        "stone": ("stone", _hsv(rng, ((0.0, 1.0),), (0.0, 0.1), (0.5, 0.8)), 0.3),
        "black": ("plain", np.full(3, 0.06), 1.0),
        "glass": ("glass", np.array([0.75, 0.87, 1.0]), 0.6),
        "mirror": ("mirror", np.array([0.7, 0.75, 0.8]), 1.0),
        "foliage": ("foliage", np.array(colorsys.hsv_to_rgb(u(0.22, 0.36), u(0.5, 0.8), u(0.3, 0.55))), 0.04),
        "art": ("art", _hsv(rng, ((0.0, 1.0),), (0.5, 0.9), (0.5, 0.9)), 0.2),
        "books": ("books", _hsv(rng, fam.fabric_hues, (0.4, 0.8), (0.4, 0.7)), 0.04),
        "rug": ("rug", _hsv(rng, fam.fabric_hues, fam.fabric_sat, (0.3, 0.6)), 0.1),
        "light": ("light", np.array([1.0, 0.97, 0.9]), 1.0),
    }
    light_power, ambient = float(u(*fam.light_power)), float(u(*fam.ambient))
    # drawn last, so that the other materials and the lighting are those of a house without finishes
    spec |= {
        "wall_tile": ("tile", _hsv(rng, fam.wall_hues, (0.0, 0.12), (0.82, 0.95)), 0.15),
        "wallpaper": ("wallpaper", _hsv(rng, fam.fabric_hues, (0.15, 0.4), (0.55, 0.85)), 0.2),
        "panel": ("wood", wood * 0.85, 0.25),
        "carpet": ("fabric", _hsv(rng, fam.fabric_hues, (0.1, 0.35), (0.35, 0.6)), 0.05),
    }
    kinds = np.array([KIND_ID[str(spec[m][0])] for m in MATERIALS])
    colors = np.clip(np.array([spec[m][1] for m in MATERIALS], dtype=np.float64), 0, 1)
    scales = np.array([spec[m][2] for m in MATERIALS], dtype=np.float64)
    return Style(family_name, kinds, colors, scales, np.array(fam.light_rgb), light_power, ambient, room_finishes)
