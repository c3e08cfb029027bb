"""Matterport3D connectivity graphs, scan lists and R2R-family annotations.

Formats follow docs/FORMATS.md exactly, so files written here plug into the upstream
tools (Matterport3DSimulator, DUET, PanoGen) and the real data loads unchanged.  Every reader
validates strictly and raises a one-line `PanogenError` naming the file, the entry and the field,
because a bad entry would otherwise surface much later as a wrong distance or a KeyError.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import sys
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np

from panogenpp.errors import PanogenError, check_id, read_json
from panogenpp.geometry import N_VIEWS
from panogenpp.io import atomic_path, write_json, write_text

CONNECTIVITY_FIX = "fix or regenerate the file"
# Matterport3D's poses are written to about 6 digits: their rotations are orthonormal to about 1e-5.
ROTATION_TOLERANCE = 1e-3
R2R_FIX = "fix the annotation file"


# --------------------------------------------------------------------------- validation helpers


def describe_value(value: object) -> str:
    """A short, single-line description of a bad value (never a full repr of a big list)."""
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return f"string {value[:40]!r}"
    if value is None or isinstance(value, (bool, int, float)):
        return repr(value)
    return type(value).__name__


def is_number(value: object) -> bool:
    # bool is a subclass of int, but `true` as a coordinate is a corrupt file, not 1.0.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return isinstance(value, int) or math.isfinite(value)


def _read_list(path: Path, what: str, fix: str) -> list:
    data = read_json(path, fix)
    if not isinstance(data, list):
        raise PanogenError(
            f"{path}: top level must be a JSON list of {what} (got {type(data).__name__}); {fix}"
        )
    return data


def _field(entry: dict, name: str, where: str, fix: str):
    if name not in entry:
        raise PanogenError(f"{where}: missing field '{name}'; {fix}")
    return entry[name]


def _bad(where: str, name: str, expected: str, value: object, fix: str) -> PanogenError:
    return PanogenError(f"{where}: field '{name}' must be {expected} (got {describe_value(value)}); {fix}")


# --------------------------------------------------------------------------- connectivity


@dataclass(frozen=True)
class Viewpoint:
    """One entry of `{scan}_connectivity.json`; `visible`/`unobstructed` are indexed like the file."""

    image_id: str
    pose: tuple[float, ...]
    included: bool
    visible: tuple[bool, ...]
    unobstructed: tuple[bool, ...]
    height: float

    @property
    def position(self) -> np.ndarray:
        """Translation of the row-major 4x4 pose (world metres, z up)."""
        return np.array([self.pose[3], self.pose[7], self.pose[11]], dtype=float)

    @property
    def rotation(self) -> np.ndarray:
        """Upper 3x3 of the pose: maps the skybox frame to the world."""
        return np.array(self.pose, dtype=float).reshape(4, 4)[:3, :3]


def _bool_list(entry: dict, name: str, count: int, where: str) -> tuple[bool, ...]:
    value = _field(entry, name, where, CONNECTIVITY_FIX)
    expected = f"a list of {count} booleans (one per entry)"
    if not isinstance(value, list) or len(value) != count:
        raise _bad(where, name, expected, value, CONNECTIVITY_FIX)
    for k, flag in enumerate(value):
        if not isinstance(flag, bool):
            raise _bad(where, f"{name}[{k}]", "true or false", flag, CONNECTIVITY_FIX)
    return tuple(value)


def _parse_viewpoint(entry: object, where: str, count: int) -> Viewpoint:
    if not isinstance(entry, dict):
        raise PanogenError(
            f"{where}: must be a JSON object (got {describe_value(entry)}); {CONNECTIVITY_FIX}"
        )
    image_id = check_id(
        _field(entry, "image_id", where, CONNECTIVITY_FIX), "viewpoint id", f"{where}: field 'image_id'"
    )
    pose = _field(entry, "pose", where, CONNECTIVITY_FIX)
    if not isinstance(pose, list) or len(pose) != 16:
        raise _bad(where, "pose", "a list of 16 numbers", pose, CONNECTIVITY_FIX)
    for k, x in enumerate(pose):
        if not is_number(x):
            raise _bad(where, f"pose[{k}]", "a finite number", x, CONNECTIVITY_FIX)
    included = _field(entry, "included", where, CONNECTIVITY_FIX)
    if not isinstance(included, bool):
        raise _bad(where, "included", "true or false", included, CONNECTIVITY_FIX)
    if included:  # the views of included viewpoints are sliced through the pose's rotation
        _check_rotation(pose, f"{where} (viewpoint {image_id})")
    height = _field(entry, "height", where, CONNECTIVITY_FIX)
    if not is_number(height):
        raise _bad(where, "height", "a number", height, CONNECTIVITY_FIX)
    return Viewpoint(
        image_id=image_id,
        pose=tuple(float(x) for x in pose),
        included=included,
        visible=_bool_list(entry, "visible", count, where),
        unobstructed=_bool_list(entry, "unobstructed", count, where),
        height=float(height),
    )


def _check_rotation(pose: list, where: str) -> None:
    """The pose's upper 3x3 is a rotation: a sheared or scaled one would distort the views, a
    reflection mirror them, and a zero one leaves no direction to look up."""
    r = np.array(pose, dtype=float).reshape(4, 4)[:3, :3]
    error = float(np.abs(r.T @ r - np.eye(3)).max())
    if error > ROTATION_TOLERANCE or np.linalg.det(r) < 0:
        what = "a reflection" if error <= ROTATION_TOLERANCE else f"not orthonormal (|R^T R - I| = {error:.3g})"
        raise PanogenError(f"{where}: field 'pose': its rotation (the upper 3x3) is {what}, so the viewpoint's "
                           f"views would be distorted; {CONNECTIVITY_FIX}")


def load_connectivity(path: str | Path) -> list[Viewpoint]:
    """Read and validate a Matterport3D `{scan}_connectivity.json`; extra keys are ignored."""
    path = Path(path)
    entries = _read_list(path, "viewpoints", CONNECTIVITY_FIX)
    viewpoints: list[Viewpoint] = []
    first_index: dict[str, int] = {}
    for i, entry in enumerate(entries):
        where = f"{path}: entry {i}"
        vp = _parse_viewpoint(entry, where, len(entries))
        if vp.image_id in first_index:
            raise PanogenError(
                f"{where}: field 'image_id' {vp.image_id!r} duplicates entry "
                f"{first_index[vp.image_id]}; {CONNECTIVITY_FIX}"
            )
        if vp.unobstructed[i]:  # Matterport3D's own files never flag a viewpoint as its own neighbour
            raise PanogenError(f"{where}: field 'unobstructed'[{i}] is true at the entry's own index (viewpoint "
                               f"{vp.image_id} would be its own neighbour); {CONNECTIVITY_FIX}")
        first_index[vp.image_id] = i
        viewpoints.append(vp)
    if not any(vp.included for vp in viewpoints):
        raise PanogenError(f"{path}: no included viewpoint ({len(viewpoints)} entries, none with 'included' true), "
                           f"so the scan has nothing to navigate or view; {CONNECTIVITY_FIX}")
    return viewpoints


def write_connectivity(path: str | Path, viewpoints: Iterable[Viewpoint]) -> None:
    """Write exactly the upstream format, keys in a fixed order, so the bytes are reproducible."""
    entries = [
        {
            "image_id": vp.image_id,
            "pose": [float(x) for x in vp.pose],
            "included": bool(vp.included),
            "visible": [bool(x) for x in vp.visible],
            "unobstructed": [bool(x) for x in vp.unobstructed],
            "height": float(vp.height),
        }
        for vp in viewpoints
    ]
    write_json(path, entries)


# --------------------------------------------------------------------------- scans.txt


def load_scans(path: str | Path) -> list[str]:
    """Read `scans.txt`: one scan id per line, blank lines ignored."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise PanogenError(f"{path}: file not found; list one scan id per line") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = str(exc).replace("\n", " ")
        raise PanogenError(f"{path}: cannot be read ({reason}); list one scan id per line") from None
    scans: list[str] = []
    seen: dict[str, int] = {}
    for number, line in enumerate(lines, start=1):
        scan = line.strip()
        if not scan:
            continue
        check_id(scan, "scan id", f"{path}: line {number}")
        if scan in seen:
            raise PanogenError(
                f"{path}: line {number}: scan id {scan!r} repeats line {seen[scan]}; "
                "remove the duplicate"
            )
        seen[scan] = number
        scans.append(scan)
    return scans


def write_scans(path: str | Path, scans: Iterable[str]) -> None:
    scans = [check_id(scan, "scan id", path) for scan in scans]
    write_text(path, "".join(f"{scan}\n" for scan in scans))


# --------------------------------------------------------------------------- navigation graph


class ScanGraph:
    """The navigation graph of one scan: included viewpoints, unobstructed edges, metric weights.

    All-pairs shortest paths are computed on first use and kept, because metrics ask for
    thousands of distances per scan.
    """

    def __init__(self, viewpoints: Sequence[Viewpoint], scan: str):
        self.scan = scan
        count = len(viewpoints)
        for vp in viewpoints:
            if len(vp.unobstructed) != count:
                raise PanogenError(
                    f"scan {scan}: viewpoint {vp.image_id} has {len(vp.unobstructed)} "
                    f"unobstructed flags for {count} viewpoints; fix or regenerate its connectivity"
                )
        self.viewpoints: dict[str, Viewpoint] = {vp.image_id: vp for vp in viewpoints if vp.included}
        self.nodes: list[str] = list(self.viewpoints)
        self.positions: dict[str, np.ndarray] = {
            vid: vp.position for vid, vp in self.viewpoints.items()
        }
        self.graph = nx.Graph()
        self.graph.add_nodes_from(self.nodes)
        # Undirected: the flag in either direction makes the edge, as in the simulator's graph.
        for vp in viewpoints:
            if not vp.included:
                continue
            for j, flag in enumerate(vp.unobstructed):
                other = viewpoints[j]
                if flag and other.included and other.image_id != vp.image_id:
                    weight = float(np.linalg.norm(vp.position - other.position))
                    self.graph.add_edge(vp.image_id, other.image_id, weight=weight)
        self._order = {vid: k for k, vid in enumerate(self.nodes)}
        self._distances: dict[str, dict[str, float]] | None = None
        self._paths: dict[str, dict[str, list[str]]] | None = None

    def _check_node(self, node: str) -> None:
        if node not in self.viewpoints:
            raise PanogenError(
                f"scan {self.scan}: viewpoint {node!r} is not an included node of the "
                "navigation graph; check the annotation against the connectivity file"
            )

    def _all_pairs(self) -> tuple[dict, dict]:
        if self._distances is None:
            distances, paths = {}, {}
            for source, (dist, path) in nx.all_pairs_dijkstra(self.graph, weight="weight"):
                distances[source] = dist
                paths[source] = path
            self._distances, self._paths = distances, paths
        return self._distances, self._paths

    def distance(self, u: str, v: str) -> float:
        """Shortest-path distance in metres; math.inf between components."""
        self._check_node(u)
        self._check_node(v)
        return float(self._all_pairs()[0][u].get(v, math.inf))

    def path(self, u: str, v: str) -> list[str]:
        """Shortest path from u to v, both ends included."""
        self._check_node(u)
        self._check_node(v)
        path = self._all_pairs()[1][u].get(v)
        if path is None:
            raise PanogenError(
                f"scan {self.scan}: no path from {u!r} to {v!r} (different components of the "
                "navigation graph); check the connectivity file"
            )
        return list(path)

    def neighbours(self, u: str) -> list[str]:
        """Adjacent viewpoints, in file order so callers see a deterministic list."""
        self._check_node(u)
        return sorted(self.graph.neighbors(u), key=self._order.__getitem__)

    def is_connected(self) -> bool:
        return self.graph.number_of_nodes() > 0 and nx.is_connected(self.graph)

    def path_length(self, path: Sequence[str]) -> float:
        """Summed edge lengths; a non-adjacent step counts as its shortest-path distance."""
        total = 0.0
        for a, b in zip(path, path[1:]):
            if self.graph.has_edge(a, b):
                total += self.graph[a][b]["weight"]
            else:
                total += self.distance(a, b)
        return total


@functools.lru_cache(maxsize=128)
def _cached_graph(resolved: str, mtime_ns: int, size: int, scan: str) -> ScanGraph:
    # mtime_ns and size are only part of the key, so a rewritten file gets a fresh entry.
    return ScanGraph(load_connectivity(resolved), scan=scan)


def load_graph(connectivity_dir: str | Path, scan: str) -> ScanGraph:
    """The navigation graph of `scan`, cached in-process until its file changes."""
    check_id(scan, "scan id", connectivity_dir)
    path = Path(connectivity_dir) / f"{scan}_connectivity.json"
    try:
        stat = path.stat()
    except FileNotFoundError:
        raise PanogenError(
            f"{path}: file not found; check the connectivity directory and the scan id"
        ) from None
    except OSError as exc:
        raise PanogenError(f"{path}: cannot be read ({exc}); check its permissions") from None
    return _cached_graph(str(path.resolve()), stat.st_mtime_ns, stat.st_size, scan)


# --------------------------------------------------------------------------- R2R annotations


def _check_r2r_item(item: object, where: str, scans: Collection[str] | None, test: bool = False) -> dict:
    if not isinstance(item, dict):
        raise PanogenError(f"{where}: must be a JSON object (got {describe_value(item)}); {R2R_FIX}")
    # test: REVERIE's test split, items keyed by `id` (DUET's reverie/data_utils.py makes it the
    # path id), without the target (objId), path_id or distance; `path` holds the start
    for name in ("heading",) if test else ("distance", "heading"):
        value = _field(item, name, where, R2R_FIX)
        if not is_number(value):
            raise _bad(where, name, "a number", value, R2R_FIX)
    if not test and item["distance"] < 0:
        raise _bad(where, "distance", "a length in metres (not negative)", item["distance"], R2R_FIX)
    scan = check_id(_field(item, "scan", where, R2R_FIX), "scan id", f"{where}: field 'scan'")
    if scans is not None and scan not in scans:
        raise PanogenError(
            f"{where}: field 'scan' {scan!r} is not in scans.txt; "
            "add the scan or drop the item"
        )
    key = "id" if test else "path_id"
    path_id = _field(item, key, where, R2R_FIX)
    if isinstance(path_id, bool) or not isinstance(path_id, (str, int) if test else int) or path_id == "":
        raise _bad(where, key, "a string or integer id" if test else "an integer", path_id, R2R_FIX)
    path = _field(item, "path", where, R2R_FIX)
    if not isinstance(path, list) or not path:
        raise _bad(where, "path", "a non-empty list of viewpoint ids", path, R2R_FIX)
    for k, viewpoint in enumerate(path):
        check_id(viewpoint, "viewpoint id", f"{where}: field 'path'[{k}]")
    if "objId" in item and (isinstance(item["objId"], bool) or not isinstance(item["objId"], (int, str))):
        raise _bad(where, "objId", "an object id (integer)", item["objId"], R2R_FIX)  # REVERIE's target
    ends = item.get("end_panos")
    if ends is not None:  # a CVDN-style end region on an R2R-layout item
        if not isinstance(ends, list) or not ends:
            raise _bad(where, "end_panos", "a non-empty list of viewpoint ids", ends, R2R_FIX)
        for k, viewpoint in enumerate(ends):
            check_id(viewpoint, "viewpoint id", f"{where}: field 'end_panos'[{k}]")
    instructions = _field(item, "instructions", where, R2R_FIX)
    if not isinstance(instructions, list) or not instructions:
        raise _bad(where, "instructions", "a non-empty list of strings", instructions, R2R_FIX)
    for k, text in enumerate(instructions):
        if not isinstance(text, str) or not text.strip():  # a blank one trains and scores on no text
            raise _bad(where, f"instructions[{k}]", "a non-blank string", text, R2R_FIX)
    return item


def _check_unique(path: Path, items: Sequence[dict], keys: tuple[str, ...]) -> None:
    """The items' ids (`keys` together) are unique in the file: the episodes' instr_ids are made from them."""
    seen: dict[tuple, int] = {}
    for i, item in enumerate(items):
        key = tuple(item.get(k) for k in keys)
        if key in seen:
            fields = ("field " if len(keys) == 1 else "fields ") + ", ".join(repr(k) for k in keys)
            raise PanogenError(f"{path}: item {i}: {fields} {', '.join(map(str, key))} "
                               f"{'repeats' if len(keys) == 1 else 'repeat'} item {seen[key]}, so their instr_ids "
                               f"would clash; {R2R_FIX}")
        seen[key] = i


def load_r2r(path: str | Path, scans: Collection[str] | None = None) -> list[dict]:
    """Read and validate an R2R-family file (REVERIE's test split too); extra keys (R4R, CVDN) are kept."""
    path = Path(path)
    items = _read_list(path, "annotation items", R2R_FIX)
    test = bool(items) and is_reverie_test(items[0])  # a file holds one layout: its first item's
    items = [_check_r2r_item(item, f"{path}: item {i}", scans, test) for i, item in enumerate(items)]
    # REVERIE's items share a path_id where one path ends at several targets
    _check_unique(path, items, ("id",) if test else ("path_id", "objId") if is_reverie(items) else ("path_id",))
    return items


NDH_ROLES = ("navigator", "oracle")
# CVDN's tasks/NDH/data/README.md: fields every NDH item has, and those only its training-time
# splits have (the test split hides them). Paths are viewpoint lists from the item's start_pano:
# planner_path the planner's next steps toward the end region (at most 5) that the oracle saw,
# player_path the navigator's moves after the latest answer; nav_history the navigator's path
# before the latest question (it ends at the start).
# (nav_camera, always there too, is not read.)
NDH_ALWAYS = ("inst_idx", "scan", "target", "start_pano", "dialog_history", "nav_history")
NDH_TRAINING = ("game_idx", "end_panos", "planner_path", "player_path")
NDH_PATHS = ("planner_path", "player_path")


def ndh_split(path: str | Path) -> str:
    """The split an NDH file holds, from its name: NDH_{split}.json, or CVDN's own {split}.json."""
    name = Path(path).name
    return name.removeprefix("NDH_").removesuffix(".json")


def _viewpoint_list(item: dict, name: str, where: str) -> list:
    nodes = item[name]
    if not isinstance(nodes, list) or not nodes:
        raise _bad(where, name, "a non-empty list of viewpoint ids", nodes, R2R_FIX)
    for k, viewpoint in enumerate(nodes):
        check_id(viewpoint, "viewpoint id", f"{where}: field '{name}'[{k}]")
    return nodes


def _check_ndh_item(item: object, where: str, scans: Collection[str] | None, test: bool) -> dict:
    """One NDH item as CVDN releases it (NDH_ALWAYS; NDH_TRAINING unless `test`, the split that
    hides them); PanoGen's pre-encoded `nav_steps` (the game's whole navigator path) and `nav_idx`
    (where this item starts in it) are read where they are present."""
    if not isinstance(item, dict):
        raise PanogenError(f"{where}: must be a JSON object (got {describe_value(item)}); {R2R_FIX}")
    for name in NDH_ALWAYS + (() if test else NDH_TRAINING):
        if name not in item:
            why = "" if name in NDH_ALWAYS else " (only NDH_test.json items may lack it)"
            raise PanogenError(f"{where}: missing field '{name}'{why}; {R2R_FIX}")
    for name in ("inst_idx", "game_idx"):
        if name in item and (isinstance(item[name], bool) or not isinstance(item[name], int)):
            raise _bad(where, name, "an integer", item[name], R2R_FIX)
    scan = check_id(item["scan"], "scan id", f"{where}: field 'scan'")
    if scans is not None and scan not in scans:
        raise PanogenError(f"{where}: field 'scan' {scan!r} is not in scans.txt; add the scan or drop the item")
    start = item["start_pano"]
    if not isinstance(start, dict):
        raise _bad(where, "start_pano", "an object {pano, heading, elevation}", start, R2R_FIX)
    check_id(_field(start, "pano", f"{where}: field 'start_pano'", R2R_FIX), "viewpoint id",
             f"{where}: field 'start_pano'.pano")
    for name in ("heading", "elevation"):
        if not is_number(_field(start, name, f"{where}: field 'start_pano'", R2R_FIX)):
            raise PanogenError(f"{where}: field 'start_pano'.{name} must be a number"
                               f" (got {describe_value(start[name])}); "
                               f"{R2R_FIX}")
    history = item["nav_history"]
    if not isinstance(history, list):
        raise _bad(where, "nav_history", "a list of viewpoint ids", history, R2R_FIX)
    for k, viewpoint in enumerate(history):
        check_id(viewpoint, "viewpoint id", f"{where}: field 'nav_history'[{k}]")
    for name in ("end_panos", *NDH_PATHS, "nav_steps"):
        if name in item:
            _viewpoint_list(item, name, where)
    # start_pano is where the latest question was asked: the history ends there, the paths begin there
    for name, k in (("nav_history", -1), *((n, 0) for n in NDH_PATHS)):
        if item.get(name) and item[name][k] != start["pano"]:
            side = "ends" if k else "starts"
            raise PanogenError(f"{where}: field '{name}' {side} at {item[name][k]!r}, not at start_pano "
                               f"{start['pano']!r}; {R2R_FIX}")
    if "nav_steps" in item:
        idx = _field(item, "nav_idx", where, R2R_FIX)
        if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < len(item["nav_steps"]) \
                or item["nav_steps"][idx] != start["pano"]:
            raise _bad(where, "nav_idx", "the index of start_pano in nav_steps", idx, R2R_FIX)
    if not isinstance(item["target"], str) or not item["target"].strip():
        raise _bad(where, "target", "a non-blank string (the object named at the start)", item["target"], R2R_FIX)
    dialog = item["dialog_history"]
    if not isinstance(dialog, list):
        raise _bad(where, "dialog_history", "a list of {nav_idx, role, message}", dialog, R2R_FIX)
    for k, turn in enumerate(dialog):
        ok = isinstance(turn, dict) and turn.get("role") in NDH_ROLES and isinstance(turn.get("message"), str)
        if not ok:
            raise PanogenError(f"{where}: field 'dialog_history'[{k}] must be an object with role navigator or oracle "
                               f"and a message string (got {describe_value(turn)}); {R2R_FIX}")
    return item


def load_ndh(path: str | Path, scans: Collection[str] | None = None) -> list[dict]:
    """Read and validate a CVDN/NDH file (`NDH_{split}.json`; NDH_test.json's items may lack the
    training-time fields); every problem is one line naming the item and the field."""
    path = Path(path)
    items = _read_list(path, "NDH items", R2R_FIX)
    test = ndh_split(path) == "test"
    items = [_check_ndh_item(item, f"{path}: item {i}", scans, test) for i, item in enumerate(items)]
    _check_unique(path, items, ("inst_idx",))
    return items


def ndh_instruction(item: dict) -> str:
    """The agent's text of an NDH item: the dialog in order, then the target, as CVDN's agent
    joins them (tasks/NDH/env.py, history 'all'). The agent keeps the text's end when it is too
    long (PanoGen's cvdn/main.py keeps the last tokens), so the target and the latest answer stay."""
    return " ".join([*(" ".join(t["message"].split()) for t in item["dialog_history"]), f"Find the {item['target']}."])


def navigator_paths(items: Sequence[dict]) -> list[list[str] | None]:
    """Each item's navigator path on from its start to the end of its game, PanoGen's teacher path
    (cvdn/env.py: nav_steps[nav_idx:]): from `nav_steps` where the item has them, else from NDH's
    own fields: a game's path is its last question's nav_history and player_path joined, the
    later items of a game (a longer nav_history) continuing the earlier ones'. None on test."""
    games: dict = {}
    for item in items:
        if "player_path" in item and "game_idx" in item:
            last = games.get(item["game_idx"])
            latest = (len(item["nav_history"]), len(item["dialog_history"]))  # the game's latest question
            if last is None or latest > (len(last["nav_history"]), len(last["dialog_history"])):
                games[item["game_idx"]] = item
    out = []
    for item in items:
        if "nav_steps" in item:
            out.append(list(item["nav_steps"][item["nav_idx"]:]))
            continue
        if "player_path" not in item:
            out.append(None)
            continue
        last = games[item["game_idx"]]
        game = last["nav_history"] + last["player_path"][1:]
        k = len(item["nav_history"]) - 1
        # an item whose history is not the game's beginning keeps its own moves (player_path)
        same = bool(item["nav_history"]) and game[:k + 1] == item["nav_history"]
        out.append(game[k:] if same else list(item["player_path"]))
    return out


def ndh_episodes(items: Sequence[dict]) -> list[dict]:
    """One episode per NDH item, as the evaluator and the agent read episodes: `instr_id` the
    item's inst_idx, `path` the navigator's path on from the start (navigator_paths; the start
    alone on test), `heading` the start heading, `end_panos` the target region (train and val),
    `instruction` (ndh_instruction)."""
    episodes = []
    for item, walked in zip(items, navigator_paths(items)):
        start = item["start_pano"]
        episode = copy.deepcopy(item)
        episode.update(instr_id=str(item["inst_idx"]), path=walked or [start["pano"]],
                       heading=float(start["heading"]), instruction=ndh_instruction(item))
        episodes.append(episode)
    return episodes


def load_bboxes(path: str | Path) -> dict[tuple[str, str], list[str]]:
    """REVERIE's BBoxes.json ({"{scan}_{viewpoint}": {object id: {name, visible_pos, bbox2d}}}) as
    (scan, object id) -> the viewpoints from which the object is visible (a non-empty visible_pos:
    within 3 m, as REVERIE boxes objects), in file order."""
    path = Path(path)
    fix = "give REVERIE's BBoxes.json (or the world's)"
    data = read_json(path, fix)
    if not isinstance(data, dict):
        raise PanogenError(f"{path}: top level must be an object keyed '{{scan}}_{{viewpoint}}' (got "
                           f"{type(data).__name__}); {fix}")
    out: dict[tuple[str, str], list[str]] = {}
    for key, objects in data.items():
        scan, _, viewpoint = key.partition("_")
        if not viewpoint or not isinstance(objects, dict):
            raise PanogenError(f"{path}: entry {key!r} must be keyed '{{scan}}_{{viewpoint}}' and hold an object "
                               f"of boxes by object id (got {describe_value(objects)}); {fix}")
        for obj_id, box in objects.items():
            if not isinstance(box, dict) or not isinstance(box.get("visible_pos"), list):
                raise PanogenError(f"{path}: entry {key!r} object {obj_id!r}: field 'visible_pos' must be a list "
                                   f"of view indices (got "
                                   f"{describe_value(box.get('visible_pos') if isinstance(box, dict) else box)}); "
                                   f"{fix}")
            views, boxes = box["visible_pos"], box.get("bbox2d")
            bad = next((v for v in views if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < N_VIEWS),
                       None)
            if bad is not None:
                raise PanogenError(f"{path}: entry {key!r} object {obj_id!r}: visible_pos holds {describe_value(bad)}, "
                                   f"not a view index 0..{N_VIEWS - 1}; {fix}")
            if (not isinstance(boxes, list) or len(boxes) != len(views)
                    or not all(isinstance(b, list) and len(b) == 4 and all(map(is_number, b)) for b in boxes)):
                raise PanogenError(f"{path}: entry {key!r} object {obj_id!r}: field 'bbox2d' must hold one box "
                                   f"[x, y, w, h] per view of visible_pos ({len(views)}); {fix}")
            if box["visible_pos"]:
                out.setdefault((scan, str(obj_id)), []).append(viewpoint)
    return out


def reverie_episodes(items: Iterable[dict], visible: dict[tuple[str, str], list[str]], where: str) -> list[dict]:
    """One episode per REVERIE instruction, `instr_id = "{path_id}_{objId}_{j}"`, each with
    `visible_from`: the viewpoints from which its target object is visible (load_bboxes)."""
    episodes = []
    for i, item in enumerate(items):
        if is_reverie_test(item):  # DUET's instr_id "{id}_{j}"; no target to see
            for j, instruction in enumerate(item["instructions"]):
                rest = {k: copy.deepcopy(v) for k, v in item.items() if k != "instructions"}
                episodes.append({**rest, "instr_id": f"{item['id']}_{j}", "instruction": instruction})
            continue
        key = (item["scan"], str(item["objId"]))
        if key not in visible:
            raise PanogenError(f"{where}: item {i}: field 'objId' {item['objId']} is visible from no viewpoint "
                               f"of scan {item['scan']} in the box file; give the box file of these annotations")
        for episode in expand_episodes([item]):
            episode["instr_id"] = f"{item['path_id']}_{item['objId']}_{episode['instr_id'].rpartition('_')[2]}"
            episode["visible_from"] = list(visible[key])
            episodes.append(episode)
    return episodes


def is_reverie_test(item: object) -> bool:
    """An item of REVERIE's test split: an `id`, no target objId and no path_id."""
    return isinstance(item, dict) and "id" in item and "objId" not in item and "path_id" not in item


def is_reverie(items: Sequence) -> bool:
    """An annotation list in REVERIE's layout (R2R's, each item with the target's objId, or the test split's)."""
    return bool(items) and isinstance(items[0], dict) and ("objId" in items[0] or is_reverie_test(items[0]))


def item_viewpoints(item: dict) -> list[tuple[str, list[str]]]:
    """(field, viewpoint ids) of every viewpoint an R2R-family or NDH item names, the start first."""
    if "inst_idx" not in item:  # an R2R-layout item may carry a CVDN-style end region too
        return [("path", item["path"])] + ([("end_panos", item["end_panos"])] if item.get("end_panos") else [])
    return [("start_pano", [item["start_pano"]["pano"]]),
            *((name, item[name]) for name in ("end_panos", "nav_history", *NDH_PATHS, "nav_steps") if item.get(name))]


def check_on_graph(path: str | Path, i: int, item: dict, graph: ScanGraph) -> None:
    """The rules an item of a loaded annotation file (load_r2r, load_ndh) meets on its scan's graph:
    every viewpoint it names is an included one, reachable from its start, and an R2R-family `path`
    is a walk (each step along an edge), as teacher forcing follows it edge by edge."""
    fields = item_viewpoints(item)
    start = fields[0][1][0]
    for name, nodes in fields:
        for k, vp in enumerate(nodes):
            if vp not in graph.viewpoints:
                raise PanogenError(f"{path}: item {i}: field '{name}'[{k}] {vp!r} is not an included "
                                   f"viewpoint of scan {item['scan']}; fix the item or its connectivity file")
            if math.isinf(graph.distance(start, vp)):
                raise PanogenError(f"{path}: item {i}: field '{name}'[{k}] {vp!r} cannot be reached "
                                   f"from the start in scan {item['scan']}; fix the item")
    if "inst_idx" in item:  # NDH's paths are recorded moves, not walks made for teacher forcing
        return
    walk = item["path"]
    for k in range(1, len(walk)):
        if not graph.graph.has_edge(walk[k - 1], walk[k]):
            raise PanogenError(f"{path}: item {i}: field 'path'[{k}] {walk[k]!r} is not a neighbour of "
                               f"'path'[{k - 1}] {walk[k - 1]!r} in scan {item['scan']} (a path moves along the "
                               f"navigation graph's edges); {R2R_FIX}")


def is_ndh(items: Sequence) -> bool:
    """An annotation list in CVDN's NDH layout (its items carry inst_idx), not R2R's."""
    return bool(items) and isinstance(items[0], dict) and "inst_idx" in items[0]


def write_r2r(path: str | Path, items: Sequence[dict]) -> None:
    text = json.dumps(list(items), indent=None, sort_keys=False, ensure_ascii=False) + "\n"
    # Explicit UTF-8 (not the locale's encoding) because ensure_ascii=False keeps non-ASCII text.
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def expand_episodes(items: Iterable[dict]) -> list[dict]:
    """One episode per instruction, `instr_id = "{path_id}_{j}"`, as the R2R evaluation expects."""
    episodes = []
    for item in items:
        rest = {key: value for key, value in item.items() if key != "instructions"}
        for j, instruction in enumerate(item["instructions"]):
            # Deep copy so that editing one episode's path never changes its siblings'.
            episode = copy.deepcopy(rest)
            episode["instr_id"] = f"{item['path_id']}_{j}"
            episode["instruction"] = instruction
            episodes.append(episode)
    return episodes


# --------------------------------------------------------------------------- dataset check


def check_dataset(data_dir: str | Path) -> dict:
    """Validate a Matterport3D-layout folder: scans.txt, every scan's connectivity and every
    annotations/*.json file, each item also on its scan's graph (check_on_graph), as the loaders do.
    Returns counts and the annotation files that hold no items (`empty`: a warning, not an error,
    since a small world's R4R split can have none); raises PanogenError at the first problem."""
    data_dir = Path(data_dir)
    conn = data_dir / "connectivity"
    scans = load_scans(conn / "scans.txt")
    graphs = {scan: load_graph(conn, scan) for scan in scans}
    counts = {"scans": len(scans), "viewpoints": sum(len(g.nodes) for g in graphs.values()), "paths": 0}
    empty: list[Path] = []
    ann = data_dir / "annotations"
    for path in sorted([*ann.glob("R*_*.json"), *ann.glob("NDH_*.json")]):
        ndh = path.name.startswith("NDH_")
        items = load_ndh(path, scans) if ndh else load_r2r(path, scans)
        if not items:
            empty.append(path)
        for i, item in enumerate(items):
            check_on_graph(path, i, item, graphs[item["scan"]])
            counts["paths"] += 1
    return {**counts, "empty": empty}


def main(argv: list[str] | None = None) -> None:
    import argparse

    from .errors import exit_on_error

    ap = argparse.ArgumentParser(prog="python -m panogenpp.mp3d",
                                 description="Check a Matterport3D-layout data folder (connectivity/, annotations/).")
    ap.add_argument("data_dir", help="folder holding connectivity/scans.txt and annotations/")
    args = ap.parse_args(argv)
    counts = exit_on_error(lambda: check_dataset(args.data_dir))
    for path in counts["empty"]:
        print(f"panogenpp: warning: {path}: an empty list: this split has no episodes, so nothing is trained or "
              "scored on it", file=sys.stderr)
    print(f"{args.data_dir}: ok ({counts['scans']} scans, {counts['viewpoints']} viewpoints, {counts['paths']} paths)")


if __name__ == "__main__":
    main()


def split_scans(data_dir: str | Path) -> dict[str, str]:
    """Scan -> split for a Matterport3D-layout folder: from annotations/splits.json when present,
    else from the scans that R2R_{train,val_unseen,test}.json use (val_seen shares train's)."""
    data_dir = Path(data_dir)
    ann = data_dir / "annotations"
    scans = load_scans(data_dir / "connectivity" / "scans.txt")
    out: dict[str, str] = {}
    splits_file = ann / "splits.json"
    if splits_file.exists():
        split_lists = read_json(splits_file, "regenerate it or delete it to derive splits from the R2R files")
        for split in ("train", "val_unseen", "test"):
            for scan in split_lists.get(split, []):
                out[check_id(scan, "scan id", f"{splits_file}: {split}")] = split
    else:
        for split in ("train", "val_unseen", "test"):
            f = ann / f"R2R_{split}.json"
            if f.exists():
                for item in load_r2r(f, scans):
                    out[item["scan"]] = split
    if not out:
        raise PanogenError(f"{ann}: no splits.json and no R2R_train/val_unseen/test.json to tell the splits; "
                           "put the R2R annotation files there")
    return {s: out[s] for s in scans if s in out}
