"""Furniture templates: each object is a few axis-aligned boxes in a local frame.

Local frame: the object's footprint is [0, w] x [0, d], its back at y = d (against a wall when
wall-placed), its front facing -y, z up from the floor. A part is (class, material, box).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Part = tuple[str, str, tuple[float, float, float, float, float, float]]


@dataclass(frozen=True)
class Template:
    w: float
    d: float
    parts: tuple[Part, ...]
    mount: str = "floor"  # "floor" objects block walking; "wall" and "flat" ones do not


def _legs(cls, mat, w, d, top, s=0.05):
    return [(cls, mat, (x, y, 0.0, x + s, y + s, top))
            for x in (0.03, w - 0.03 - s) for y in (0.03, d - 0.03 - s)]


def bed(r):
    w = float(r.choice([1.0, 1.4, 1.6, 1.8]))
    n = 0.45  # nightstand width, one on each side
    W, d = w + 2 * n + 0.1, 2.05
    b0 = n + 0.05
    parts = [
        ("bed", "wood", (b0, 0.0, 0.0, b0 + w, d, 0.3)),
        ("bed", "bedding", (b0 + 0.02, 0.02, 0.3, b0 + w - 0.02, d - 0.1, 0.52)),
        ("bed", "bedding", (b0 + 0.1, d - 0.5, 0.52, b0 + w - 0.1, d - 0.12, 0.62)),
        ("bed", "wood_dark", (b0, d - 0.08, 0.0, b0 + w, d, 1.05)),
        ("nightstand", "wood", (0.0, d - 0.45, 0.0, n, d, 0.55)),
        ("nightstand", "wood", (W - n, d - 0.45, 0.0, W, d, 0.55)),
        ("lamp", "light", (0.12, d - 0.3, 0.55, 0.33, d - 0.1, 0.8)),
    ]
    return Template(W, d, tuple(parts))


def single_bed(r):
    """A bedroom's bed where the double bed with two nightstands does not fit: 0.9 m, one nightstand."""
    w, n, d = 0.9, 0.45, 2.0
    b0 = n + 0.05
    return Template(w + n + 0.05, d, (
        ("bed", "wood", (b0, 0.0, 0.0, b0 + w, d, 0.3)),
        ("bed", "bedding", (b0 + 0.02, 0.02, 0.3, b0 + w - 0.02, d - 0.1, 0.52)),
        ("bed", "bedding", (b0 + 0.1, d - 0.5, 0.52, b0 + w - 0.1, d - 0.12, 0.62)),
        ("bed", "wood_dark", (b0, d - 0.08, 0.0, b0 + w, d, 1.05)),
        ("nightstand", "wood", (0.0, d - 0.45, 0.0, n, d, 0.55)),
        ("lamp", "light", (0.12, d - 0.3, 0.55, 0.33, d - 0.1, 0.8)),
    ))


def wardrobe(r):
    w = float(r.uniform(1.0, 1.6))
    return Template(w, 0.6, (
        ("wardrobe", "wood", (0.0, 0.0, 0.0, w, 0.6, 2.1)),
        ("wardrobe", "wood_dark", (w / 2 - 0.01, -0.01, 0.2, w / 2 + 0.01, 0.0, 1.9)),
    ))


def sofa(r):
    w = float(r.uniform(1.8, 2.4))
    return Template(w, 0.9, (
        ("sofa", "fabric", (0.0, 0.0, 0.0, w, 0.9, 0.45)),
        ("sofa", "fabric", (0.0, 0.7, 0.45, w, 0.9, 0.85)),
        ("sofa", "fabric", (0.0, 0.0, 0.45, 0.18, 0.7, 0.62)),
        ("sofa", "fabric", (w - 0.18, 0.0, 0.45, w, 0.7, 0.62)),
        ("sofa", "fabric2", (0.3, 0.55, 0.45, 0.75, 0.7, 0.75)),
    ))


def armchair(r):
    return Template(0.9, 0.85, (
        ("armchair", "fabric2", (0.0, 0.0, 0.0, 0.9, 0.85, 0.42)),
        ("armchair", "fabric2", (0.0, 0.65, 0.42, 0.9, 0.85, 0.95)),
        ("armchair", "fabric2", (0.0, 0.0, 0.42, 0.15, 0.65, 0.6)),
        ("armchair", "fabric2", (0.75, 0.0, 0.42, 0.9, 0.65, 0.6)),
    ))


def coffee_table(r):
    w, d = float(r.uniform(0.9, 1.2)), 0.6
    return Template(w, d, (("coffee table", "wood", (0.0, 0.0, 0.36, w, d, 0.42)),
                           *_legs("coffee table", "wood_dark", w, d, 0.36)))


def tv(r):
    w = float(r.uniform(1.2, 1.8))
    return Template(w, 0.45, (
        ("cabinet", "wood_dark", (0.0, 0.0, 0.0, w, 0.45, 0.5)),
        ("tv", "black", (0.1, 0.25, 0.65, w - 0.1, 0.32, 0.65 + (w - 0.2) * 0.56)),
        ("tv", "black", (w / 2 - 0.1, 0.25, 0.5, w / 2 + 0.1, 0.35, 0.65)),
    ))


def rug(r):
    w, d = float(r.uniform(1.4, 2.4)), float(r.uniform(1.0, 1.8))
    return Template(w, d, (("rug", "rug", (0.0, 0.0, 0.0, w, d, 0.012)),), mount="flat")


def plant(r):
    h = float(r.uniform(0.9, 1.5))
    return Template(0.5, 0.5, (
        ("plant", "ceramic", (0.1, 0.1, 0.0, 0.4, 0.4, 0.35)),
        ("plant", "foliage", (0.0, 0.0, 0.35, 0.5, 0.5, h)),
    ))


def dining_set(r):
    w, d = float(r.uniform(1.4, 1.9)), 0.9
    W, D = w + 1.0, d + 1.0  # chairs on both long sides and the ends
    x0, y0 = 0.5, 0.5
    parts = [("dining table", "wood", (x0, y0, 0.71, x0 + w, y0 + d, 0.76)),
             *[(c, m, (b[0] + x0, b[1] + y0, b[2], b[3] + x0, b[4] + y0, b[5]))
               for c, m, b in _legs("dining table", "wood_dark", w, d, 0.71)]]
    for cx in np.linspace(x0 + 0.35, x0 + w - 0.35, 2):
        parts += [("chair", "wood", (cx - 0.22, 0.02, 0.0, cx + 0.22, 0.46, 0.46)),
                  ("chair", "wood", (cx - 0.22, 0.02, 0.46, cx + 0.22, 0.07, 0.95)),
                  ("chair", "wood", (cx - 0.22, D - 0.46, 0.0, cx + 0.22, D - 0.02, 0.46)),
                  ("chair", "wood", (cx - 0.22, D - 0.07, 0.46, cx + 0.22, D - 0.02, 0.95))]
    return Template(W, D, tuple(parts))


def small_dining_set(r):
    """A dining room's table where the full set does not fit (most dining rooms are under 3 m wide):
    a small table against a wall, two chairs on its free side."""
    w, d = float(r.uniform(1.0, 1.2)), 0.75
    D = d + 0.5
    parts = [("dining table", "wood", (0.0, 0.5, 0.71, w, D, 0.76)),
             *[(c, m, (b[0], b[1] + 0.5, b[2], b[3], b[4] + 0.5, b[5]))
               for c, m, b in _legs("dining table", "wood_dark", w, d, 0.71)]]
    for cx in (0.27, w - 0.27):
        parts += [("chair", "wood", (cx - 0.2, 0.02, 0.0, cx + 0.2, 0.46, 0.46)),
                  ("chair", "wood", (cx - 0.2, 0.02, 0.46, cx + 0.2, 0.07, 0.95))]
    return Template(w, D, tuple(parts))


def sideboard(r):
    w = float(r.uniform(1.2, 1.8))
    return Template(w, 0.45, (("cabinet", "wood_dark", (0.0, 0.0, 0.0, w, 0.45, 0.85)),
                              ("cabinet", "wood", (0.05, -0.01, 0.1, w - 0.05, 0.0, 0.75))))


def counter(r):
    w = float(r.uniform(2.0, 3.2))
    s = float(r.uniform(0.4, w - 1.0))
    return Template(w, 0.62, (
        ("counter", "wood", (0.0, 0.0, 0.0, w, 0.62, 0.88)),
        ("counter", "stone", (0.0, 0.0, 0.88, w, 0.62, 0.92)),
        ("sink", "metal", (s, 0.1, 0.92, s + 0.6, 0.5, 0.93)),
        ("cabinet", "wood", (0.0, 0.27, 1.45, w, 0.62, 2.15)),
    ))


def fridge(r):
    return Template(0.75, 0.7, (("refrigerator", "metal", (0.0, 0.0, 0.0, 0.75, 0.7, 1.85)),
                                ("refrigerator", "black", (0.62, -0.02, 0.9, 0.66, 0.0, 1.5))))


def stove(r):
    return Template(0.6, 0.62, (("stove", "metal", (0.0, 0.0, 0.0, 0.6, 0.62, 0.9)),
                                ("stove", "black", (0.02, 0.02, 0.9, 0.58, 0.6, 0.92))))


def toilet(r):
    return Template(0.42, 0.7, (("toilet", "ceramic", (0.03, 0.0, 0.0, 0.39, 0.55, 0.42)),
                                ("toilet", "ceramic", (0.0, 0.5, 0.0, 0.42, 0.7, 0.8))))


def bath_sink(r):
    return Template(0.7, 0.5, (
        ("sink", "wood", (0.0, 0.0, 0.0, 0.7, 0.5, 0.82)),
        ("sink", "ceramic", (0.0, 0.0, 0.82, 0.7, 0.5, 0.88)),
        ("mirror", "mirror", (0.05, 0.47, 1.2, 0.65, 0.5, 1.9)),
    ))


def bathtub(r):
    w = float(r.uniform(1.5, 1.75))
    return Template(w, 0.75, (("bathtub", "ceramic", (0.0, 0.0, 0.0, w, 0.75, 0.55)),))


def desk(r):
    w = float(r.uniform(1.1, 1.5))
    D = 1.3  # desk plus the chair in front of it
    y0 = D - 0.65
    return Template(w, D, (
        ("desk", "wood", (0.0, y0, 0.72, w, D, 0.76)),
        ("desk", "wood_dark", (0.0, y0, 0.0, 0.05, D, 0.72)),
        ("desk", "wood_dark", (w - 0.05, y0, 0.0, w, D, 0.72)),
        ("computer", "black", (w / 2 - 0.28, D - 0.2, 0.8, w / 2 + 0.28, D - 0.16, 1.15)),
        ("chair", "fabric", (w / 2 - 0.25, 0.1, 0.0, w / 2 + 0.25, 0.6, 0.48)),
        ("chair", "fabric", (w / 2 - 0.25, 0.02, 0.48, w / 2 + 0.25, 0.1, 1.0)),
    ))


def bookshelf(r):
    w = float(r.uniform(0.8, 1.2))
    parts = [("bookshelf", "wood", (0.0, 0.0, 0.0, w, 0.35, 0.04)),
             ("bookshelf", "wood", (0.0, 0.33, 0.0, w, 0.35, 2.0)),
             ("bookshelf", "wood", (0.0, 0.0, 0.0, 0.03, 0.35, 2.0)),
             ("bookshelf", "wood", (w - 0.03, 0.0, 0.0, w, 0.35, 2.0))]
    for z in (0.05, 0.55, 1.05, 1.55):
        parts += [("bookshelf", "wood", (0.0, 0.0, z + 0.4, w, 0.35, z + 0.44)),
                  ("bookshelf", "books", (0.03, 0.05, z, w - 0.03, 0.33, z + float(r.uniform(0.25, 0.38))))]
    return Template(w, 0.35, tuple(parts))


def washer(r, cls="washing machine"):
    return Template(0.6, 0.6, ((cls, "ceramic", (0.0, 0.0, 0.0, 0.6, 0.6, 0.85)),
                               (cls, "black", (0.15, -0.01, 0.25, 0.45, 0.0, 0.55))))


def dryer(r):
    return washer(r, "dryer")


def shelves(r):
    w = float(r.uniform(0.8, 1.4))
    parts = [("shelves", "metal", (x, 0.0, 0.0, x + 0.03, 0.4, 1.8)) for x in (0.0, w - 0.03)]
    parts += [("shelves", "metal", (0.0, 0.0, z, w, 0.4, z + 0.03)) for z in (0.3, 0.8, 1.3, 1.77)]
    return Template(w, 0.4, tuple(parts))


def bench(r):
    w = float(r.uniform(0.9, 1.3))
    return Template(w, 0.4, (("bench", "wood", (0.0, 0.0, 0.38, w, 0.4, 0.45)),
                             ("bench", "wood_dark", (0.05, 0.05, 0.0, w - 0.05, 0.35, 0.38))))


def picture(r):
    w, h = float(r.uniform(0.5, 1.0)), float(r.uniform(0.4, 0.7))
    z0 = float(r.uniform(1.25, 1.5))
    return Template(w, 0.03, (("picture", "trim", (0.0, 0.0, z0, w, 0.03, z0 + h)),
                              ("picture", "art", (0.04, -0.002, z0 + 0.04, w - 0.04, 0.0, z0 + h - 0.04))),
                    mount="wall")


# Per room type: (placement, template, probability). Placement "wall" puts the back against a
# wall, "center" near the room centre, "corner" into a corner.
ROOM_FURNITURE = {
    "bedroom": [("wall", bed, 1.0), ("wall", wardrobe, 0.8), ("wall", picture, 0.7),
                ("center", rug, 0.4), ("corner", plant, 0.4), ("wall", desk, 0.3)],
    "bathroom": [("wall", toilet, 1.0), ("wall", bath_sink, 1.0), ("wall", bathtub, 0.6),
                 ("wall", shelves, 0.2)],
    "kitchen": [("wall", counter, 1.0), ("wall", fridge, 1.0), ("wall", stove, 1.0),
                ("wall", counter, 0.4), ("corner", plant, 0.3)],
    "living room": [("center", rug, 0.8), ("wall", sofa, 1.0), ("wall", tv, 0.9),
                    ("center", coffee_table, 0.8), ("wall", armchair, 0.6), ("corner", plant, 0.6),
                    ("wall", bookshelf, 0.4), ("wall", picture, 0.8)],
    "dining room": [("center", dining_set, 1.0), ("wall", sideboard, 0.7), ("corner", plant, 0.5),
                    ("wall", picture, 0.8)],
    "office": [("wall", desk, 1.0), ("wall", bookshelf, 1.0), ("wall", bookshelf, 0.5),
               ("corner", plant, 0.5), ("wall", picture, 0.4)],
    "laundry room": [("wall", washer, 1.0), ("wall", dryer, 1.0), ("wall", shelves, 0.8),
                     ("wall", bath_sink, 0.3)],
    "hallway": [("wall", picture, 0.8), ("wall", bench, 0.4), ("corner", plant, 0.4),
                ("wall", picture, 0.4)],
    "stairs": [],
    "closet": [],
}

# What a room's defining furniture shrinks to, and where it goes, when the full piece does not fit
# (tried only then, so the houses where it fits draw exactly as before).
COMPACT = {dining_set: ("wall", small_dining_set), bed: ("wall", single_bed)}
