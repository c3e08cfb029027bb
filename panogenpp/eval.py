"""Navigation metrics (R2R / R4R / CVDN), the leaderboard submission format, sanity agents and a
stand-alone evaluator.

The metrics follow docs/FORMATS.md ("Metrics"), i.e. the official R2R eval (Matterport3DSimulator
tasks/R2R/eval.py), google-research's nDTW/SDTW/CLS and
the CVDN/NDH goal progress, as DUET also computes them:

* d(u, v): shortest-path distance over the scan's navigation graph (`ScanGraph.distance`).
* P: the predicted path, every node visited.  A jump between non-adjacent viewpoints is expanded
  along the shortest path (as DUET's multi-hop moves are), so its intermediate nodes count in
  OSR, nDTW and CLS.  Consecutive repeats of a viewpoint (turning in place, as simulator-format
  trajectories record) are collapsed: a turn is not a move.  This changes nothing in TL, NE, OSR,
  SR, SPL, GP or CLS, and on DUET's own paths (which never repeat a node consecutively) nothing at
  all; it keeps nDTW from depending on how many turns an agent took.
* R: the reference path as annotated (not expanded); s = R[0], g = R[-1].
* TL = sum d(P[i], P[i+1]);  NE = d(P[-1], g);  SR = NE < 3.0;  OE = min_p d(p, g);  OSR = OE < 3.0.
* SPL = SR * d(s, g) / max(TL, d(s, g)) (official R2R); SPL_ref uses L(R), the reference path's
  length, instead of d(s, g) (DUET; differs on R4R).  Tables name the one they report.
  Degenerate s == g with TL == 0 (0/0, never in R2R): SPL = SR (the empty path is optimal).
* nDTW = exp(-DTW(P, R) / (3.0 |R|)), DTW the standard recursion with cost d;
  SDTW = nDTW if NE <= 3.0 else 0 (<= here, as google-research's sdtw, against < for SR).
* CLS = PC * LS, PC = mean_{u in R} exp(-min_{v in P} d(u, v) / 3.0),
  LS = PC L(R) / (PC L(R) + |PC L(R) - L(P)|).  A single-node path has L = 0.  The one 0/0 case
  (PC L(R) = 0 and L(P) = 0, e.g. both paths single nodes) has LS = 1: the lengths agree exactly.
* GP = d(s, g) - d(P[-1], g).
* CVDN/NDH (an episode with `end_panos` E, its start `start_pano.pano`; d_E(v) = min_{e in E} d(v, e)):
  GP = d_E(s) - d_E(P[-1]); SR: P[-1] in E; OSR: some visited p in E; NE = d_E(P[-1]);
  SPL = SR * d_E(s) / max(TL, d_E(s), 0.01) (SPL_ref the same). An NDH item has no reference path
  to follow (its navigator's path is one of many into the region): DTW, nDTW, SDTW and CLS are NaN.
* REVERIE (an episode with the target `objId`; V the viewpoints from which it is visible, from
  BBoxes.json): SR: P[-1] in V; OSR: some visited p in V; SPL = SR * L(R) / max(TL, L(R), 0.01)
  (SPL_ref the same); RGS: the prediction's `pred_objid` is `objId`; RGSPL = RGS * L(R) /
  max(TL, L(R), 0.01). TL, NE, nDTW, SDTW, CLS and GP as for R2R.

Per-episode values are fractions (SR 0/1, nDTW in [0, 1]); `aggregate` reports SR, OSR, SPL,
nDTW, SDTW and CLS as percentages and TL, NE, OE, GP in metres.

Run `python -m panogenpp.eval --help` for the evaluator.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from panogenpp.errors import PanogenError, exit_on_error, read_json
from panogenpp.mp3d import (ScanGraph, check_on_graph, describe_value, expand_episodes, is_ndh, is_number,
                            is_reverie, is_reverie_test, load_bboxes, load_graph, load_ndh, load_r2r, load_scans,
                            ndh_episodes, reverie_episodes)
from panogenpp.io import atomic_path, write_json

ERROR_MARGIN = 3.0
SPL_VARIANTS = ("official", "reference")
# Per-episode columns, in table order.
METRICS = ("TL", "NE", "OE", "SR", "OSR", "SPL", "SPL_ref", "nDTW", "SDTW", "CLS", "GP", "DTW", "steps")
GROUNDING = ("RGS", "RGSPL")  # REVERIE's, on its episodes only
PERCENT = ("SR", "OSR", "SPL", "SPL_ref", "nDTW", "SDTW", "CLS", *GROUNDING)
# What the printed table shows (SPL is the chosen variant).
TABLE = ("TL", "NE", "SR", "OSR", "SPL", "nDTW", "SDTW", "CLS", "GP")
PRED_FIX = ("write a list of {instr_id, trajectory: [[viewpoint, heading, elevation], ...]} (or DUET's "
            "[[viewpoint, ...], ...], CVDN's inst_idx for instr_id)")

GraphSource = str | Path | Mapping[str, ScanGraph]


# --------------------------------------------------------------------------- helpers


def _viewpoint(point: object) -> str:
    """A trajectory point ([viewpoint, heading, elevation]) or a bare viewpoint id."""
    return point if isinstance(point, str) else point[0]


def _graph_getter(connectivity: GraphSource):
    if isinstance(connectivity, Mapping):
        def get(scan: str) -> ScanGraph:
            if scan not in connectivity:
                raise PanogenError(f"scan {scan!r}: no navigation graph given; pass its ScanGraph")
            return connectivity[scan]
        return get
    return lambda scan: load_graph(connectivity, scan)


def _episode_index(episodes: Mapping[str, dict] | Iterable[dict]) -> dict[str, dict]:
    if isinstance(episodes, Mapping):
        return dict(episodes)
    index: dict[str, dict] = {}
    for ep in episodes:
        if ep["instr_id"] in index:
            raise PanogenError(f"instr_id {ep['instr_id']!r} occurs twice in the episodes; "
                               "give each episode once")
        index[ep["instr_id"]] = ep
    return index


# --------------------------------------------------------------------------- per-episode metrics


def expand_path(graph: ScanGraph, viewpoints: Sequence) -> list[str]:
    """Every node visited: non-adjacent jumps follow the shortest path, repeats are collapsed.

    `viewpoints` may hold viewpoint ids or submission points [viewpoint, heading, elevation]."""
    if not viewpoints:
        raise PanogenError(f"scan {graph.scan}: empty path; a trajectory holds at least its start")
    nodes = [_viewpoint(viewpoints[0])]
    graph.distance(nodes[0], nodes[0])  # checks that the node is in the graph
    for point in viewpoints[1:]:
        v = _viewpoint(point)
        u = nodes[-1]
        if v == u:
            continue
        if graph.graph.has_edge(u, v):
            nodes.append(v)
        else:
            nodes.extend(graph.path(u, v)[1:])
    return nodes


def dtw(graph: ScanGraph, prediction: Sequence[str], reference: Sequence[str]) -> float:
    """Dynamic time warping with cost d(p, r): D[i][j] = d(P[i], R[j]) + min(D[i-1][j],
    D[i][j-1], D[i-1][j-1]), D[-1][-1] = 0, the rest of the borders infinite."""
    cost = [[graph.distance(p, r) for r in reference] for p in prediction]
    m = len(reference)
    prev = [0.0] + [math.inf] * m
    for row in cost:
        cur = [math.inf] * (m + 1)
        for j in range(1, m + 1):
            cur[j] = row[j - 1] + min(prev[j], cur[j - 1], prev[j - 1])
        prev = cur
    return float(prev[m])


def ndtw(dtw_distance: float, reference_nodes: int, threshold: float = ERROR_MARGIN) -> float:
    """Normalised DTW of a path whose DTW against a reference of `reference_nodes` nodes is given."""
    return math.exp(-dtw_distance / (threshold * reference_nodes))


def cls(graph: ScanGraph, prediction: Sequence[str], reference: Sequence[str],
        threshold: float = ERROR_MARGIN) -> float:
    """Coverage weighted by Length Score; see the module docstring for the 0/0 case."""
    coverage = float(np.mean([
        math.exp(-min(graph.distance(u, v) for v in prediction) / threshold) for u in reference
    ]))
    expected = coverage * graph.path_length(reference)
    denominator = expected + abs(expected - graph.path_length(prediction))
    length_score = expected / denominator if denominator > 0 else 1.0
    return coverage * length_score


def _spl(success: bool, shortest: float, length: float) -> float:
    if not success:
        return 0.0
    denominator = max(length, shortest)
    return shortest / denominator if denominator > 0 else 1.0


def score_episode(graph: ScanGraph, prediction: Sequence, episode: dict,
                  threshold: float = ERROR_MARGIN, pred_objid: object = None) -> dict:
    """All metrics of one episode (fractions and metres).

    `prediction`: viewpoint ids or submission points; it must start at the episode's start.
    `episode`: an R2R-family episode (`path`, `instr_id`), an NDH one (mp3d.ndh_episodes: also
    `end_panos`) or a REVERIE one (mp3d.reverie_episodes: `objId`, `visible_from`; `pred_objid`
    the object the agent grounded)."""
    if ("inst_idx" in episode and not episode.get("end_panos")) or is_reverie_test(episode):
        raise PanogenError(f"instr_id {episode.get('instr_id')!r}: a test-split episode, whose goal is hidden; "
                           "submit its predictions to the benchmark's leaderboard instead of scoring them")
    reference = list(episode["path"])
    start, goal = reference[0], reference[-1]
    path = expand_path(graph, prediction)
    if path[0] != start:
        raise PanogenError(
            f"instr_id {episode.get('instr_id')!r}: the trajectory starts at {path[0]!r}, not at the "
            f"episode's start {start!r}; begin every trajectory at the start viewpoint")
    d = graph.distance
    tl = graph.path_length(path)
    ends = episode.get("end_panos")
    if ends:  # CVDN/NDH: the goal is a region E; d_E(v) = min over e in E of d(v, e)
        region = set(ends)
        d_e = [min(d(p, e) for e in ends) for p in path]
        shortest = min(d(start, e) for e in ends)
        success = path[-1] in region
        nan = float("nan")  # no reference path to follow: DTW, nDTW, SDTW and CLS are not defined
        spl = float(success) * shortest / max(tl, shortest, 0.01)
        return {"TL": tl, "NE": d_e[-1], "OE": min(d_e), "SR": float(success),
                "OSR": float(any(p in region for p in path)), "SPL": spl, "SPL_ref": spl, "nDTW": nan,
                "SDTW": nan, "CLS": nan, "GP": shortest - d_e[-1], "DTW": nan, "steps": len(path) - 1}
    ne = d(path[-1], goal)
    oe = min(d(p, goal) for p in path)
    success = ne < threshold
    shortest = d(start, goal)
    dist = dtw(graph, path, reference)
    nd = ndtw(dist, len(reference), threshold)
    out = {
        "TL": tl,
        "NE": ne,
        "OE": oe,
        "SR": float(success),
        "OSR": float(oe < threshold),
        "SPL": _spl(success, shortest, tl),
        "SPL_ref": _spl(success, graph.path_length(reference), tl),
        "nDTW": nd,
        "SDTW": nd if ne <= threshold else 0.0,
        "CLS": cls(graph, path, reference, threshold),
        "GP": shortest - ne,
        "DTW": dist,
        "steps": len(path) - 1,
    }
    if "visible_from" in episode:  # REVERIE: success is seeing the target object, then pointing at it
        seen = set(episode["visible_from"])
        length = graph.path_length(reference)
        reached, grounded = path[-1] in seen, str(pred_objid) == str(episode["objId"])
        spl = float(reached) * length / max(tl, length, 0.01)
        out.update(SR=float(reached), OSR=float(any(p in seen for p in path)), SPL=spl, SPL_ref=spl,
                   RGS=float(grounded), RGSPL=float(grounded) * length / max(tl, length, 0.01))
    return out


# --------------------------------------------------------------------------- whole splits


def score_predictions(predictions: Sequence[dict] | Mapping[str, Sequence],
                      episodes: Mapping[str, dict] | Iterable[dict],
                      connectivity: GraphSource,
                      threshold: float = ERROR_MARGIN,
                      allow_missing: bool = False) -> list[dict]:
    """Score predictions against episodes: one row per predicted episode, in episode order,
    with `instr_id`, `scan` and the metrics of `score_episode`.

    Every episode needs a prediction unless `allow_missing` (the official eval asserts it);
    a prediction for an instr_id that is not among the episodes is an error."""
    index = _episode_index(episodes)
    objects: dict = {}  # REVERIE: the grounded object of each prediction
    if isinstance(predictions, Mapping):
        trajectories = dict(predictions)
    else:
        trajectories = {}
        for item in predictions:
            if item["instr_id"] in trajectories:
                raise PanogenError(f"instr_id {item['instr_id']!r} is predicted twice; keep one")
            trajectories[item["instr_id"]] = item["trajectory"]
            if "pred_objid" in item:
                objects[item["instr_id"]] = item["pred_objid"]
    unknown = [i for i in trajectories if i not in index]
    if unknown:
        raise PanogenError(f"{len(unknown)} predictions have instr_ids not in the annotations "
                           f"(first: {unknown[0]!r}); score them against their own annotation file")
    missing = [i for i in index if i not in trajectories]
    if missing and not allow_missing:
        raise PanogenError(f"{len(missing)} of {len(index)} episodes have no prediction "
                           f"(first: {missing[0]!r}); predict every episode or allow missing ones")
    get = _graph_getter(connectivity)
    rows = []
    for instr_id, episode in index.items():
        if instr_id not in trajectories:
            continue
        if "visible_from" in episode and instr_id not in objects:
            raise PanogenError(f"instr_id {instr_id!r}: a REVERIE episode, but its prediction has no 'pred_objid'; "
                               "add the id of the object the agent points at")
        row = {"instr_id": instr_id, "scan": episode["scan"]}
        row.update(score_episode(get(episode["scan"]), trajectories[instr_id], episode, threshold,
                                 objects.get(instr_id)))
        rows.append(row)
    return rows


def aggregate(rows: Sequence[dict], spl: str = "official") -> dict:
    """Means over episodes: `n`, TL/NE/OE/GP in metres, SR/OSR/SPL/nDTW/SDTW/CLS in percent.
    `SPL` is the chosen variant (`spl` names it: official d(s, g) or reference L(R)); both
    variants are also kept as `SPL_official` and `SPL_reference`."""
    if spl not in SPL_VARIANTS:
        raise PanogenError(f"SPL variant {spl!r} is unknown; use one of {', '.join(SPL_VARIANTS)}")
    if not rows:
        raise PanogenError("no scored episodes to aggregate; give at least one prediction")
    out: dict = {"n": len(rows)}
    for key in METRICS + tuple(k for k in GROUNDING if all(k in row for row in rows)):
        mean = float(np.mean([row[key] for row in rows]))
        out[key] = 100.0 * mean if key in PERCENT else mean
    out["SPL_official"], out["SPL_reference"] = out["SPL"], out["SPL_ref"]
    out["SPL"] = out["SPL_official"] if spl == "official" else out["SPL_reference"]
    out["spl"] = spl
    del out["SPL_ref"]
    return out


def table_columns(summaries: Sequence[dict]) -> tuple[str, ...]:
    """The table's metrics: TABLE, and REVERIE's grounding where every summary has it."""
    return TABLE + tuple(k for k in GROUNDING if summaries and all(k in s for s in summaries))


def format_table(summaries: Sequence[dict], label: str = "split") -> str:
    """A fixed-width table: a header naming the SPL variant, then one line per summary."""
    spl = summaries[0]["spl"] if summaries else "official"
    keys = table_columns(summaries)
    names = [f"SPL[{spl}]" if key == "SPL" else key for key in keys]
    width = max([len(label)] + [len(str(s.get(label, ""))) for s in summaries])
    lines = [f"{label:<{width}} {'n':>6} " + " ".join(f"{name:>{max(7, len(name))}}" for name in names)]
    for s in summaries:
        cells = " ".join(f"{s[key]:>{max(7, len(name))}.2f}" for key, name in zip(keys, names))
        lines.append(f"{str(s.get(label, '')):<{width}} {s['n']:>6d} {cells}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- submission format


def _is_viewpoint_list(step: object) -> bool:
    return isinstance(step, list) and all(isinstance(v, str) for v in step)


def _check_trajectory(trajectory: object, where: str) -> list[list]:
    """[[viewpoint, heading, elevation], ...] as the leaderboard (and CVDN's agent) writes it, or
    DUET's get_results layout: one list of viewpoints per action ([[start], [v1, v2], ...]), which
    DUET's env.py flattens; its points carry no camera, so they get heading and elevation 0 (the
    metrics read viewpoints only)."""
    if not isinstance(trajectory, list):
        raise PanogenError(f"{where}: field 'trajectory' must be a list of [viewpoint, heading, "
                           f"elevation] (got {describe_value(trajectory)}); {PRED_FIX}")
    if not trajectory:
        raise PanogenError(f"{where}: field 'trajectory' is empty; it must hold at least the start "
                           f"viewpoint; {PRED_FIX}")
    first = trajectory[0]
    if _is_viewpoint_list(first) and first:
        for k, step in enumerate(trajectory):
            if not _is_viewpoint_list(step):
                raise PanogenError(f"{where}: field 'trajectory'[{k}] must be a list of viewpoint ids, as "
                                   f"trajectory[0] is (got {describe_value(step)}); {PRED_FIX}")
        return [[vp, 0.0, 0.0] for step in trajectory for vp in step]
    points = []
    for k, point in enumerate(trajectory):
        if not isinstance(point, (list, tuple)) or len(point) != 3:
            raise PanogenError(f"{where}: field 'trajectory'[{k}] must be [viewpoint id (string), "
                               f"heading (number), elevation (number)] (got {describe_value(point)}); {PRED_FIX}")
        for j, (name, ok) in enumerate((("viewpoint id", isinstance(point[0], str)), ("heading", is_number(point[1])),
                                        ("elevation", is_number(point[2])))):
            if not ok:  # the element at fault, not the whole point
                kind = "a string" if j == 0 else "a finite number in radians"
                raise PanogenError(f"{where}: field 'trajectory'[{k}][{j}] ({name}) must be {kind} (got "
                                   f"{describe_value(point[j])}); {PRED_FIX}")
        points.append([point[0], float(point[1]), float(point[2])])
    return points


def _check_predictions(data: object, source: str) -> list[dict]:
    if not isinstance(data, list):
        raise PanogenError(f"{source}: top level must be a JSON list of predictions "
                           f"(got {type(data).__name__}); {PRED_FIX}")
    out, seen = [], {}
    for i, item in enumerate(data):
        where = f"{source}: item {i}"
        if not isinstance(item, dict):
            raise PanogenError(f"{where}: must be a JSON object (got {describe_value(item)}); {PRED_FIX}")
        if "instr_id" not in item and "inst_idx" not in item:
            raise PanogenError(f"{where}: missing field 'instr_id'; {PRED_FIX}")
        instr_id = item.get("instr_id", item.get("inst_idx"))
        if "instr_id" not in item:  # CVDN's agent (tasks/NDH/agent.py) names its NDH items by integer inst_idx
            if isinstance(instr_id, bool) or not isinstance(instr_id, int):
                raise PanogenError(f"{where}: field 'inst_idx' must be an integer (got {describe_value(instr_id)}); "
                                   f"{PRED_FIX}")
            instr_id = str(instr_id)
        if not isinstance(instr_id, str) or not instr_id:
            raise PanogenError(f"{where}: field 'instr_id' must be a string such as '123_0' "
                               f"(got {describe_value(instr_id)}); {PRED_FIX}")
        where = f"{source}: item {i} (instr_id {instr_id!r})"
        if instr_id in seen:
            raise PanogenError(f"{where}: field 'instr_id' duplicates item {seen[instr_id]}; "
                               "keep one prediction per instruction")
        seen[instr_id] = i
        if "trajectory" not in item:
            raise PanogenError(f"{where}: missing field 'trajectory'; {PRED_FIX}")
        checked = {"instr_id": instr_id, "trajectory": _check_trajectory(item["trajectory"], where)}
        if "pred_objid" in item:  # REVERIE: the object the agent points at
            obj = item["pred_objid"]
            if isinstance(obj, bool) or not isinstance(obj, (int, str)):
                raise PanogenError(f"{where}: field 'pred_objid' must be an object id (got {describe_value(obj)}); "
                                   "give the id of the object the agent points at")
            checked["pred_objid"] = obj
        out.append(checked)
    return out


def write_submission(path: str | Path, predictions: Sequence[dict] | Mapping[str, Sequence]) -> None:
    """Write the R2R leaderboard format: [{instr_id, trajectory: [[vp, heading, elevation], ...]}].
    A mapping instr_id -> trajectory is accepted too.  The structure is validated first."""
    if isinstance(predictions, Mapping):
        predictions = [{"instr_id": k, "trajectory": v} for k, v in predictions.items()]
    items = []
    for item in predictions:  # tuples and numpy scalars -> plain JSON values before checking
        if isinstance(item, dict) and isinstance(item.get("trajectory"), (list, tuple)):
            traj = [[p[0], *(float(x) if isinstance(x, np.floating) else x for x in p[1:])]
                    if isinstance(p, (list, tuple)) else p for p in item["trajectory"]]
            item = {**item, "trajectory": traj}
        items.append(item)
    write_json(path, _check_predictions(items, str(path)))


def load_predictions(path: str | Path, episodes: Mapping[str, dict] | Iterable[dict] | None = None,
                     connectivity: GraphSource | None = None) -> list[dict]:
    """Read and validate a submission file; every problem is a one-line PanogenError naming the
    file, the item and the field.

    Always checked: a list of objects, `instr_id` strings without duplicates, non-empty
    `trajectory` lists of [string, number, number].  With `episodes`: every instr_id is an
    annotated episode and the trajectory starts at its start viewpoint.  With `connectivity`
    (a connectivity folder or scan -> ScanGraph) too: every viewpoint is an included node of the
    episode's scan and each point is reachable from the previous one."""
    path = Path(path)
    predictions = _check_predictions(read_json(path, PRED_FIX), str(path))
    if episodes is None:
        return predictions
    index = _episode_index(episodes)
    get = _graph_getter(connectivity) if connectivity is not None else None
    for i, item in enumerate(predictions):
        where = f"{path}: item {i} (instr_id {item['instr_id']!r})"
        episode = index.get(item["instr_id"])
        if episode is None:
            raise PanogenError(f"{where}: field 'instr_id' is not an episode of the annotations; "
                               "drop it or give its annotation file")
        if "visible_from" in episode and "pred_objid" not in item:
            raise PanogenError(f"{where}: missing field 'pred_objid' (a REVERIE episode); add the id of the object "
                               "the agent points at")
        trajectory = item["trajectory"]
        start = episode["path"][0]
        if trajectory[0][0] != start:
            raise PanogenError(f"{where}: field 'trajectory'[0] is at {trajectory[0][0]!r}, not at "
                               f"the episode's start {start!r}; begin every trajectory at the start")
        if get is None:
            continue
        graph = get(episode["scan"])
        for k, point in enumerate(trajectory):
            if point[0] not in graph.viewpoints:
                raise PanogenError(f"{where}: field 'trajectory'[{k}] viewpoint {point[0]!r} is not a "
                                   f"navigable viewpoint of scan {episode['scan']}; predict viewpoints "
                                   "of the episode's scan")
            if k and math.isinf(graph.distance(trajectory[k - 1][0], point[0])):
                raise PanogenError(f"{where}: field 'trajectory'[{k}] viewpoint {point[0]!r} cannot be "
                                   f"reached from {trajectory[k - 1][0]!r} in scan {episode['scan']}; "
                                   "predict a connected trajectory")
    return predictions


# --------------------------------------------------------------------------- sanity agents


def _heading(graph: ScanGraph, u: str, v: str, previous: float) -> float:
    dx, dy = (graph.positions[v] - graph.positions[u])[:2]
    if dx == 0 and dy == 0:  # a purely vertical step has no direction: keep the heading
        return previous
    return float(math.atan2(dx, dy) % (2 * math.pi))


def trajectory_from_path(graph: ScanGraph, path: Sequence[str], heading: float = 0.0) -> list[list]:
    """Submission points for a node path: the first keeps `heading`; each later point faces the
    move that reached it (heading = atan2(dx, dy) wrapped to [0, 2pi), as the simulator turns the
    agent toward the viewpoint it moves to); elevation 0."""
    points = [[path[0], float(heading), 0.0]]
    for u, v in zip(path, path[1:]):
        points.append([v, _heading(graph, u, v, points[-1][1]), 0.0])
    return points


def random_walk(graph: ScanGraph, start: str, n_steps: int, rng: np.random.Generator,
                heading: float = 0.0) -> list[list]:
    """`n_steps` moves, each to a uniformly drawn neighbour (going back is allowed); a node
    without neighbours ends the walk early.  Returns submission points."""
    path = [start]
    graph.distance(start, start)
    for _ in range(int(n_steps)):
        neighbours = graph.neighbours(path[-1])
        if not neighbours:
            break
        path.append(neighbours[int(rng.integers(len(neighbours)))])
    return trajectory_from_path(graph, path, heading)


def goal(graph: ScanGraph, episode: dict) -> str:
    """The episode's goal: R[-1], or on CVDN/NDH the end region's viewpoint nearest the start
    (the first in file order on a tie)."""
    start, ends = episode["path"][0], episode.get("end_panos")
    return min(ends, key=lambda e: graph.distance(start, e)) if ends else episode["path"][-1]


def oracle(graph: ScanGraph, episode: dict) -> list[list]:
    """The shortest path from the episode's start to its goal (`goal`), as submission points."""
    return trajectory_from_path(graph, graph.path(episode["path"][0], goal(graph, episode)),
                                episode.get("heading", 0.0))


def agent_predictions(episodes: Iterable[dict], connectivity: GraphSource, agent: str,
                      seed: int = 0, n_steps: int | None = None, bboxes: str | Path | None = None) -> list[dict]:
    """Predictions of a sanity agent ("oracle" or "random") for every episode.

    The random walk takes `n_steps` moves, by default the reference path's number of edges
    (len(path) - 1; on CVDN/NDH the oracle's), the common baseline choice: it walks as far as a perfect
    follower would.
    Each episode's generator is seeded from (seed, instr_id), so the walks do not depend on the
    episodes' order.  On REVERIE (`bboxes`: its BBoxes.json) the oracle points at the target and
    the random walk at one of the objects visible where it ends, drawn uniformly (-1 where none is;
    on the test split, whose target is hidden, the oracle too)."""
    from panogenpp.seeding import rng as make_rng

    if agent not in ("oracle", "random"):
        raise PanogenError(f"agent {agent!r} is unknown; use 'oracle' or 'random'")
    get = _graph_getter(connectivity)
    seen_at: dict[tuple[str, str], list[str]] = {}  # (scan, viewpoint) -> the objects visible there
    for (scan, obj), viewpoints in (load_bboxes(bboxes) if bboxes is not None else {}).items():
        for vp in viewpoints:
            seen_at.setdefault((scan, vp), []).append(obj)
    out = []
    for ep in episodes:
        graph = get(ep["scan"])
        r = make_rng(seed, "random_walk", ep["instr_id"])
        if agent == "oracle":
            trajectory = oracle(graph, ep)
        else:
            reference = graph.path(ep["path"][0], goal(graph, ep)) if ep.get("end_panos") else ep["path"]
            steps = len(reference) - 1 if n_steps is None else n_steps
            trajectory = random_walk(graph, ep["path"][0], steps, r, ep.get("heading", 0.0))
        item = {"instr_id": ep["instr_id"], "trajectory": trajectory}
        if "visible_from" in ep or is_reverie_test(ep):
            if bboxes is None:
                raise PanogenError(f"instr_id {ep['instr_id']!r}: a REVERIE episode; give its BBoxes.json (bboxes) "
                                   "so the sanity agent can point at an object")
            here = seen_at.get((ep["scan"], trajectory[-1][0]), [])
            # the test split hides the target: there the oracle points as the random walk does
            item["pred_objid"] = int(ep["objId"]) if agent == "oracle" and "objId" in ep else \
                (int(here[int(r.integers(len(here)))]) if here else -1)
        out.append(item)
    return out


# --------------------------------------------------------------------------- annotation files


def load_episodes(path: str | Path, connectivity_dir: str | Path, bboxes: str | Path | None = None) -> list[dict]:
    """Episodes of one R2R-family, CVDN/NDH or REVERIE file (told apart by their items' keys),
    each item checked against its scan (check_on_graph); a file without items stops. REVERIE's
    targets are looked up in `bboxes` (default: BBoxes.json beside the annotation file)."""
    path = Path(path)
    scans_file = Path(connectivity_dir) / "scans.txt"
    scans = load_scans(scans_file) if scans_file.exists() else None
    raw = _read_items(path)
    ndh, reverie = is_ndh(raw), is_reverie(raw)
    items = load_ndh(path, scans) if ndh else load_r2r(path, scans)
    if not items:
        raise PanogenError(f"{path}: no episodes (an empty list of items); give a non-empty annotation file "
                           "(a small world may join no R4R paths)")
    for i, item in enumerate(items):
        check_on_graph(path, i, item, load_graph(connectivity_dir, item["scan"]))
    if reverie:
        return reverie_episodes(items, load_bboxes(bboxes or path.parent / "BBoxes.json"), str(path))
    return ndh_episodes(items) if ndh else expand_episodes(items)


def _read_items(path: Path) -> list:
    """The file's top-level list, read once to tell its layout (load_r2r / load_ndh validate it)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return []  # the loader reads it again and says what is wrong
    return data if isinstance(data, list) else []


def evaluate_files(predictions_path: str | Path, annotation_paths: Sequence[str | Path],
                   connectivity_dir: str | Path, spl: str = "official",
                   allow_missing: bool = False, bboxes: str | Path | None = None) -> tuple[list[dict], list[dict]]:
    """Score one submission file against several annotation files.

    Returns (one summary per annotation file, with `split` = the file's stem and `file`;
    per-episode rows with `split`).  Each prediction must belong to exactly one of the files."""
    if spl not in SPL_VARIANTS:
        raise PanogenError(f"SPL variant {spl!r} is unknown; use one of {', '.join(SPL_VARIANTS)}")
    per_file, owner = [], {}
    for ann in annotation_paths:
        episodes = load_episodes(ann, connectivity_dir, bboxes)
        for ep in episodes:
            if ep["instr_id"] in owner and owner[ep["instr_id"]] != str(ann):
                raise PanogenError(f"{ann}: instr_id {ep['instr_id']!r} is also in {owner[ep['instr_id']]}; "
                                   "score files whose instr_ids overlap in separate runs")
            owner[ep["instr_id"]] = str(ann)
        per_file.append((Path(ann), episodes))
    all_episodes = {ep["instr_id"]: ep for _, eps in per_file for ep in eps}
    predictions = load_predictions(predictions_path, all_episodes, connectivity_dir)
    by_id = {p["instr_id"]: p for p in predictions}
    summaries, rows = [], []
    for ann, episodes in per_file:
        mine = {ep["instr_id"]: by_id[ep["instr_id"]] for ep in episodes if ep["instr_id"] in by_id}
        if not mine:
            raise PanogenError(f"{ann}: none of its {len(episodes)} episodes is in {predictions_path}; "
                               "predict its episodes or leave the file out")
        missing = [ep["instr_id"] for ep in episodes if ep["instr_id"] not in mine]
        if missing and not allow_missing:
            raise PanogenError(f"{ann}: {len(missing)} of {len(episodes)} episodes have no prediction in "
                               f"{predictions_path} (first: {missing[0]!r}); predict every episode or "
                               "pass --allow-missing")
        scored = score_predictions(list(mine.values()), episodes, connectivity_dir, allow_missing=True)
        split = ann.name[:-5] if ann.name.endswith(".json") else ann.name
        summary = {"split": split, "file": str(ann), **aggregate(scored, spl), "missing": len(missing)}
        summaries.append(summary)
        rows += [{"split": split, **row} for row in scored]
    return summaries, rows


def evaluate_agent(predict_split, annotations: Mapping[str, str | Path], connectivity_dir: str | Path,
                   scores_csv: str | Path, episodes_csv: str | Path, submission_json: str | Path,
                   submission_split: str = "test", spl: str = "official") -> list[dict]:
    """Predict and score one agent on several splits. `predict_split(path, episodes)` returns the
    predictions of one annotation file. Every split but `submission_split` is scored (scores_csv:
    one row per split; episodes_csv: one row per episode); the submission split, whose goals are
    hidden on the real leaderboard, is written as the leaderboard submission instead."""
    import pandas as pd

    summaries, rows = [], []
    submission: list[dict] = []
    for split, path in annotations.items():
        episodes = load_episodes(path, connectivity_dir)  # it stops at a file without items
        predictions = predict_split(path, episodes)
        if split == submission_split:
            submission = predictions
            continue
        scored = score_predictions(predictions, episodes, connectivity_dir)
        summaries.append({"split": split, **aggregate(scored, spl)})
        rows += [{"split": split, **row} for row in scored]
    if not summaries:
        raise PanogenError(f"no split to score besides {submission_split!r}; give a validation split")
    write_submission(submission_json, submission)
    _write_csv(episodes_csv, pd.DataFrame(rows))
    _write_csv(scores_csv, pd.DataFrame(summaries))
    print(format_table(summaries))
    return summaries


def _write_csv(path: str | Path, frame) -> None:
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m panogenpp.eval",
        description="Score a leaderboard-format predictions file ([{instr_id, trajectory: "
                    "[[viewpoint, heading, elevation], ...]}], and pred_objid on REVERIE; DUET's result files, "
                    "a list of viewpoints per action, and CVDN's, inst_idx for instr_id, alike) against R2R-family, "
                    "CVDN/NDH or REVERIE annotations: TL, NE, SR, OSR, SPL, nDTW, SDTW, CLS, GP, and RGS, RGSPL "
                    "on REVERIE (SR etc. in %, distances in metres).")
    ap.add_argument("--predictions", required=True, help="predictions JSON: the R2R submission format, DUET's, CVDN's")
    ap.add_argument("--annotations", required=True, nargs="+", help="R2R-family annotation files (one table line each)")
    ap.add_argument("--connectivity", required=True, help="Matterport3D connectivity folder")
    ap.add_argument("--out", help="write the per-file table to this CSV")
    ap.add_argument("--per-episode", help="write per-episode metrics (fractions, metres) to this CSV")
    ap.add_argument("--spl", choices=SPL_VARIANTS, default="official",
                    help="official: SR*d(s,g)/max(TL,d(s,g)) (R2R eval, default); "
                         "reference: the reference path's length instead of d(s,g) (DUET)")
    ap.add_argument("--bboxes", help="REVERIE: its BBoxes.json (default: BBoxes.json beside each annotation file)")
    ap.add_argument("--allow-missing", action="store_true",
                    help="score only the predicted episodes instead of failing on missing ones")
    args = ap.parse_args(argv)

    def run():
        import pandas as pd

        summaries, rows = evaluate_files(args.predictions, args.annotations, args.connectivity,
                                         spl=args.spl, allow_missing=args.allow_missing, bboxes=args.bboxes)
        print(format_table(summaries))
        if args.out:
            columns = ["split", "file", "n", "missing", *table_columns(summaries), "spl", "OE", "SPL_official",
                       "SPL_reference"]
            _write_csv(args.out, pd.DataFrame(summaries)[columns])
        if args.per_episode:
            _write_csv(args.per_episode, pd.DataFrame(rows))

    exit_on_error(run)


if __name__ == "__main__":
    main()
