"""Procedural houses: floor plans, walls with doors and windows, furniture, stairs, viewpoints.

Everything is an axis-aligned box, so the renderer and the line-of-sight tests share one
primitive. A house is a footprint split into rooms (binary space partition); two-floor houses
have a strip along one side holding the stairs. Viewpoints sit in doorways and on a grid inside
each room at camera height; `unobstructed` is real line of sight at camera and knee height.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from .. import geometry
from ..errors import PanogenError
from ..seeding import rng as make_rng
from . import furniture as F
from .styles import MATERIAL_ID, ROOM_FINISHES, WET_ROOMS, Style, draw_style

FLOOR_HEIGHT = 3.0  # floor-to-floor
CEILING = 2.8  # floor surface to ceiling
WALL_T = 0.12
# The drawing's version: bumped whenever a change draws other houses from the same seeds, so that
# caches of rendered houses (the pre-training corpora) know they are stale. 2: compact furniture.
LAYOUT_VERSION = 2
DOOR_W, DOOR_H = 0.9, 2.1
CAMERA_H = 1.5
KNEE_H = 0.5
MAX_EDGE = 3.0  # metres; neighbouring viewpoints are 1-3 m apart
MIN_SPACING = 1.0
VISIBLE_RANGE = 10.0
STAIR_STEPS, STAIR_RUN = 12, 0.3

CLASSES = (
    "wall", "floor", "ceiling", "door", "window", "stairs", "light", "bed", "nightstand", "lamp",
    "wardrobe", "sofa", "armchair", "coffee table", "tv", "cabinet", "rug", "plant",
    "dining table", "chair", "counter", "sink", "refrigerator", "stove", "toilet", "mirror",
    "bathtub", "desk", "computer", "bookshelf", "washing machine", "dryer", "shelves", "bench",
    "picture",
)
CLASS_ID = {c: i for i, c in enumerate(CLASSES)}
# Structural classes are not "objects" when describing a scene.
STRUCTURE = {"wall", "floor", "ceiling", "light"}

ROOM_TYPES = ("living room", "kitchen", "bedroom", "bathroom", "dining room", "office",
              "laundry room", "hallway", "stairs")


@dataclass
class Room:
    index: int
    type: str
    floor: int
    rect: tuple[float, float, float, float]  # x0, y0, x1, y1 (wall centre lines)
    z0: float  # floor surface
    z1: float  # ceiling
    doorable: bool = True

    @property
    def light(self) -> np.ndarray:
        x0, y0, x1, y1 = self.rect
        return np.array([(x0 + x1) / 2, (y0 + y1) / 2, self.z1 - 0.3])


@dataclass
class ViewpointSpec:
    image_id: str
    position: np.ndarray  # camera centre (3,)
    floor_z: float  # floor surface under the camera
    room: int
    rotation: np.ndarray  # skybox frame -> world (3, 3)
    doorway: tuple[int, int] | None = None


@dataclass
class House:
    scan: str
    split: str
    style: Style
    rooms: list[Room]
    lo: np.ndarray  # (B, 3)
    hi: np.ndarray  # (B, 3)
    mat: np.ndarray  # (B,) material id
    cls: np.ndarray  # (B,) class id
    box_room: np.ndarray  # (B,) room index or -1
    objects: list[dict]  # furniture placements by class: class, room, centre
    viewpoints: list[ViewpointSpec]
    unobstructed: np.ndarray  # (N, N) bool
    visible: np.ndarray  # (N, N) bool
    box_obj: np.ndarray  # (B,) object instance id, -1 for the building (walls, floors, doors, windows, stairs, lights)
    instances: list[dict]  # object instances (REVERIE's objects): id, class, room, lo, hi (their boxes' bounds)
    floors: int = 1
    meta: dict = field(default_factory=dict)


class _Boxes:
    def __init__(self):
        self.rows: list[tuple] = []
        self.instances: list[dict] = []

    def add(self, lo, hi, mat: str, cls: str, room: int = -1, obj: int = -1):
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
        if np.all(hi - lo > 1e-6):
            self.rows.append((lo, hi, MATERIAL_ID[mat], CLASS_ID[cls], room, obj))

    def add_furniture(self, parts, room: int):
        """A placed template's parts (class, material, lo, hi): each group of same-class parts that
        touch (within 1 mm) is one object instance, so a bed's frame, mattress, pillow and headboard
        are one bed and its two nightstands two; ids count up in the order of creation."""
        lo, hi = np.array([p[2] for p in parts]), np.array([p[3] for p in parts])
        group = list(range(len(parts)))
        for i in range(len(parts)):
            for j in range(i):
                if parts[i][0] == parts[j][0] and np.all(lo[i] <= hi[j] + 1e-3) and np.all(lo[j] <= hi[i] + 1e-3):
                    old = group[i]  # join i's group to j's
                    group = [group[j] if g == old else g for g in group]
        ids = {g: len(self.instances) + k for k, g in enumerate(dict.fromkeys(group))}
        for g, obj in ids.items():
            m = np.array(group) == g
            self.instances.append({"id": obj, "class": parts[group.index(g)][0], "room": room,
                                   "lo": lo[m].min(0).tolist(), "hi": hi[m].max(0).tolist()})
        for (cls, mat, a, b), g in zip(parts, group):
            self.add(a, b, mat, cls, room, ids[g])

    def arrays(self):
        lo = np.array([r[0] for r in self.rows], dtype=np.float64)
        hi = np.array([r[1] for r in self.rows], dtype=np.float64)
        return lo, hi, np.array([r[2] for r in self.rows]), np.array([r[3] for r in self.rows]), \
            np.array([r[4] for r in self.rows])

    def box_obj(self) -> np.ndarray:
        return np.array([r[5] for r in self.rows])


def _hex_id(*keys) -> str:
    return hashlib.sha256("\x1f".join(map(str, keys)).encode()).hexdigest()[:32]


_B62 = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"


def scan_id(seed: int, stream: str, k: int) -> str:
    """An 11-character id shaped like Matterport3D's (e.g. 17DRP5sb8fy), of house k of a stream."""
    n = int.from_bytes(hashlib.sha256(f"{seed}\x1fscan\x1f{stream}\x1f{k}".encode()).digest()[:9], "little")
    out = []
    for _ in range(11):
        n, r = divmod(n, 62)
        out.append(_B62[r])
    return "".join(out)


# ----------------------------------------------------------------------------- floor plan

def _bsp(rng, rect, n, min_side=2.5):
    leaves = [rect]
    while len(leaves) < n:
        order = sorted(range(len(leaves)), key=lambda i: -(leaves[i][2] - leaves[i][0]) * (leaves[i][3] - leaves[i][1]))
        for i in order:
            x0, y0, x1, y1 = leaves[i]
            w, d = x1 - x0, y1 - y0
            axis = 0 if w >= d else 1
            size = (w, d)[axis]
            if size < 2 * min_side:
                axis, size = 1 - axis, (w, d)[1 - axis]
            if size < 2 * min_side:
                continue
            lo = max(0.38, min_side / size)
            cut = rng.uniform(lo, 1 - lo) * size
            if axis == 0:
                a, b = (x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)
            else:
                a, b = (x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)
            leaves[i:i + 1] = [a, b]
            break
        else:
            break
    return leaves


def _shared_wall(a, b):
    """Shared boundary of two rectangles: (axis, coord, lo, hi) or None. axis 0: wall at x=coord."""
    for axis in (0, 1):
        lo_i, hi_i = (0, 2) if axis == 0 else (1, 3)
        o_lo, o_hi = (1, 3) if axis == 0 else (0, 2)
        for c1, c2 in ((a[hi_i], b[lo_i]), (a[lo_i], b[hi_i])):
            if abs(c1 - c2) < 1e-6:
                lo, hi = max(a[o_lo], b[o_lo]), min(a[o_hi], b[o_hi])
                if hi - lo > 1e-6:
                    return axis, c1, lo, hi
    return None


def _assign_types(rng, rects, floor, two_floor):
    order = sorted(range(len(rects)), key=lambda i: -(rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1]))
    types = [None] * len(rects)
    if not two_floor:
        fixed = ["living room", "kitchen"]
        pool = ["bedroom", "bedroom", "dining room", "office", "laundry room"]
    elif floor == 0:
        fixed = ["living room", "kitchen"]
        pool = ["dining room", "laundry room", "office"]
    else:
        fixed = []
        pool = ["bedroom", "bedroom", "office"]
    smallest = order[-1]
    if not two_floor or floor == 1:
        types[smallest] = "bathroom"
    free = [i for i in order if types[i] is None]
    for i, t in zip(free, fixed):
        types[i] = t
    rest = [i for i in free if types[i] is None]
    extra = [str(t) for t in rng.permutation(pool)]
    for i in rest:
        types[i] = extra.pop() if extra else "bedroom"
    return types


def _floor_plan(rng, two_floor):
    # two-floor houses have a smaller footprint so both floors together stay in the budget
    W, D = ((rng.uniform(6.5, 8.0), rng.uniform(7.2, 8.2)) if two_floor
            else (rng.uniform(8.0, 11.5), rng.uniform(7.0, 9.5)))
    strip = two_floor or rng.uniform() < 0.5
    sw = rng.uniform(1.6, 2.0) if strip else 0.0
    rooms: list[Room] = []
    stairs = None
    if two_floor:
        ys = rng.uniform(2.0, 2.6)
        L = STAIR_STEPS * STAIR_RUN
        top = 2 * FLOOR_HEIGHT - (FLOOR_HEIGHT - CEILING)
        rooms.append(Room(0, "hallway", 0, (0, 0, sw, ys), 0.0, top))
        rooms.append(Room(1, "stairs", 0, (0, ys, sw, ys + L), 0.0, top, doorable=False))
        rooms.append(Room(2, "hallway", 1, (0, ys + L, sw, D), FLOOR_HEIGHT, top))
        # the space under the upper hallway is a closed store room, never seen
        rooms.append(Room(3, "closet", 0, (0, ys + L, sw, D), 0.0, CEILING, doorable=False))
        stairs = (sw, ys, L)
        for floor, n in ((0, 2), (1, int(rng.integers(2, 4)))):
            rects = _bsp(rng, (sw, 0, W, D), n)
            for rect, t in zip(rects, _assign_types(rng, rects, floor, True)):
                z0 = floor * FLOOR_HEIGHT
                rooms.append(Room(len(rooms), t, floor, rect, z0, z0 + CEILING))
    else:
        if strip:
            rooms.append(Room(0, "hallway", 0, (0, 0, sw, D), 0.0, CEILING))
        rects = _bsp(rng, (sw, 0, W, D), int(rng.integers(3, 6)))
        for rect, t in zip(rects, _assign_types(rng, rects, 0, False)):
            rooms.append(Room(len(rooms), t, 0, rect, 0.0, CEILING))
    return (W, D), rooms, stairs


# ----------------------------------------------------------------------------- doors and walls

def _doors(rng, rooms):
    """Spanning tree of door connections per floor (plus a few extras); hallways preferred."""
    doors = []
    for floor in sorted({r.floor for r in rooms}):
        ids = [r.index for r in rooms if r.floor == floor and r.doorable]
        cand = []
        for i in ids:
            for j in ids:
                if i < j:
                    s = _shared_wall(rooms[i].rect, rooms[j].rect)
                    if s and s[3] - s[2] >= DOOR_W + 0.5:
                        hall = "hallway" in (rooms[i].type, rooms[j].type)
                        cand.append((rng.uniform() - (1.0 if hall else 0.0), i, j, s))
        cand.sort(key=lambda c: c[0])
        g = nx.Graph()
        g.add_nodes_from(ids)
        for w, i, j, s in cand:
            if not nx.has_path(g, i, j) or (w < -0.4 and rng.uniform() < 0.5) or rng.uniform() < 0.15:
                g.add_edge(i, j)
                axis, c, lo, hi = s
                centre = rng.uniform(lo + 0.25 + DOOR_W / 2, hi - 0.25 - DOOR_W / 2)
                doors.append((i, j, axis, c, centre))
        if not nx.is_connected(g):
            return None
    return doors


def _vertical_extent(r: Room) -> tuple[float, float]:
    """Floor level to the next floor level above the room's ceiling."""
    return r.floor * FLOOR_HEIGHT, np.ceil((r.z1 + 0.15) / FLOOR_HEIGHT) * FLOOR_HEIGHT


def _wall_segments(rooms, footprint):
    """All wall segments (axis, coord, lo, hi, z0, z1, (room, other room or -1))."""
    W, D = footprint
    segs = []
    for a in range(len(rooms)):
        for b in range(a + 1, len(rooms)):
            ra, rb = rooms[a], rooms[b]
            if "stairs" in (ra.type, rb.type) and "hallway" in (ra.type, rb.type):
                continue  # the stair strip is one open space
            (za0, za1), (zb0, zb1) = _vertical_extent(ra), _vertical_extent(rb)
            z0, z1 = max(za0, zb0), min(za1, zb1)
            s = _shared_wall(ra.rect, rb.rect)
            if s and z1 - z0 > 1e-6:
                segs.append((*s, z0, z1, (ra.index, rb.index)))
    for r in rooms:  # exterior: each room edge lying on the footprint boundary
        x0, y0, x1, y1 = r.rect
        z0, z1 = _vertical_extent(r)
        for axis, c, lo, hi in ((0, x0, y0, y1), (0, x1, y0, y1), (1, y0, x0, x1), (1, y1, x0, x1)):
            if abs(c) < 1e-6 or abs(c - (W if axis == 0 else D)) < 1e-6:
                segs.append((axis, c, lo, hi, z0, z1, (r.index, -1)))
    return segs


def _build_walls(rng, boxes, rooms, doors, footprint, finishes=False):
    segs = _wall_segments(rooms, footprint)
    door_at = {}
    for i, j, axis, c, centre in doors:
        door_at.setdefault(frozenset((i, j)), []).append(centre)
    windows = []
    for axis, c, lo, hi, z0, z1, beside in segs:
        cuts = sorted(g for g in door_at.get(frozenset(beside), []) if lo < g < hi)
        pieces, start = [], lo
        for g in cuts:
            pieces.append((start, g - DOOR_W / 2))
            start = g + DOOR_W / 2
        pieces.append((start, hi))

        def wall_box(a, b, za, zb, mat="wall", cls="wall", thick=WALL_T, room=-1, side=0):
            """side 0: centred on the wall line; -1 / +1: the half on its low / high side."""
            c0, c1 = ((c - thick / 2, c + thick / 2) if side == 0
                      else (c - thick / 2, c) if side < 0 else (c, c + thick / 2))
            if axis == 0:
                boxes.add((c0, a, za), (c1, b, zb), mat, cls, room)
            else:
                boxes.add((a, c0, za), (b, c1, zb), mat, cls, room)

        ext = beside[1] == -1
        wall_mat = "wall_accent" if ext and rng.uniform() < 0.3 else "wall"
        if rooms[beside[0]].type in ("bathroom", "laundry room"):
            wall_mat = "floor_wet" if rng.uniform() < 0.5 else wall_mat
        if finishes and not ext:  # each room's face of the wall in its own finish: two half slabs
            faces = [(ROOM_FINISHES[rooms[i].type][0], i, -1 if _room_below(rooms[i], axis, c) else 1) for i in beside]
        else:
            faces = [(ROOM_FINISHES[rooms[beside[0]].type][0] if finishes else wall_mat, beside[0], 0)]
        for mat, i, side in faces:
            for a, b in pieces:
                wall_box(a - WALL_T / 2, b + WALL_T / 2, z0, z1, mat, room=i, side=side)
        for g in cuts:
            for mat, i, side in faces:
                wall_box(g - DOOR_W / 2, g + DOOR_W / 2, z0 + DOOR_H, z1, mat, room=i, side=side)
            # door frame: jambs and lintel trim, proud of the wall on both sides
            for s in (-1, 1):
                e = g + s * DOOR_W / 2
                wall_box(min(e, e - s * 0.06), max(e, e - s * 0.06), z0, z0 + DOOR_H + 0.06,
                         "trim", "door", WALL_T + 0.04)
            wall_box(g - DOOR_W / 2, g + DOOR_W / 2, z0 + DOOR_H, z0 + DOOR_H + 0.06, "trim", "door", WALL_T + 0.04)
        room = rooms[beside[0]]
        if ext and room.type in ("living room", "bedroom", "kitchen", "dining room", "office", "hallway") \
                and hi - lo > 2.2 and abs(z0 - room.z0) < 1e-6 and rng.uniform() < 0.75:
            wc, ww = (lo + hi) / 2 + rng.uniform(-0.3, 0.3) * (hi - lo - 2.0), rng.uniform(0.9, min(1.8, hi - lo - 1.0))
            windows.append((axis, c, wc, ww, room))
    for axis, c, wc, ww, room in windows:
        x0, y0, x1, y1 = room.rect
        inward = 1 if (c < (x0 + x1) / 2 if axis == 0 else c < (y0 + y1) / 2) else -1
        face = c + inward * (WALL_T / 2 + 0.01)
        za, zb = room.z0 + 0.9, room.z0 + 2.1
        if axis == 0:
            boxes.add((face - 0.01, wc - ww / 2, za), (face + 0.01, wc + ww / 2, zb), "glass", "window", room.index)
            boxes.add((face - 0.03, wc - ww / 2 - 0.05, za - 0.06),
                      (face + 0.03, wc + ww / 2 + 0.05, za), "trim", "window", room.index)
        else:
            boxes.add((wc - ww / 2, face - 0.01, za), (wc + ww / 2, face + 0.01, zb), "glass", "window", room.index)
            boxes.add((wc - ww / 2 - 0.05, face - 0.03, za - 0.06),
                      (wc + ww / 2 + 0.05, face + 0.03, za), "trim", "window", room.index)


def _room_below(room, axis, c) -> bool:
    """Whether the room lies on the low-coordinate side of the wall line at c."""
    x0, y0, x1, y1 = room.rect
    return (x0 + x1 if axis == 0 else y0 + y1) / 2 < c


def _build_slabs_and_stairs(boxes, rooms, stairs, finishes=False):
    for r in rooms:
        x0, y0, x1, y1 = r.rect
        if finishes:
            floor_mat = ROOM_FINISHES[r.type][1]
        else:
            floor_mat = "floor_wet" if r.type in WET_ROOMS else "floor"
        boxes.add((x0, y0, r.z0 - 0.1), (x1, y1, r.z0), floor_mat, "floor", r.index)
        boxes.add((x0, y0, r.z1), (x1, y1, r.z1 + 0.1), "ceiling", "ceiling", r.index)
        cx, cy, cz = r.light
        boxes.add((cx - 0.25, cy - 0.25, r.z1 - 0.06), (cx + 0.25, cy + 0.25, r.z1), "light", "light", r.index)
    if stairs:
        sw, ys, L = stairs
        rise = FLOOR_HEIGHT / STAIR_STEPS
        stair_room = next(r.index for r in rooms if r.type == "stairs")
        for k in range(STAIR_STEPS):
            boxes.add((0, ys + k * STAIR_RUN, 0), (sw, ys + (k + 1) * STAIR_RUN, (k + 1) * rise),
                      "wood", "stairs", stair_room)


# ----------------------------------------------------------------------------- furniture

def _place(template, room_rect, placement, rng):
    """Candidate world boxes for a template; returns (parts_world, footprint) or None."""
    x0, y0, x1, y1 = room_rect
    x0, y0, x1, y1 = x0 + WALL_T / 2, y0 + WALL_T / 2, x1 - WALL_T / 2, y1 - WALL_T / 2
    w, d = template.w, template.d
    if placement == "center":
        side = str(rng.choice(["N", "S", "E", "W"]))
        ww, dd = (w, d) if side in "NS" else (d, w)
        if ww > x1 - x0 - 1.2 or dd > y1 - y0 - 1.2:
            return None
        cx = (x0 + x1) / 2 + rng.uniform(-0.2, 0.2) * (x1 - x0 - ww - 1.2)
        cy = (y0 + y1) / 2 + rng.uniform(-0.2, 0.2) * (y1 - y0 - dd - 1.2)
        ox, oy = cx - ww / 2, cy - dd / 2
    else:
        side = str(rng.choice(["N", "S", "E", "W"]))
        along = (x1 - x0) if side in "NS" else (y1 - y0)
        if w > along - 0.1:
            return None
        if placement == "corner":
            off = 0.02 if rng.uniform() < 0.5 else along - w - 0.02
        else:
            off = rng.uniform(0.05, along - w - 0.05)
        ox, oy = off, 0.0  # resolved per side below
    out = []
    for cls, mat, (a0, b0, c0, a1, b1, c1) in template.parts:
        pts = []
        for la, lb in ((a0, b0), (a1, b1)):
            if placement == "center":
                X, Y = {"N": (la, lb), "S": (w - la, d - lb), "E": (lb, w - la), "W": (d - lb, la)}[side]
                pts.append((ox + X, oy + Y))
            else:
                pts.append({
                    "N": (x0 + ox + la, y1 - d + lb),
                    "S": (x0 + ox + (w - la), y0 + (d - lb)),
                    "E": (x1 - d + lb, y0 + ox + (w - la)),
                    "W": (x0 + (d - lb), y0 + ox + la),
                }[side])
        (px0, py0), (px1, py1) = pts
        out.append((cls, mat, (min(px0, px1), min(py0, py1), c0), (max(px0, px1), max(py0, py1), c1)))
    fx0 = min(p[2][0] for p in out)
    fy0 = min(p[2][1] for p in out)
    fx1 = max(p[3][0] for p in out)
    fy1 = max(p[3][1] for p in out)
    return out, (fx0, fy0, fx1, fy1)


def _overlap(a, b, margin=0.0):
    return a[0] < b[2] + margin and b[0] < a[2] + margin and a[1] < b[3] + margin and b[1] < a[3] + margin


def _furnish(rng, boxes, rooms, doors):
    clear = {r.index: [] for r in rooms}  # door clearance zones per room
    for i, j, axis, c, centre in doors:
        h = DOOR_W / 2 + 0.25
        zone = (c - 1.0, centre - h, c + 1.0, centre + h) if axis == 0 else (centre - h, c - 1.0, centre + h, c + 1.0)
        clear[i].append(zone)
        clear[j].append(zone)
    objects, blocked = [], {r.index: [] for r in rooms}
    two_floor = any(r.type == "stairs" for r in rooms)
    for r in rooms:
        if two_floor and r.type == "hallway":
            continue  # the stair strip's hallways have open sides: nothing to stand against
        taken_floor, taken_wall = [], []
        for placement, make, prob in F.ROOM_FURNITURE[r.type]:
            if rng.uniform() >= prob:
                continue
            for where, maker in ((placement, make), F.COMPACT.get(make, (None, None))):
                if maker is None:
                    break
                t = maker(rng)
                placed = _fit(t, r, where, rng, clear[r.index], taken_floor, taken_wall)
                if placed is None:
                    continue
                parts, fp = placed
                if t.mount == "floor":
                    blocked[r.index].append(fp)
                boxes.add_furniture([(cls, mat, (lo[0], lo[1], r.z0 + lo[2]), (hi[0], hi[1], r.z0 + hi[2]))
                                     for cls, mat, lo, hi in parts], r.index)
                main = t.parts[0][0]
                objects.append({"class": main, "room": r.index,
                                "centre": [round((fp[0] + fp[2]) / 2, 3), round((fp[1] + fp[3]) / 2, 3), r.z0]})
                for cls in sorted({p[0] for p in t.parts} - {main}):
                    objects.append({"class": cls, "room": r.index, "centre": objects[-1]["centre"]})
                break
    return objects, blocked


def _fit(t, room, placement, rng, clear, taken_floor, taken_wall, tries=25):
    """Up to `tries` random placements of template t in the room; the first that keeps the doors clear
    and (for standing and wall items) avoids what is already placed, else None."""
    for _ in range(tries):
        placed = _place(t, room.rect, placement, rng)
        if placed is None:
            continue
        fp = placed[1]
        if t.mount != "flat":
            # wall items avoid each other and what stands in front of them
            taken = taken_floor if t.mount == "floor" else taken_floor + taken_wall
            if any(_overlap(fp, z) for z in clear) or any(_overlap(fp, z, 0.1) for z in taken):
                continue
            (taken_floor if t.mount == "floor" else taken_wall).append(fp)
        return placed
    return None


# ----------------------------------------------------------------------------- viewpoints

def _viewpoint_sites(rng, rooms, doors, stairs, blocked):
    sites = []  # (x, y, floor_z, room, doorway)

    def free(x, y, room, margin=0.3):
        return not any(_overlap((x, y, x, y), fp, margin) for fp in blocked[room])

    def far(x, y, z):
        return all(np.hypot(x - s[0], y - s[1]) >= MIN_SPACING or abs(z - s[2]) > 1.0 for s in sites)

    if stairs:
        sw, ys, L = stairs
        hall0 = next(r.index for r in rooms if r.type == "hallway" and r.floor == 0)
        hall1 = next(r.index for r in rooms if r.type == "hallway" and r.floor == 1)
        stair_room = next(r.index for r in rooms if r.type == "stairs")
        # bottom, middle (on the top of step 6) and top of the flight, each 2.7-2.95 m apart
        sites.append((sw / 2, ys - 0.6, 0.0, hall0, None))
        sites.append((sw / 2, ys + 5.5 * STAIR_RUN, 6 * FLOOR_HEIGHT / STAIR_STEPS, stair_room, None))
        sites.append((sw / 2, ys + L + 0.5, FLOOR_HEIGHT, hall1, None))
    for i, j, axis, c, centre in doors:
        x, y = (c, centre) if axis == 0 else (centre, c)
        if far(x, y, rooms[i].z0):
            sites.append((x, y, rooms[i].z0, j if rooms[i].type == "hallway" else i, (i, j)))
    for r in rooms:
        if r.type in ("stairs", "closet"):
            continue
        x0, y0, x1, y1 = r.rect
        if r.type == "hallway" and stairs:
            y0 = max(y0, stairs[1] + stairs[2]) if r.floor == 1 else y0
            y1 = min(y1, stairs[1]) if r.floor == 0 else y1
        nx_ = max(1, int(np.ceil((x1 - x0 - 1.0) / 2.4)))
        ny_ = max(1, int(np.ceil((y1 - y0 - 1.0) / 2.4)))
        for a in range(nx_):
            for b in range(ny_):
                gx = x0 + (x1 - x0) * (a + 0.5) / nx_ + rng.uniform(-0.15, 0.15)
                gy = y0 + (y1 - y0) * (b + 0.5) / ny_ + rng.uniform(-0.15, 0.15)
                for dx, dy in ((0, 0), (0.5, 0), (-0.5, 0), (0, 0.5), (0, -0.5), (0.5, 0.5), (-0.5, -0.5),
                               (0.5, -0.5), (-0.5, 0.5), (0.9, 0), (-0.9, 0), (0, 0.9), (0, -0.9)):
                    x, y = gx + dx, gy + dy
                    if x0 + 0.4 < x < x1 - 0.4 and y0 + 0.4 < y < y1 - 0.4 and free(x, y, r.index) \
                            and far(x, y, r.z0):
                        sites.append((x, y, r.z0, r.index, None))
                        break
    return sites


def _segments_blocked(a, b, lo, hi):
    """(P,) bool: does segment a[p]->b[p] pass through any box? a, b: (P, 3)."""
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1 = (lo[None] - a[:, None]) * inv[:, None]
        t2 = (hi[None] - a[:, None]) * inv[:, None]
    tn = np.minimum(t1, t2).max(axis=2)
    tf = np.maximum(t1, t2).min(axis=2)
    hit = (tn <= tf) & (tf > 1e-6) & (tn < 1 - 1e-6)
    return hit.any(axis=1)


def line_of_sight(pos, floor_z, lo, hi, height_above_floor=None):
    """(N, N) bool line of sight between cameras (or at a height above each one's floor)."""
    p = pos.copy()
    if height_above_floor is not None:
        p[:, 2] = floor_z + height_above_floor
    n = len(p)
    ii, jj = np.triu_indices(n, 1)
    blocked = _segments_blocked(p[ii], p[jj], lo, hi)
    m = np.zeros((n, n), bool)
    m[ii, jj] = ~blocked
    return m | m.T


def _connectivity(house_pos, floor_z, lo, hi):
    dist = np.linalg.norm(house_pos[:, None] - house_pos[None], axis=2)
    dz = np.abs(house_pos[:, None, 2] - house_pos[None, :, 2])
    eye = line_of_sight(house_pos, floor_z, lo, hi)
    knee = line_of_sight(house_pos, floor_z, lo, hi, KNEE_H)
    unobstructed = eye & knee & (dist <= MAX_EDGE) & (dz <= 1.6)
    visible = eye & (dist <= VISIBLE_RANGE)
    np.fill_diagonal(unobstructed, False)
    np.fill_diagonal(visible, False)
    return unobstructed, visible | unobstructed


def generate_house(seed: int, stream: str, k: int, family: str, cfg: dict) -> House:
    """Draw house k of a stream (a split, or the world's one population: build.house_of), deterministic
    from (seed, stream, k) and recorded as of split `stream`; retries until it is valid."""
    scan = scan_id(seed, stream, k)
    vmin, vmax = cfg["viewpoints"]
    for attempt in range(400):
        rng = make_rng(seed, "world", scan, attempt)
        two_floor = rng.uniform() < cfg["two_floor_prob"]
        footprint, rooms, stairs = _floor_plan(rng, two_floor)
        doors = _doors(rng, rooms)
        if doors is None:
            continue
        boxes = _Boxes()
        finishes = bool(cfg["room_finishes"])
        _build_slabs_and_stairs(boxes, rooms, stairs, finishes)
        _build_walls(rng, boxes, rooms, doors, footprint, finishes)
        objects, blocked = _furnish(rng, boxes, rooms, doors)
        sites = _viewpoint_sites(rng, rooms, doors, stairs, blocked)
        if not vmin <= len(sites) <= vmax:
            continue
        lo, hi, mat, cls, box_room = boxes.arrays()
        floor_z = np.array([s[2] for s in sites])
        pos = np.array([[s[0], s[1], s[2] + CAMERA_H + rng.uniform(-0.05, 0.05)] for s in sites])
        unobstructed, visible = _connectivity(pos, floor_z, lo, hi)
        g = nx.from_numpy_array(unobstructed.astype(int))
        if not nx.is_connected(g):
            continue
        vps = []
        for n, s in enumerate(sites):
            # random yaw per viewpoint plus about a degree of tilt, as in Matterport3D poses
            rot = geometry.tilt_rotation(np.radians(rng.uniform(0.2, 1.2)), rng.uniform(0, 2 * np.pi)) \
                @ geometry.level_skybox_rotation(rng.uniform(0, 2 * np.pi))
            vps.append(ViewpointSpec(_hex_id(seed, scan, n), pos[n], float(floor_z[n]), s[3], rot, s[4]))
        style = draw_style(make_rng(seed, "style", scan), family, finishes)
        return House(scan, stream, style, rooms, lo, hi, mat, cls, box_room, objects, vps,
                     unobstructed, visible, boxes.box_obj(), boxes.instances, floors=2 if two_floor else 1,
                     meta={"footprint": [round(float(v), 3) for v in footprint], "attempt": attempt})
    raise PanogenError(
        f"world: could not draw a valid house for scan {scan} with viewpoints in {cfg['viewpoints']}; "
        "widen world.viewpoints in the config"
    )
