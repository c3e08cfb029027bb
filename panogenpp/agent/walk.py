"""The agent loop shared by pre-training, fine-tuning and prediction: observations -> DUET inputs
-> one decision per step, the map growing as DUET's graph memory does (a visited node's embedding
is the mean of its panorama's tokens; an observed node's is the mean of the candidate tokens that
saw it)."""

from __future__ import annotations

import functools

import numpy as np
import torch
import torch.nn.functional as F

from .env import (VIEW_ELEVATIONS, VIEW_HEADINGS, Episode, Features, candidates, expert_next, goal_nodes,
                  start_episode, teacher_next, wrap)
from ..features.objects import BOX_FRAME
from .model import GLOBAL_POS_DIM, LOC_DIM, LOCAL_POS_DIM, OBJECT_TYPE
from .text import encode

DIST_SCALE, STEP_SCALE = 30.0, 10.0  # metres and graph steps -> position feature units (DUET's MAX_DIST, MAX_STEP)


def angle_feats(rel_heading: np.ndarray, rel_elevation: np.ndarray) -> np.ndarray:
    """(N, 4): sin and cos of each relative heading and elevation."""
    return np.stack([np.sin(rel_heading), np.cos(rel_heading), np.sin(rel_elevation), np.cos(rel_elevation)], 1)


def box_feats(sizes: np.ndarray) -> np.ndarray:
    """(N, 3) of box sizes (N, 2) [width, height] in REVERIE's 640 x 480 frame: DUET's height / 480,
    width / 640 and their product (reverie/data_utils.py get_object_feature)."""
    h, w = sizes[:, 1] / BOX_FRAME[1], sizes[:, 0] / BOX_FRAME[0]
    return np.stack([h, w, h * w], 1)


def known_distances(ep: Episode, nodes: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """All-pairs shortest distances over the agent's known graph (Floyd-Warshall on the map), and
    the number of edges along each of those paths."""
    return known_distances_batch([ep], [nodes])[0]


def known_distances_batch(eps: list[Episode], maps: list[list[str]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """known_distances of each walk, the walks' Floyd-Warshall relaxations done together (padded to
    the largest map, where nothing is reachable): the same sums and comparisons in the same order."""
    b, m = len(eps), max(map(len, maps))
    d = np.full((b, m, m), np.inf)
    d[:, np.arange(m), np.arange(m)] = 0.0
    steps = np.zeros_like(d)
    relax = np.zeros((b, m), bool)  # a node with one neighbour is on no shortest path between two others
    for i, (ep, nodes) in enumerate(zip(eps, maps)):
        index = {n: j for j, n in enumerate(nodes)}
        edges = [(index[u], index[v], w) for u, v, w in ep.known.edges(data="weight")]
        if edges:
            u, v, w = map(np.array, zip(*edges))
            d[i, u, v] = d[i, v, u] = w
            steps[i, u, v] = steps[i, v, u] = 1
        relax[i, :len(nodes)] = [ep.known.degree(x) > 1 for x in nodes]
    for k in np.flatnonzero(relax.any(0)):
        through = d[:, :, k:k + 1] + d[:, k:k + 1, :]
        shorter = through < d
        shorter &= relax[:, k, None, None]
        np.copyto(d, through, where=shorter)
        np.copyto(steps, steps[:, :, k:k + 1] + steps[:, k:k + 1, :], where=shorter)
    return [(d[i, :len(nodes), :len(nodes)], steps[i, :len(nodes), :len(nodes)]) for i, nodes in enumerate(maps)]


def position_feats(eps: list[Episode], maps: list[list[str]], path_dist: list[np.ndarray],
                   path_steps: list[np.ndarray]) -> list[np.ndarray]:
    """(N, 7) of each walk: DUET's position of each of its map nodes seen from its current viewpoint
    and heading: the relative heading and elevation (sin, cos; 0 for the current node itself), the
    straight distance, the shortest known path's length and its steps (path_dist, path_steps: from
    the current node). Computed for all walks at once (the same values as one walk at a time)."""
    sizes = [len(nodes) for nodes in maps]
    t = np.stack([ep.graph.positions[x] for ep, nodes in zip(eps, maps) for x in nodes])
    t -= np.repeat(np.stack([ep.graph.positions[ep.current] for ep in eps]), sizes, axis=0)
    flat = np.hypot(t[:, 0], t[:, 1])
    here = np.array([x == ep.current for ep, nodes in zip(eps, maps) for x in nodes])
    heading = np.repeat([ep.headings[-1] for ep in eps], sizes)
    rel_heading = np.where(here, 0.0, wrap(np.arctan2(t[:, 0], t[:, 1]) - heading))
    rel_elevation = np.where(here, 0.0, np.arctan2(t[:, 2], flat))
    out = np.column_stack([angle_feats(rel_heading, rel_elevation), np.linalg.norm(t, axis=1) / DIST_SCALE,
                           np.concatenate(path_dist) / DIST_SCALE, np.concatenate(path_steps) / STEP_SCALE])
    return np.split(out, np.cumsum(sizes)[:-1])


@functools.lru_cache(maxsize=None)
def pano_layout(graph, viewpoint: str) -> dict:
    """What observe draws from the graph alone (cached: graphs are static): the views in token order
    (each candidate's view, then every view no candidate uses), their absolute headings and
    elevations (a candidate's own angle), token types and candidate nodes."""
    cands = candidates(graph, viewpoint)
    used = [c.view_index for c in cands]
    rest = [ix for ix in range(36) if ix not in set(used)]
    elevations = np.concatenate([[c.elevation for c in cands], VIEW_ELEVATIONS[rest]])
    return {"used": used, "rest": rest, "views": used + rest, "nodes": [c.viewpoint for c in cands],
            "types": [1] * len(used) + [0] * len(rest),
            "headings": np.concatenate([[c.heading for c in cands], VIEW_HEADINGS[rest]]),
            "sin_cos_elevation": (np.sin(elevations), np.cos(elevations))}


def view_loc(lay: dict, heading: float) -> np.ndarray:
    """(N, LOC_DIM) float32 location features of a panorama's views (pano_layout) seen at `heading`:
    angle_feats of the relative heading and elevation, then the box features 1, 1, 1."""
    rel = wrap(lay["headings"] - heading)
    loc = np.ones((len(rel), LOC_DIM), np.float32)
    loc[:, 0], loc[:, 1], (loc[:, 2], loc[:, 3]) = np.sin(rel), np.cos(rel), lay["sin_cos_elevation"]
    return loc


def draws_dropout(model: torch.nn.Module) -> bool:
    """Whether training `model` draws dropout masks anywhere (BERT's own layers included)."""
    return any(isinstance(m, torch.nn.Dropout) and m.p > 0 or isinstance(m, torch.nn.MultiheadAttention) and m.dropout
               for m in model.modules())


class TokenBank:
    """The panorama tokens one batch of walks encoded, step after step, as rows of one tensor: a
    map node's embedding is a mean of bank rows (Episode.memory), so each step gathers every node
    at once instead of a tensor operation per node (fewer autograd nodes). Each panorama's mean over
    its views (a visited node's embedding) is banked too, as one row computed once, not gathered
    again from its views at every later step."""

    def __init__(self):
        self.parts, self.size, self.mean = [], 0, {}  # mean: a panorama's first row -> its views' mean row

    def add(self, out: torch.Tensor, n_views: list[int]) -> list[int]:
        """Bank (N, V, H) tokens, the first n_views[i] of panorama i its views; returns each panorama's
        first row."""
        n, v, h = out.shape
        weights = np.zeros((n, 1, v), np.float32)
        for i, k in enumerate(n_views):
            weights[i, 0, :k] = 1.0 / k
        means = torch.bmm(torch.from_numpy(weights).to(out.device), out).view(n, h)
        self.parts += [out.reshape(n * v, h), means]
        first = [self.size + i * v for i in range(n)]
        self.mean.update((row, self.size + n * v + i) for i, row in enumerate(first))
        self.size += n * v + n
        return first

    def rows(self) -> torch.Tensor:
        return torch.cat(self.parts)


class Agent:
    def __init__(self, model, tokenizer, features: Features, graphs: dict, max_text: int, max_steps: int,
                 device: str = "cpu", *, max_objects: int):
        self.model, self.tokenizer, self.features = model, tokenizer, features
        self.graphs, self.max_text, self.max_steps, self.device = graphs, max_text, max_steps, torch.device(device)
        self.max_objects = max_objects  # REVERIE: DUET keeps the first max_objects of a viewpoint's objects
        self.feat_dropout = 0.0  # on the view features while the model trains (fine-tuning sets DUET's)

    # -- observations
    def observe(self, ep: Episode, step: int, iteration: int) -> dict:
        """The current panorama as DUET's view tokens: one per candidate (its view's feature, its
        own angle), then every view no candidate uses; each token's location features (LOC_DIM):
        its angle features, then the box features, 1, 1, 1 on a view as DUET's agents give them."""
        pano, cand_feats, targets, name = self.features.observe(ep.scan, ep.current, ep.instr_id, step, iteration)
        heading = ep.headings[-1]
        lay = pano_layout(ep.graph, ep.current)
        views = lay["views"]
        feats = pano[views] if cand_feats is pano else np.concatenate([cand_feats[lay["used"]], pano[lay["rest"]]])
        ob = {"feats": feats, "types": lay["types"], "views": views, "nodes": lay["nodes"], "n_views": len(views),
              "set": name,
              "loc": view_loc(lay, heading),
              "targets": None if targets is None else targets[views]}
        if self.features.objects is not None:  # REVERIE: the objects follow the views
            feats, ids, directions, sizes = (x[:self.max_objects]
                                             for x in self.features.objects_at(ep.scan, ep.current, name))
            loc = np.column_stack([angle_feats(wrap(directions[:, 0] - heading), directions[:, 1]), box_feats(sizes)])
            ob.update(feats=np.concatenate([ob["feats"], feats]), types=ob["types"] + [OBJECT_TYPE] * len(ids),
                      loc=np.concatenate([ob["loc"], loc.astype(np.float32)]), objects=[int(x) for x in ids])
        return ob

    def encode_batch(self, obs: list[dict], masks: list[np.ndarray] | None = None) -> torch.Tensor:
        """(N, V, H): the panoramas' tokens, padded to the longest (padding rows are not zero)."""
        n, v = len(obs), max(len(o["types"]) for o in obs)
        # built in numpy (cheap row writes), then moved once
        feats = np.zeros((n, v, obs[0]["feats"].shape[1]), np.float32)
        loc, types = np.zeros((n, v, LOC_DIM), np.float32), np.zeros((n, v), np.int64)
        pad = np.ones((n, v), bool)
        for i, o in enumerate(obs):
            k = len(o["types"])
            feats[i, :k], loc[i, :k], types[i, :k], pad[i, :k] = o["feats"], o["loc"], o["types"], False
            if masks is not None and masks[i] is not None:  # MRM: masked views are zeroed (never objects)
                feats[i, :len(masks[i])][masks[i]] = 0.0
        d = self.device
        feats = torch.from_numpy(feats).to(d)
        if self.feat_dropout and self.model.training:
            feats = F.dropout(feats, self.feat_dropout)
        return self.model.encode_panorama(feats, torch.from_numpy(loc).to(d), torch.from_numpy(types).to(d),
                                          torch.from_numpy(pad).to(d))

    def encode_panos(self, obs: list[dict], masks: list[np.ndarray] | None = None) -> list[torch.Tensor]:
        """Each panorama's tokens, (its token count, H)."""
        out = self.encode_batch(obs, masks)
        return [out[i, :len(o["types"])] for i, o in enumerate(obs)]

    def encode_once(self, eps: list[Episode], obs: list[dict], bank: TokenBank, encoded: dict) -> list[int]:
        """Each panorama's first bank row, encoding only those not seen before in this rollout from the
        same place, heading and set (`encoded`: (scan, viewpoint, heading, set) -> row, updated). Only
        where no dropout is drawn: the same inputs then give the same tokens."""
        seen = [(ep.scan, ep.current, ep.headings[-1], ob["set"]) for ep, ob in zip(eps, obs)]
        fresh: dict = {}
        for j, key in enumerate(seen):
            if key not in encoded:
                fresh.setdefault(key, j)
        if fresh:
            new = [obs[j] for j in fresh.values()]
            encoded.update(zip(fresh, bank.add(self.encode_batch(new), [o["n_views"] for o in new])))
        return [encoded[key] for key in seen]

    @staticmethod
    def update_map(ep: Episode, ob: dict, bank: TokenBank, base: int) -> None:
        """Record which bank rows make each node's embedding; `base`: the bank row of the panorama's
        first token. A visited node is rewritten with the mean of its panorama's view tokens
        (objects left out: the bank's mean row), an unvisited one is the mean of the candidate tokens
        that saw it."""
        ep.memory[ep.current] = [bank.mean[base]]
        for k, node in enumerate(ob["nodes"]):
            if node not in ep.visited:
                ep.memory.setdefault(node, []).append(base + k)

    # -- one step's DUET inputs
    def step_inputs(self, eps: list[Episode], obs: list[dict], bank: TokenBank, bases: list[int]):
        """DUET's global and local inputs of each walk at its current panorama obs[i], whose first
        token is bank row bases[i]."""
        rows = bank.rows()
        h = rows.shape[-1]
        maps = [ep.map_nodes() for ep in eps]
        b, m, k = len(eps), 1 + max(map(len, maps)), 1 + max(len(o["types"]) for o in obs)
        # built in numpy (cheap item writes), then moved once
        g = {"steps": np.zeros((b, m), np.int64), "pos": np.zeros((b, m, GLOBAL_POS_DIM), np.float32),
             "pad": np.ones((b, m), bool), "visited": np.zeros((b, m), bool)}
        dists = np.zeros((b, m, m))
        # DUET's local positions: the start seen from here on every token, then the candidate's own
        l = {"pos": np.zeros((b, k, LOCAL_POS_DIM), np.float32), "pad": np.ones((b, k), bool),
             "cand": np.zeros((b, k), bool), "node": np.zeros((b, k), np.int64)}
        # every node's and token's embedding gathered from the bank at once (row 0, the stop, stays zero)
        node_at, node_from, counts = [], [], np.ones((b, m), np.float32)
        token_at, token_from = [], []
        known = known_distances_batch(eps, maps)
        heres = [nodes.index(ep.current) for ep, nodes in zip(eps, maps)]
        positions = position_feats(eps, maps, [d[j] for (d, _), j in zip(known, heres)],
                                   [st[j] for (_, st), j in zip(known, heres)])
        for i, (ep, ob, base, nodes, (dist, _), pos) in enumerate(zip(eps, obs, bases, maps, known, positions)):
            n, v = len(nodes), len(ep.visited)
            for j, x in enumerate(nodes):  # a node's embedding: the mean of what saw it
                rows_of = ep.memory[x]
                node_at += [i * m + 1 + j] * len(rows_of)
                node_from += rows_of
                counts[i, 1 + j] = len(rows_of)
            token_at += range(i * k + 1, i * k + 1 + len(ob["types"]))
            token_from += range(base, base + len(ob["types"]))
            g["pos"][i, 1:n + 1] = pos
            dists[i, 1:n + 1, 1:n + 1] = dist
            g["pad"][i, :n + 1] = False
            # the map lists the visited nodes first, in visit order: their steps are 1, 2, ...
            g["visited"][i, 1:v + 1] = True
            g["steps"][i, 1:v + 1] = np.minimum(np.arange(1, v + 1), self.max_steps + 1)
            c = len(ob["nodes"])
            l["pad"][i, :len(ob["types"]) + 1] = False
            l["pos"][i, :len(ob["types"]) + 1, :GLOBAL_POS_DIM] = pos[nodes.index(ep.path[0])]
            l["cand"][i, :c + 1] = True
            index = {x: j for j, x in enumerate(nodes)}
            at = [index[node] for node in ob["nodes"]]
            l["node"][i, 1:c + 1] = np.add(at, 1)
            l["pos"][i, 1:c + 1, GLOBAL_POS_DIM:] = pos[at]
            if "objects" in ob:
                l.setdefault("obj", np.zeros((b, k), bool))[i, 1 + ob["n_views"]:1 + len(ob["types"])] = True
        g["dists"] = (dists / DIST_SCALE).astype(np.float32)
        g = {name: torch.from_numpy(x).to(self.device) for name, x in g.items()}
        l = {name: torch.from_numpy(x).to(self.device) for name, x in l.items()}
        # nodes then tokens in one gather: each gather's backward writes a zero tensor of the whole bank
        at = np.concatenate([np.asarray(node_at, np.int64), b * m + np.asarray(token_at, np.int64)])
        src = np.asarray(node_from + token_from, np.int64)  # index lists through numpy: torch.tensor of a list is slow
        at, src = (torch.from_numpy(x).to(rows.device) for x in (at, src))
        nodes, tokens = rows.new_zeros(b * (m + k), h).index_add(0, at, rows[src]).split([b * m, b * k])
        g["nodes"] = nodes.view(b, m, h) / torch.from_numpy(counts).to(self.device)[..., None]
        l["tokens"] = tokens.view(b, k, h)
        return g, l, maps

    # -- whole episodes
    def text(self, episodes: list[dict]):
        """(input_ids, attention_mask) on the CPU."""
        return encode(self.tokenizer, [e["instruction"] for e in episodes], self.max_text,
                      keep_end=all("dialog_history" in e for e in episodes))  # CVDN: the latest turns

    def rollout(self, episodes: list[dict], mode: str, iteration: int = 0, generator=None):
        """mode 'teacher' (follow the annotated path: env.teacher_next), 'sample' (sample from the
        fused logits, the demonstrator's choice the target, a forced stop at the goal) or 'greedy'
        (argmax, no loss).  Returns (loss summed over steps, averaged over episodes; None when
        greedy) and the finished Episodes.  At most max_steps - 1 moves: DUET stops every walk at
        t == max_action_len - 1 (its r2r/agent.py rollout)."""
        losses, walks = self.rollouts(episodes, (mode,), iteration, generator)
        return losses[0], walks[0]

    def rollouts(self, episodes: list[dict], modes: tuple[str, ...], iteration: int = 0, generator=None):
        """One rollout of `episodes` per mode (see rollout), walked side by side in one batch: each
        walk sees what it would alone (its own text encoding, dropout drawn per row), the model
        runs once per step for all of them.  `generator` draws the sampled actions, in the order of
        the sampled walks still going, as a rollout of that mode alone draws them (at most one
        'sample' mode).  Returns ([loss per mode], [the finished Episodes per mode])."""
        n = len(episodes)
        rows = list(episodes) * len(modes)
        mode_of = [m for m in modes for _ in episodes]
        # Twins: one episode's walks in two modes that have walked the same way so far see the same inputs, so
        # where no dropout draws each row its own masks they are computed once, and each episode's text and each
        # panorama (a place seen at one heading in one set) too
        share = not (self.model.training and (self.feat_dropout or draws_dropout(self.model)))
        ids, mask = (x.to(self.device) for x in self.text(episodes))
        if not share:
            ids, mask = ids.repeat(len(modes), 1), mask.repeat(len(modes), 1)
        txt, txt_pad = self.model.encode_text(ids, mask), mask == 0
        keys = self.model.text_keys(txt, txt_pad)  # once a rollout; each step takes its walks' rows
        eps = [start_episode(self.graphs[e["scan"]], e) for e in rows]
        goals = [goal_nodes(e) for e in rows]
        losses = [None if m == "greedy" else torch.zeros((), device=self.device) for m in modes]
        bank, encoded = TokenBank(), {}  # encoded: see encode_once
        for t in range(self.max_steps):  # DUET's max_action_len: decision max_steps - 1 is a forced stop
            active = [i for i, e in enumerate(eps) if not e.stopped]
            if not active:
                break
            own, twin, slot = [], [], {}  # the walks computed; each active walk's position among them
            for i in active:
                key = (i % n, tuple(eps[i].path)) if share else i
                if key not in slot:
                    slot[key] = len(own)
                    own.append(i)
                twin.append(slot[key])
            obs = [self.observe(eps[i], t, iteration) for i in own]
            bases = self.encode_once([eps[i] for i in own], obs, bank, encoded) if share else bank.add(
                self.encode_batch(obs), [o["n_views"] for o in obs])
            for i, j in zip(active, twin):
                self.update_map(eps[i], obs[j], bank, bases[j])
                if i != own[j]:  # its twin's observation is the walk's own
                    self.features.count(obs[j]["set"])
            g, l, maps = self.step_inputs([eps[i] for i in own], obs, bank, bases)
            text_rows = [i % n for i in own] if share else own
            if text_rows != list(range(len(ids))):  # the rows of the walks still going
                at = torch.tensor(text_rows, device=self.device)
                res = self.model(None, None, g, l, (keys[0][:, :, at], keys[1][at]), every_token=False)
            else:
                res = self.model(None, None, g, l, keys, every_token=False)
            if len(own) < len(active):  # a twin's outputs are the walk's
                at = torch.tensor(twin, device=self.device)
                res = {name: res[name][at] for name in ("fused", "og") if name in res}  # what a rollout reads
                obs, maps = [obs[j] for j in twin], [maps[j] for j in twin]
            logits = res["fused"]
            if "og" in res:
                self.ground([eps[i] for i in active], obs, res["og"])
            action = logits.argmax(-1)
            for k, mode in enumerate(modes):
                js = [j for j, i in enumerate(active) if i // n == k]  # this mode's walks among the active
                if mode == "greedy" or not js:
                    continue
                here = [active[j] for j in js]
                experts = [teacher_next(self.graphs[eps[i].scan], eps[i], rows[i]["path"], t, goals[i])
                           if mode == "teacher"
                           else expert_next(self.graphs[eps[i].scan], eps[i], goals[i]) for i in here]
                target = torch.tensor([0 if x is None else maps[j].index(x) + 1 for j, x in zip(js, experts)],
                                      device=self.device)
                sel = torch.tensor(js, device=self.device)
                losses[k] = losses[k] + F.cross_entropy(logits[sel], target, reduction="sum") / n
                if "og" in res:  # grounding is taught where the target is seen (DUET's gt_end_vps)
                    losses[k] = losses[k] + self.grounding_loss(
                        [rows[i] for i in here], [eps[i] for i in here], [obs[j] for j in js], res["og"][sel],
                        goals=[rows[i]["visible_from"] for i in here]) / n
                if mode == "teacher":
                    action[sel] = target
                else:  # over these walks' own map width: multinomial's draws depend on the column count
                    width = 1 + max(len(maps[j]) for j in js)
                    action[sel] = torch.multinomial(torch.softmax(logits[sel, :width].detach(), -1), 1,
                                                    generator=generator).squeeze(1)
            stop_prob = torch.softmax(logits.detach(), -1)[:, 0].tolist()
            for j, (i, a) in enumerate(zip(active, action.tolist())):
                ep = eps[i]
                ep.stop_scores[ep.current] = stop_prob[j]
                # as in DUET, a sampled training walk stops at its goal: past it the demonstrator
                # could only lead away (a visited node is no action), teaching the agent not to stop there
                forced = mode_of[i] == "sample" and ep.current in goals[i]
                if a == 0 or forced or t == self.max_steps - 1:
                    # DUET stops at the visited node with the highest stop probability
                    ep.move(max(ep.stop_scores, key=ep.stop_scores.get))
                    ep.stopped = True
                else:
                    ep.move(maps[j][a - 1])
        return losses, [eps[k * n:(k + 1) * n] for k in range(len(modes))]

    @staticmethod
    def ground(eps: list[Episode], obs: list[dict], og: torch.Tensor) -> None:
        """Record at each current node the object its grounding logits point at (DUET: the answer
        is the one recorded at the node it stops at)."""
        best = og.detach().argmax(-1)
        for ep, ob, j in zip(eps, obs, best.tolist()):
            if ob["objects"]:
                ep.grounded[ep.current] = ob["objects"][j - 1 - ob["n_views"]]

    def grounding_loss(self, episodes: list[dict], eps: list[Episode], obs: list[dict], og: torch.Tensor,
                       goals: list[list[str]]) -> torch.Tensor:
        """Summed CE of the grounding logits toward the target object, at the steps where the agent
        stands where the target is seen (one of `goals`) and it is among the objects there (DUET's
        _teacher_object); other rows are left out (their logits may all be -inf)."""
        rows, targets = [], []
        for j, (e, ep, ob) in enumerate(zip(episodes, eps, obs)):
            if ep.current in goals[j] and int(e["objId"]) in ob["objects"]:
                rows.append(j)
                targets.append(1 + ob["n_views"] + ob["objects"].index(int(e["objId"])))
        if not rows:
            return og.new_zeros(())
        return F.cross_entropy(og[rows], torch.tensor(targets, device=og.device), reduction="sum")

    def history(self, episodes: list[dict], ts: list[int], iteration: int, mrm_masks=None):
        """Walk each episode's reference path to its point ts[i] (the teacher's history) and
        return the DUET inputs there: (g, l, maps, eps, current observations).  mrm_masks[i]
        masks view tokens of the current panorama (None: no masking)."""
        eps = [start_episode(self.graphs[e["scan"]], e) for e in episodes]
        last, bank = [None] * len(eps), TokenBank()
        for t in range(max(ts) + 1):
            active = [i for i in range(len(eps)) if t <= ts[i]]
            obs = [self.observe(eps[i], t, iteration) for i in active]
            masks = None if mrm_masks is None else [mrm_masks[i] if t == ts[i] else None for i in active]
            bases = bank.add(self.encode_batch(obs, masks), [o["n_views"] for o in obs])
            for i, ob, base in zip(active, obs, bases):
                self.update_map(eps[i], ob, bank, base)
                if t == ts[i]:
                    last[i] = (ob, base)
                else:
                    eps[i].move(episodes[i]["path"][t + 1])
        g, l, maps = self.step_inputs(eps, [x[0] for x in last], bank, [x[1] for x in last])
        return g, l, maps, eps, [x[0] for x in last]
