"""R2R-format episodes for the synthetic world, R4R made from them, CVDN's NDH items and REVERIE's.

Paths are shortest paths of 4-7 viewpoints and at least 5 m. Instructions come from templates
that name the rooms and objects along the path, the turns (from the headings), the stairs and
where to stop; each template slot has several wordings so the three instructions differ.

An NDH item (make_ndh) is a moment of a CVDN game: the navigator looks for an object in another
room; the goal is that room (every viewpoint of it is an end pano), not a viewpoint. Along the
shortest path from where the game began, each exchange is a question and the oracle's answer
naming the next stretch of it (two moves, in the instructions' words); the item starts where the
last answer's stretch starts, so the dialog says where to go next but not where the room ends.

A REVERIE item (make_reverie) is an R2R-like path that ends where a target object instance is
boxed (BBoxes.json: within 3 m and in sight), with three high-level commands that name the
target's room (and its floor, when that differs from the start's), the object and the nearest
other object of its room as a landmark, never the route.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from ..mp3d import NDH_TRAINING, ScanGraph

MIN_NODES, MAX_NODES, MIN_DIST = 4, 7, 5.0
NEAR_OBJECT = 2.2  # metres: objects this close to a viewpoint are "by" it
R4R_THRESHOLD = 3.0

ARTICLE_FREE = {"stairs"}


def candidate_pairs(graph: ScanGraph) -> list[tuple[str, str]]:
    """All (start, goal) whose shortest path has 4-7 nodes and is at least 5 m long."""
    out = []
    for s in graph.nodes:
        for g in graph.nodes:
            if s != g and graph.distance(s, g) >= MIN_DIST and MIN_NODES <= len(graph.path(s, g)) <= MAX_NODES:
                out.append((s, g))
    return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _turn(rel: float) -> str | None:
    deg = math.degrees(rel)
    if abs(deg) < 35:
        return None
    if abs(deg) > 145:
        return "around"
    return "right" if deg > 0 else "left"


def _the(name: str) -> str:
    return name if name in ARTICLE_FREE else f"the {name}"


class Describer:
    """Turns a path through a house into instructions."""

    def __init__(self, house_meta: dict):
        self.rooms = {r["index"]: r["type"] for r in house_meta["rooms"]}
        self.vp = {v["image_id"]: v for v in house_meta["viewpoints"]}
        self.objects = house_meta["objects"]

    def room(self, vp: str) -> str:
        return self.rooms[self.vp[vp]["room"]]

    def near_objects(self, vp: str) -> list[str]:
        v = self.vp[vp]
        p = np.array(v["position"][:2])
        found = []
        for o in self.objects:
            if o["room"] == v["room"] and np.hypot(*(np.array(o["centre"][:2]) - p)) <= NEAR_OBJECT:
                if o["class"] not in found:
                    found.append(o["class"])
        return found

    def instruction(self, path: list[str], heading: float, rng: np.random.Generator) -> str:
        pos = {p: np.array(self.vp[p]["position"]) for p in path}
        phrases = []
        cur = heading
        prev_room = self.room(path[0])
        phrases.append(str(rng.choice([
            f"You are in {_the(prev_room)}.", f"Start in {_the(prev_room)}.", "", "",
        ])))
        for k in range(len(path) - 1):
            a, b = pos[path[k]], pos[path[k + 1]]
            d = b - a
            move = math.atan2(d[0], d[1])
            turn = _turn(_wrap(move - cur))
            cur = move
            room_b = self.room(path[k + 1])
            bits = []
            if turn == "around":
                bits.append(str(rng.choice(["turn around", "turn around", "face the other way"])))
            elif turn:
                bits.append(str(rng.choice([f"turn {turn}", f"go {turn}", f"make a {turn}", f"bear {turn}"])))
            if d[2] > 1.0:
                bits.append(str(rng.choice(["go up the stairs", "walk up the stairs", "climb the stairs"])))
            elif d[2] < -1.0:
                bits.append(str(rng.choice(["go down the stairs", "walk down the stairs", "head down the stairs"])))
            elif room_b != prev_room and room_b != "stairs":
                bits.append(str(rng.choice([f"enter {_the(room_b)}", f"walk into {_the(room_b)}",
                                            f"go through the doorway into {_the(room_b)}",
                                            f"head into {_the(room_b)}"])))
            elif k == 0 or rng.uniform() < 0.5:
                objs = self.near_objects(path[k + 1])
                if objs and rng.uniform() < 0.8:
                    bits.append(str(rng.choice([f"walk past the {objs[0]}", f"go past the {objs[0]}",
                                                f"continue by the {objs[0]}"])))
                else:
                    bits.append(str(rng.choice(["walk forward", "go straight", "keep going",
                                                f"walk through {_the(room_b)}"])))
            prev_room = room_b
            if bits:
                phrases.append(" and ".join(bits))
        goal = path[-1]
        objs = self.near_objects(goal)
        room_g = self.room(goal)
        if objs:
            o = objs[int(rng.integers(len(objs)))]
            phrases.append(str(rng.choice([f"stop next to the {o}", f"wait by the {o} in {_the(room_g)}",
                                           f"stop in front of the {o}", f"stop near the {o}"])))
        else:
            phrases.append(str(rng.choice([f"stop in {_the(room_g)}", f"wait inside {_the(room_g)}",
                                           f"stop once you are in {_the(room_g)}"])))
        return _join(phrases, rng)


def _join(phrases: list[str], rng: np.random.Generator) -> str:
    lead, steps = phrases[0], [p for p in phrases[1:] if p]
    out, sentence = [], []
    for i, p in enumerate(steps):
        sentence.append(p)
        if len(sentence) == 2 or i == len(steps) - 1 or rng.uniform() < 0.35:
            glue = str(rng.choice([", then ", " and then ", ", "]))
            text = glue.join(sentence)
            out.append(text[0].upper() + text[1:] + ".")
            sentence = []
    return " ".join(([lead] if lead else []) + out)


def make_r2r(graph: ScanGraph, house_meta: dict, n_paths: int, rng: np.random.Generator,
             exclude: set[tuple[str, str]] = frozenset()) -> list[dict]:
    """R2R items (path_id left to the caller) for n_paths distinct (start, goal) pairs."""
    pairs = [p for p in candidate_pairs(graph) if p not in exclude]
    order = rng.permutation(len(pairs))[:n_paths]
    describer = Describer(house_meta)
    items = []
    for i in order:
        s, g = pairs[i]
        path = graph.path(s, g)
        heading = float(rng.uniform(0, 2 * math.pi))
        instructions = []
        for _ in range(50):  # three different wordings
            text = describer.instruction(path, heading, rng)
            if text not in instructions:
                instructions.append(text)
            if len(instructions) == 3:
                break
        while len(instructions) < 3:
            instructions.append(instructions[-1])
        items.append({"distance": round(graph.distance(s, g), 6), "scan": graph.scan, "path_id": -1,
                      "path": path, "heading": round(heading, 6), "instructions": instructions})
    return items


def make_r4r(items: list[dict], graphs: dict[str, ScanGraph], threshold: float = R4R_THRESHOLD) -> list[dict]:
    """Join R2R paths like google-research's R4R generator: the first path's end within
    `threshold` metres (graph distance) of the second's start, joined by the shortest path,
    with every pairing of their instructions (joined with a space)."""
    out = []
    by_scan: dict[str, list[dict]] = {}
    for it in items:
        by_scan.setdefault(it["scan"], []).append(it)
    for scan in sorted(by_scan):
        g = graphs[scan]
        for first in by_scan[scan]:
            for second in by_scan[scan]:
                gap = g.distance(first["path"][-1], second["path"][0])
                if gap > threshold:
                    continue
                link = g.path(first["path"][-1], second["path"][0])
                path = first["path"][:-1] + link + second["path"][1:]
                out.append({
                    "distance": round(first["distance"] + gap + second["distance"], 6),
                    "scan": scan,
                    "path_id": len(out),
                    "path": path,
                    "heading": first["heading"],
                    "instructions": [f"{x} {y}" for x in first["instructions"] for y in second["instructions"]],
                    "shortest_path_distance": round(g.distance(path[0], path[-1]), 6),
                    "shortest_path": g.path(path[0], path[-1]),
                    "first_path_id": first["path_id"],
                    "second_path_id": second["path_id"],
                })
    return out


NDH_STRETCH = 2  # moves an oracle's answer covers
FIRST_QUESTIONS = ("Where should I go to find the {t}?", "Which way to the {t}?", "I need the {t}. Where do I go?")
NEXT_QUESTIONS = ("Where now?", "Which way next?", "Should I keep going?", "Where to from here?")


NDH_PLANNER_STEPS = 5  # CVDN's planner shows the oracle the next 5 steps of the shortest path (its data README)


def make_ndh(graph: ScanGraph, house_meta: dict, n_items: int, rng: np.random.Generator) -> list[dict]:
    """CVDN/NDH items in NDH's layout (inst_idx and game_idx left to the caller) for up to n_items
    games: a target object of a room, a game start at least 5 m from that room, the dialog so far
    (each turn's nav_idx its index in nav_history). The navigator follows the answers along a
    shortest path into the room; the item is the game's last question, so `player_path` (the moves
    after the latest answer) goes from its start on into the room. `nav_history` is the way from
    the game's start to the item's, `planner_path` the next NDH_PLANNER_STEPS steps the oracle saw."""
    describer = Describer(house_meta)
    room_of = {vp: describer.vp[vp]["room"] for vp in graph.nodes}
    targets = sorted({(o["room"], o["class"]) for o in describer.objects
                      if any(r == o["room"] for r in room_of.values())})
    items: list[dict] = []
    for _ in range(50 * n_items):
        if len(items) == n_items or not targets:
            break
        room, target = targets[int(rng.integers(len(targets)))]
        ends = [vp for vp in graph.nodes if room_of[vp] == room]
        starts = [vp for vp in graph.nodes if room_of[vp] != room
                  and MIN_DIST <= min(graph.distance(vp, e) for e in ends) < math.inf]
        if not starts:
            continue
        first = starts[int(rng.integers(len(starts)))]
        full = graph.path(first, min(ends, key=lambda e: graph.distance(first, e)))
        cuts = list(range(0, len(full) - 1, NDH_STRETCH))  # where each answer's stretch begins
        k = int(rng.integers(len(cuts)))  # exchanges so far: the item starts at the last one's stretch
        heading, dialog = float(rng.uniform(0, 2 * math.pi)), []
        for i in range(k + 1):
            stretch = full[cuts[i]:cuts[i] + NDH_STRETCH + 1]
            if i:  # facing the way the last move went
                d = graph.positions[full[cuts[i]]] - graph.positions[full[cuts[i] - 1]]
                heading = math.atan2(d[0], d[1]) % (2 * math.pi)
            question = str(rng.choice(FIRST_QUESTIONS if i == 0 else NEXT_QUESTIONS)).format(t=target)
            dialog += [{"nav_idx": cuts[i], "role": "navigator", "message": question},
                       {"nav_idx": cuts[i], "role": "oracle", "message": describer.instruction(stretch, heading, rng)}]
        here = cuts[k]
        items.append({"inst_idx": -1, "scan": graph.scan, "game_idx": -1, "target": target,
                      "start_pano": {"heading": round(heading, 6), "elevation": 0.0, "pano": full[here]},
                      "nav_camera": [], "dialog_history": dialog, "nav_history": full[:here + 1], "end_panos": ends,
                      "planner_path": full[here:here + NDH_PLANNER_STEPS + 1], "player_path": full[here:]})
    return items


def ndh_test_item(item: dict) -> dict:
    """An NDH item as the test split releases it: without the training-time fields."""
    return {key: value for key, value in item.items() if key not in NDH_TRAINING}


def reverie_test_item(item: dict) -> dict:
    """A REVERIE item as its test split holds it (DUET's reverie/data_utils.py reads `id` there):
    the start of the path, no target object, path_id or distance."""
    return {"id": item["id"], "scan": item["scan"], "path": item["path"][:1], "heading": item["heading"],
            "instructions": item["instructions"]}


# What one does with an object of each class, loosely; other classes are found.
_VERBS = {
    ("bed",): ("make", "tidy"), ("sofa", "armchair", "chair", "bench"): ("sit on", "clean"),
    ("lamp", "tv", "computer"): ("turn on", "switch off"), ("stove",): ("turn off", "clean"),
    ("refrigerator", "wardrobe", "cabinet"): ("open", "clean"),
    ("nightstand", "bookshelf", "shelves"): ("dust", "tidy"),
    ("sink", "toilet", "bathtub", "mirror", "counter"): ("clean", "wipe"),
    ("coffee table", "dining table", "desk"): ("wipe", "clear"), ("plant",): ("water",), ("picture",): ("straighten",),
    ("rug",): ("vacuum",), ("washing machine", "dryer"): ("empty", "turn on"),
}
VERBS = {c: v for classes, v in _VERBS.items() for c in classes}
BESIDE = ("beside", "next to", "near", "by")
UP, DOWN = ("upstairs", "on the floor above"), ("downstairs", "on the floor below")
COMMANDS = ("Go to {room} and {act}.", "{act} in {room}.", "In {room}, {act}.", "Head into {room} and {act} there.",
            "Please {act}; it is in {room}.", "Find {room} and {act}.")


def _centre(o: dict) -> np.ndarray:
    return (np.array(o["lo"]) + np.array(o["hi"])) / 2


def reverie_instruction(target: str, landmark: str | None, room: str, floors_up: int, rng: np.random.Generator) -> str:
    """One command: the target's class, its room, the landmark beside it, up- or downstairs."""
    act = f"{rng.choice(VERBS.get(target, ('find',)))} the {target}"
    if landmark:
        act += f" {rng.choice(BESIDE)} the {landmark}"
    where = _the(room) + (f" {rng.choice(UP if floors_up > 0 else DOWN)}" if floors_up else "")
    text = str(rng.choice(COMMANDS)).format(room=where, act=act)
    return text[0].upper() + text[1:]


def make_reverie(graph: ScanGraph, house_meta: dict, n_items: int, rng: np.random.Generator,
                 exclude: set[tuple[str, str]] = frozenset()) -> list[dict]:
    """REVERIE items (path_id and id left to the caller) for up to n_items distinct (start, goal)
    pairs: a shortest path as R2R's (candidate_pairs) to a goal from which the target instance
    (objId) is boxed. Targets whose class is alone in their room come first (their command is
    unambiguous), then goals inside the target's room; the order is random otherwise."""
    objs, rooms = house_meta["instances"], house_meta["rooms"]
    room_of = {v["image_id"]: v["room"] for v in house_meta["viewpoints"]}
    count = Counter((o["room"], o["class"]) for o in objs)
    triples = [(s, g, objs[int(o)]) for s, g in candidate_pairs(graph) if (s, g) not in exclude
               for o in house_meta["bboxes"][g]]

    def rank(k):
        _, g, o = triples[k]
        return count[o["room"], o["class"]] > 1, room_of[g] != o["room"]

    items, used = [], set()
    for k in sorted(rng.permutation(len(triples)), key=rank):  # stable: random within each rank
        s, g, obj = triples[k]
        if len(items) == n_items:
            break
        if (s, g) in used:
            continue
        used.add((s, g))
        others = [o for o in objs if o["room"] == obj["room"] and o["class"] != obj["class"]]
        landmark = min(others, key=lambda o: np.linalg.norm(_centre(o) - _centre(obj)), default=None)
        room = rooms[obj["room"]]
        heading = float(rng.uniform(0, 2 * math.pi))
        instructions = []
        for _ in range(50):  # three different wordings
            text = reverie_instruction(obj["class"], landmark["class"] if landmark else None, room["type"],
                                       room["floor"] - rooms[room_of[s]]["floor"], rng)
            if text not in instructions:
                instructions.append(text)
            if len(instructions) == 3:
                break
        items.append({"distance": round(graph.distance(s, g), 6), "scan": graph.scan, "path_id": -1,
                      "objId": obj["id"], "path": graph.path(s, g), "heading": round(heading, 6),
                      "instructions": instructions, "id": ""})
    return items
