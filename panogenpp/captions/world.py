"""Captions for the procedural world, written from its per-view metadata.

The world knows what every view shows (pixel fractions of object classes and of room types) and
the house style (material kinds and colours), so it can say what BLIP-2 would say of a real photo:
"a photo of a kitchen with a stove and a sink", "a photo of a blue sofa in a living room with
beige walls". Each caption is drawn from (seed, "captions", scan, viewpoint, view): the same
view always gets the same words, different views different ones.
"""

from __future__ import annotations

import colorsys
from pathlib import Path

from ..errors import PanogenError, rebuild_command
from ..seeding import rng as make_rng
from ..world.build import load_metadata, scan_paths
from ..world.styles import WET_ROOMS

STRUCTURE = {"wall", "floor", "ceiling", "light"}  # not "objects" when describing a scene
MIN_OBJECT = 0.005  # smallest pixel fraction worth naming
MIN_WALL, MIN_FLOOR = 0.15, 0.08
ROOM_NOUN = {"stairs": "staircase"}
OBJECT_NOUN = {"tv": "tv", "stairs": "staircase", "shelves": "shelf", "washing machine": "washing machine"}
OBJECT_COLOUR = {"sofa": "fabric", "armchair": "fabric2", "bed": "bedding"}
WOODEN = {"dining table", "coffee table", "desk", "wardrobe", "nightstand"}

TEMPLATES = (  # {p} prompt, {room}; {objs} objects, {mats} materials, {all} both in one list
    "{p} {room} with {objs}",
    "{p} {room} with {objs}",
    "{p} {objs} in {room}",
    "{p} {room} interior with {objs}",
    "{p} {room} with {all}",
    "{p} {objs} in {room} with {mats}",
)
EMPTY_TEMPLATES = (  # nothing but walls, floor and ceiling in view
    "{p} {room}",
    "{p} a corner of {room}",
    "{p} {room} with {mats}",
    "{p} an empty corner of {room} with {mats}",
)


def colour_name(rgb) -> str:
    """A plain colour word for an RGB triple in [0, 1]."""
    h, s, v = colorsys.rgb_to_hsv(*(float(c) for c in rgb))
    if v < 0.18:
        return "black"
    if s < 0.12:
        return "white" if v > 0.82 else "grey" if v > 0.4 else "dark grey"
    if 0.03 <= h < 0.17:  # orange-yellow band: wood tones and creams
        if v < 0.6:
            return "brown"
        if s < 0.45:
            return "beige"
        return "orange" if h < 0.11 else "yellow"
    if h < 0.03 or h >= 0.93:
        if v < 0.45:
            return "brown" if h < 0.03 else "dark red"
        return "pink" if s < 0.45 else "red"
    if h < 0.45:
        return "green"
    if h < 0.71:
        return "blue"
    if h < 0.83:
        return "purple"
    return "pink"


def article(phrase: str) -> str:
    return ("an " if phrase[0] in "aeiou" else "a ") + phrase


def join_words(words: list[str]) -> str:
    if len(words) <= 1:
        return "".join(words)
    return ", ".join(words[:-1]) + " and " + words[-1]


def view_room(view: dict) -> str:
    """The room a view shows: the viewpoint's own, unless it mostly sees another (a doorway)."""
    own = view["room"]
    rooms = view.get("rooms") or {}
    if not rooms:
        return own
    dominant = max(sorted(rooms), key=lambda t: rooms[t])
    mine = rooms.get(own, 0.0)
    return dominant if mine < 0.5 and rooms[dominant] > mine else own


def view_objects(view: dict) -> list[str]:
    """Non-structural object classes, most visible first (ties by name)."""
    objs = [(c, f) for c, f in view.get("objects", {}).items() if c not in STRUCTURE and f >= MIN_OBJECT]
    return [c for c, _ in sorted(objs, key=lambda cf: (-cf[1], cf[0]))]


def _wall_phrase(mat: dict) -> str:
    colour = colour_name(mat["rgb"])
    return {"wallpaper": f"{colour} wallpapered walls", "stone": "stone walls", "tile": "tiled walls",
            "wood": "wooden walls"}.get(mat["kind"], f"{colour} walls")


def _floor_phrase(mat: dict) -> str:
    colour = colour_name(mat["rgb"])
    return {"wood": "a wooden floor", "tile": f"a {colour} tiled floor", "stone": "a stone floor",
            "rug": "a carpeted floor", "fabric": f"a {colour} carpet"}.get(mat["kind"], f"a {colour} floor")


def _object_phrase(cls: str, materials: dict, rng) -> str:
    noun = OBJECT_NOUN.get(cls, cls)
    if rng.uniform() < 0.35:
        if cls in OBJECT_COLOUR and OBJECT_COLOUR[cls] in materials:
            noun = f"{colour_name(materials[OBJECT_COLOUR[cls]]['rgb'])} {noun}"
        elif cls in WOODEN:
            noun = f"wooden {noun}"
    return article(noun)


def world_caption(view: dict, style: dict, rng, prompt: str = "a photo of") -> str:
    """One caption for one view's metadata (see `_house_meta` in panogenpp.world.build)."""
    materials = style.get("materials", {})
    room_type = view_room(view)
    noun = ROOM_NOUN.get(room_type, room_type)
    room = article(noun)
    objects = [c for c in view_objects(view) if OBJECT_NOUN.get(c, c) != noun]  # no "a staircase with a staircase"
    fractions = view.get("objects", {})
    mats = []
    finish = style.get("finishes", {}).get(room_type)  # the house's room finishes (world.room_finishes)
    wall_mat = finish["wall"] if finish else "wall"
    floor_mat = finish["floor"] if finish else "floor_wet" if room_type in WET_ROOMS else "floor"
    if fractions.get("wall", 0.0) >= MIN_WALL and wall_mat in materials:
        mats.append(_wall_phrase(materials[wall_mat]))
    if fractions.get("floor", 0.0) >= MIN_FLOOR and floor_mat in materials:
        mats.append(_floor_phrase(materials[floor_mat]))
    if len(mats) == 2 and rng.uniform() < 0.5:
        mats = [mats[int(rng.integers(2))]]
    if objects:
        k = min(len(objects), int(rng.choice([1, 2, 3], p=[0.35, 0.4, 0.25])))
        phrases = [_object_phrase(c, materials, rng) for c in objects[:k]]
        choices = [t for t in TEMPLATES if mats or ("{mats}" not in t and "{all}" not in t)]
    else:
        phrases = []
        choices = [t for t in EMPTY_TEMPLATES if mats or "{mats}" not in t]
        if fractions.get("ceiling", 0.0) >= 0.3:
            choices.append("{p} the ceiling of {room}")
    template = choices[int(rng.integers(len(choices)))]
    text = template.format(p=prompt.strip(), room=room, objs=join_words(phrases), mats=join_words(mats),
                           all=join_words(phrases + mats))
    return " ".join(text.split())


class WorldCaptioner:
    """Captioner for the procedural world: reads `{data_dir}/v1/scans/{scan}/world_metadata.json`."""

    def __init__(self, data_dir: str | Path, seed: int, prompt: str = "a photo of", check_images: bool = True):
        if data_dir is None:
            raise PanogenError("captions: the world backend needs the world's data folder "
                               "(--data-dir, or data_dir in the config)")
        self.data_dir = Path(data_dir)
        self.seed = int(seed)
        self.prompt = prompt
        self.check_images = check_images
        self._meta: dict[str, tuple[Path, dict]] = {}

    def metadata(self, scan: str) -> tuple[Path, dict]:
        if scan not in self._meta:
            self._meta[scan] = (scan_paths(self.data_dir, scan)["metadata"],
                                load_metadata(self.data_dir, scan, keys=("style", "views")))
        return self._meta[scan]

    def prepare(self, scan: str) -> None:
        self.metadata(scan)

    def caption(self, items) -> list[str]:
        from . import load_image

        out = []
        for it in items:
            if self.check_images:  # the words come from metadata, but a broken view is still an error
                load_image(it.image_path)
            path, meta = self.metadata(it.scan)
            views = meta["views"].get(it.viewpoint)
            if views is None or not 0 <= it.view < len(views):
                raise PanogenError(f"{path}: no metadata for viewpoint {it.viewpoint} view {it.view}; "
                                   "the views folder and the world disagree: rebuild both: "
                                   f"{rebuild_command(path, Path(it.image_path).parents[1])}")
            rng = make_rng(self.seed, "captions", it.scan, it.viewpoint, it.view)
            out.append(world_caption(views[it.view], meta["style"], rng, self.prompt))
        return out


__all__ = ["WorldCaptioner", "world_caption", "colour_name", "view_room", "view_objects"]
