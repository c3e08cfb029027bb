"""Navigation environment without the simulator (DUET's graph navigation on R2R).

From the connectivity graphs: each viewpoint's navigable candidates (every unobstructed included
neighbour, all around) with the relative heading/elevation of docs/FORMATS.md and the view index DUET
gives them (the nearest of the 36 view centres by sqrt(dh^2 + de^2), the lower index on a tie, as
DUET's loop over the views keeps the first minimum).  The agent moves to any node of its map along
the shortest path it knows (edges seen from visited nodes); every intermediate node is recorded.

Features come from HDF5 files through `FeatureReader`.  A visited viewpoint's 36 features are
replaced by a generated set's (when that set has the viewpoint) with probability p, drawn per step
(PanoGen) or once per episode (`keep_per_episode`); candidate features follow the replacement
(`replace_candidates`) or stay original (PanoGen).  Every draw is seeded from
(seed, stage, iteration, instr_id, step).  On REVERIE the viewpoint's objects come from the same set
as its panorama.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import h5py
import networkx as nx
import numpy as np

from ..errors import PanogenError
from ..features import FeatureReader
from ..features.objects import ObjectReader
from ..geometry import view_angles
from ..mp3d import ScanGraph
from ..seeding import rng

VIEW_HEADINGS, VIEW_ELEVATIONS = view_angles(np.arange(36))


def wrap(angle):
    """Angle in [-pi, pi): a float, or each element of an array."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class Candidate:
    viewpoint: str
    heading: float      # absolute heading of the move (0 = world +y, turning right)
    elevation: float    # absolute elevation of the move
    view_index: int     # DUET's pointId: the nearest of the 36 view centres
    distance: float     # metres

    def relative(self, heading: float, elevation: float = 0.0) -> tuple[float, float]:
        """(rel_heading, rel_elevation) seen from an agent looking at (heading, elevation)."""
        return wrap(self.heading - heading), self.elevation - elevation


def nearest_view(heading: float, elevation: float) -> int:
    dh = np.array([wrap(heading - h) for h in VIEW_HEADINGS])
    return int(np.argmin(np.hypot(dh, elevation - VIEW_ELEVATIONS)))  # argmin keeps the first


@functools.lru_cache(maxsize=None)
def candidates(graph: ScanGraph, viewpoint: str) -> tuple[Candidate, ...]:
    """Navigable candidates of `viewpoint`, in connectivity-file order (cached: graphs are static)."""
    out = []
    for j in graph.neighbours(viewpoint):
        t = graph.positions[j] - graph.positions[viewpoint]
        heading = math.atan2(t[0], t[1]) % (2 * math.pi)
        elevation = math.atan2(t[2], math.hypot(t[0], t[1]))
        out.append(Candidate(j, heading, elevation, nearest_view(heading, elevation), float(np.linalg.norm(t))))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def edge_heading(graph: ScanGraph, u: str, v: str) -> float | None:
    """The heading of a move from u to v (None where v is straight above or below u: the heading stays)."""
    dx, dy = (graph.positions[v] - graph.positions[u])[:2]
    return math.atan2(dx, dy) % (2 * math.pi) if dx or dy else None


def token_count(graph: ScanGraph, viewpoint: str) -> int:
    """DUET's panorama tokens: one per candidate plus every view that no candidate uses."""
    cands = candidates(graph, viewpoint)
    return len(cands) + 36 - len({c.view_index for c in cands})


@functools.lru_cache(maxsize=4096)
def draw(seed: int, stage: str, iteration: int, keys: tuple, n: int) -> tuple[float, int]:
    """Features.choose's draw: a uniform number and one of n sets (cached: one episode's walks side by
    side draw the same keys at a step)."""
    r = rng(seed, stage, iteration, *keys)
    return r.random(), int(r.integers(n))


class Features:
    """Original and generated view features behind one `observe` call.

    readers: {"original": path, name: path, ...}; `generated` names the replacement sets."""

    def __init__(self, paths: dict, generated=(), replace_prob: float = 0.0, keep_per_episode: bool = False,
                 replace_candidates: bool = True, seed: int = 0, stage: str = "agent", per_batch: bool = False,
                 objects: dict | None = None):
        if "original" not in paths:
            raise PanogenError("agent features: no 'original' feature file given; pass features={'original': path}")
        missing = [g for g in generated if g not in paths]
        if missing:
            raise PanogenError(f"agent features: generated set {missing[0]!r} has no feature file; "
                               "add it to features or drop it from generated")
        self.readers = {name: FeatureReader(p) for name, p in paths.items()}
        self.generated = list(generated)
        self.p, self.keep, self.replace_candidates = float(replace_prob), keep_per_episode, replace_candidates
        self.per_batch = per_batch  # pre-training: one draw per batch (iteration) for every episode in it
        self.seed, self.stage = seed, stage
        with h5py.File(paths["original"], "r") as f:
            total = self.readers["original"].dim
            self.feature_dim = int(f.attrs.get("feature_dim", total))
            self.logits_dim = int(f.attrs.get("logits_dim", total - self.feature_dim))
        if self.feature_dim + self.logits_dim != total:
            raise PanogenError(f"{paths['original']}: attrs feature_dim + logits_dim = "
                               f"{self.feature_dim + self.logits_dim} but rows have {total} columns; "
                               "regenerate the features")
        for name in self.generated:
            if self.readers[name].dim != total:
                raise PanogenError(f"{paths[name]}: rows have {self.readers[name].dim} columns, the original "
                                   f"features {total}; extract both sets with the same encoder")
        self._keys = {name: set(r.keys()) for name, r in self.readers.items() if name in self.generated}
        # REVERIE: {"original": path, name: path} of object features (features.objects); a replaced
        # panorama shows its set's objects
        self.objects = None if objects is None else {name: ObjectReader(p) for name, p in objects.items()}
        if self.objects is not None and set(self.objects) != set(paths):
            raise PanogenError(f"agent features: object features for {sorted(self.objects)} but view features for "
                               f"{sorted(paths)}; give both for the same sets")
        self.observed = self.replaced = 0  # observations so far, and how many of them came from a generated set

    @property
    def replaced_share(self) -> float:
        """The share of the observations so far that a generated set's features replaced: p where
        every visited viewpoint has a generated panorama, less where some have none."""
        return self.replaced / self.observed if self.observed else 0.0

    def choose(self, scan: str, viewpoint: str, instr_id: str, step: int, iteration: int = 0) -> str:
        """Which set the agent sees at this viewpoint: 'original' or a generated set's name."""
        sets = [g for g in self.generated if f"{scan}_{viewpoint}" in self._keys[g]]
        if self.p <= 0 or not sets:
            return "original"
        # One draw per episode (step "episode") keeps the environment fixed while the agent walks.
        keys = ("batch",) if self.per_batch else (instr_id, "episode" if self.keep else step)
        u, pick = draw(self.seed, self.stage, iteration, keys, len(self.generated))
        if u >= self.p:
            return "original"
        name = self.generated[pick]
        return name if name in sets else sets[pick % len(sets)]

    def objects_at(self, scan: str, viewpoint: str, name: str):
        """(features (n, F), object ids (n,), directions (n, 2), box sizes (n, 2): width, height in
        REVERIE's 640 x 480 frame) of the objects seen in set `name`."""
        feats, ids, directions, sizes = self.objects[name].get(scan, viewpoint)
        return feats[:, :self.feature_dim], ids, directions, sizes

    def count(self, name: str) -> None:
        """One observation from set `name` (observe counts its own; a walk given its twin's, walk.py, here)."""
        self.observed += 1
        self.replaced += name != "original"

    def observe(self, scan: str, viewpoint: str, instr_id: str, step: int, iteration: int = 0):
        """(pano (36, F), candidate views (36, F), MRM targets (36, L) or None, set name).  A generated
        set replaces the feature columns only: the MRM targets stay the original views' class logits,
        as PanoGen's pretrain_src/data/dataset.py overwrites view_fts[:, :image_feat_size] alone."""
        name = self.choose(scan, viewpoint, instr_id, step, iteration)
        self.count(name)
        original = self.readers["original"].get(scan, viewpoint)
        row = original if name == "original" else self.readers[name].get(scan, viewpoint)
        pano, targets = row[:, :self.feature_dim], original[:, self.feature_dim:] if self.logits_dim else None
        cand = pano if (name == "original" or self.replace_candidates) else original[:, :self.feature_dim]
        return pano, cand, targets, name


@dataclass
class Episode:
    """One agent's walk: the map it knows and the trajectory it took."""

    scan: str
    instr_id: str
    graph: ScanGraph
    start_heading: float
    path: list = field(default_factory=list)       # every node visited, in order (with revisits)
    headings: list = field(default_factory=list)   # heading at each point of `path`
    visited: dict = field(default_factory=dict)    # node -> step of its (first) visit, 1-based
    known: nx.Graph = field(default_factory=nx.Graph)
    memory: dict = field(default_factory=dict)     # node -> the TokenBank rows whose mean it is, see walk.py
    stop_scores: dict = field(default_factory=dict)  # visited node -> the stop probability there
    grounded: dict = field(default_factory=dict)  # REVERIE: visited node -> the object pointed at there
    stopped: bool = False

    @property
    def current(self) -> str:
        return self.path[-1]

    def visit(self, node: str) -> None:
        self.visited.setdefault(node, len(self.visited) + 1)
        for c in candidates(self.graph, node):
            self.known.add_edge(node, c.viewpoint, weight=c.distance)

    def map_nodes(self) -> list[str]:
        """Visited nodes in visit order, then observed-only nodes in order of first sight."""
        seen = list(self.visited)
        known = set(seen)  # membership in a set: the list's order is the map's
        for node in list(self.visited):
            for c in candidates(self.graph, node):
                if c.viewpoint not in known:
                    seen.append(c.viewpoint)
                    known.add(c.viewpoint)
        return seen

    def move(self, target: str) -> None:
        """Go to a map node along the shortest known path, recording every node on the way; as in
        DUET, only the target is observed (a node passed through stays unvisited on the map)."""
        if target == self.current:
            return
        route = nx.shortest_path(self.known, self.current, target, weight="weight")
        for u, v in zip(route, route[1:]):
            h = edge_heading(self.graph, u, v)
            self.headings.append(self.headings[-1] if h is None else h)
            self.path.append(v)
        self.visit(target)

    def trajectory(self) -> list[list]:
        return [[vp, float(h), 0.0] for vp, h in zip(self.path, self.headings)]


def start_episode(graph: ScanGraph, ep: dict) -> Episode:
    e = Episode(ep["scan"], ep["instr_id"], graph, float(ep.get("heading", 0.0)))
    e.path, e.headings = [ep["path"][0]], [e.start_heading]
    e.visit(ep["path"][0])
    return e


def goal_nodes(episode: dict) -> list[str]:
    """Where the navigation teacher heads and stops: the end of the episode's path, as DUET's and
    PanoGen's teachers do (their gt_path[-1]; teacher_path draws that path on CVDN and REVERIE).
    REVERIE's viewpoints that see the target (visible_from) are only where grounding is taught."""
    return [episode["path"][-1]]


def teacher_path(graph: ScanGraph, episode: dict, r: np.random.Generator, navigator_prob: float,
                 multi_endpoints: bool) -> dict:
    """The episode with the path its teacher follows this iteration. CVDN/NDH (PanoGen's
    cvdn/env.py with --use_player_path): the navigator's own path on from the start
    (mp3d.navigator_paths) with probability navigator_prob, else the shortest path to an end
    viewpoint drawn uniformly. REVERIE with multi_endpoints (DUET's --multi_endpoints): the
    shortest path to a viewpoint drawn uniformly from those that see the target. Else unchanged."""
    ends = episode.get("end_panos") or (episode.get("visible_from") if multi_endpoints else None)
    if not ends:
        return episode
    if "end_panos" in episode and r.random() < navigator_prob:
        return episode
    start = episode["path"][0]
    return {**episode, "path": graph.path(start, ends[int(r.integers(len(ends)))])}


def expert_next(graph: ScanGraph, episode: Episode, goals: list[str]) -> str | None:
    """The pseudo interactive demonstrator: None (stop) at a goal, else the unvisited map node j
    minimising d(current, j) + min_g d(j, g) (the first in map order on a tie)."""
    cur = episode.current
    if cur in goals:
        return None
    options = [n for n in episode.map_nodes() if n not in episode.visited]
    if not options:
        return None
    costs = [graph.distance(cur, j) + min(graph.distance(j, g) for g in goals) for j in options]
    return options[int(np.argmin(costs))]


def teacher_next(graph: ScanGraph, episode: Episode, path: list[str], t: int, goals: list[str]) -> str | None:
    """Teacher forcing along the annotated path, as DUET's R4R imitation does: at step t on
    path[t], the next annotated node (None, stop, at the path's end), even where the path is not
    the shortest way to its goal (R4R's joined paths).  Off the path, or where the next node was
    visited already (a path crossing itself: no action leads there), the demonstrator's choice
    toward `goals` (goal_nodes)."""
    if t < len(path) and episode.current == path[t]:
        if t + 1 == len(path):
            return None
        if path[t + 1] not in episode.visited:
            return path[t + 1]
    return expert_next(graph, episode, goals)
