"""The agent loop shared by pre-training, fine-tuning and prediction: observations -> DUET inputs
-> one decision per step, the map growing as DUET's graph memory does (a visited node's embedding
is the mean of its panorama's tokens; an observed node's is the mean of the candidate tokens that
saw it)."""

from __future__ import annotations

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
    index = {n: i for i, n in enumerate(nodes)}
    n = len(nodes)
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0.0)
    steps = np.zeros_like(d)
    edges = [(index[u], index[v], w) for u, v, w in ep.known.edges(data="weight")]
    if edges:
        u, v, w = map(np.array, zip(*edges))
        d[u, v] = d[v, u] = w
        steps[u, v] = steps[v, u] = 1
    # a node with one neighbour is on no shortest path between two others: only the rest relax
    for k in (index[x] for x in nodes if ep.known.degree(x) > 1):
        through = d[:, k:k + 1] + d[k:k + 1, :]
        shorter = through < d
        d = np.where(shorter, through, d)
        steps = np.where(shorter, steps[:, k:k + 1] + steps[k:k + 1, :], steps)
    return d, steps


def position_feats(ep: Episode, nodes: list[str], heading: float, path_dist: np.ndarray,
                   path_steps: np.ndarray) -> np.ndarray:
    """(N, 7): DUET's position of each of `nodes` seen from the current viewpoint: the relative
    heading and elevation (sin, cos; 0 for the current node itself), the straight distance, the
    shortest known path's length and its steps (path_dist, path_steps: from the current node)."""
    t = np.stack([ep.graph.positions[x] for x in nodes]) - ep.graph.positions[ep.current]
    flat = np.hypot(t[:, 0], t[:, 1])
    here = np.array([x == ep.current for x in nodes])
    rel_heading = np.where(here, 0.0, wrap(np.arctan2(t[:, 0], t[:, 1]) - heading))
    rel_elevation = np.where(here, 0.0, np.arctan2(t[:, 2], flat))
    return np.column_stack([angle_feats(rel_heading, rel_elevation), np.linalg.norm(t, axis=1) / DIST_SCALE,
                            path_dist / DIST_SCALE, path_steps / STEP_SCALE])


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
        cands = candidates(ep.graph, ep.current)
        used = [c.view_index for c in cands]
        rest = [ix for ix in range(36) if ix not in set(used)]
        views = used + rest
        headings = np.concatenate([[c.heading for c in cands], VIEW_HEADINGS[rest]])
        elevations = np.concatenate([[c.elevation for c in cands], VIEW_ELEVATIONS[rest]])
        ob = {"feats": np.concatenate([cand_feats[used], pano[rest]]),
              "loc": np.column_stack([angle_feats(wrap(headings - heading), elevations),
                                      np.ones((len(views), 3))]).astype(np.float32),
              "types": [1] * len(used) + [0] * len(rest), "views": views, "nodes": [c.viewpoint for c in cands],
              "targets": None if targets is None else targets[views], "n_views": len(views)}
        if self.features.objects is not None:  # REVERIE: the objects follow the views
            feats, ids, directions, sizes = (x[:self.max_objects]
                                             for x in self.features.objects_at(ep.scan, ep.current, name))
            loc = np.column_stack([angle_feats(wrap(directions[:, 0] - heading), directions[:, 1]), box_feats(sizes)])
            ob.update(feats=np.concatenate([ob["feats"], feats]), types=ob["types"] + [OBJECT_TYPE] * len(ids),
                      loc=np.concatenate([ob["loc"], loc.astype(np.float32)]), objects=[int(x) for x in ids])
        return ob

    def encode_panos(self, obs: list[dict], masks: list[np.ndarray] | None = None) -> list[torch.Tensor]:
        n, v = len(obs), max(len(o["types"]) for o in obs)
        feats = torch.zeros(n, v, obs[0]["feats"].shape[1])
        loc, types = torch.zeros(n, v, LOC_DIM), torch.zeros(n, v, dtype=torch.long)
        pad = torch.ones(n, v, dtype=torch.bool)
        for i, o in enumerate(obs):
            k = len(o["types"])
            f = torch.from_numpy(o["feats"])
            if masks is not None and masks[i] is not None:  # MRM: masked views are zeroed (never objects)
                m = np.zeros(k, bool)
                m[:len(masks[i])] = masks[i]
                f = f.masked_fill(torch.from_numpy(m)[:, None], 0.0)
            feats[i, :k], loc[i, :k] = f, torch.from_numpy(o["loc"])
            types[i, :k], pad[i, :k] = torch.tensor(o["types"]), False
        d = self.device  # inputs are built on the CPU, then moved once
        feats = feats.to(d)
        if self.feat_dropout and self.model.training:
            feats = F.dropout(feats, self.feat_dropout)
        out = self.model.encode_panorama(feats, loc.to(d), types.to(d), pad.to(d))
        return [out[i, :len(o["types"])] for i, o in enumerate(obs)]

    @staticmethod
    def update_map(ep: Episode, ob: dict, out: torch.Tensor) -> None:
        # a visited node is rewritten with the mean of its panorama's view tokens (objects left out)
        ep.memory[ep.current] = (out[:ob["n_views"]].mean(0), 1)
        for k, node in enumerate(ob["nodes"]):
            if node not in ep.visited:
                s, c = ep.memory.get(node, (0.0, 0))
                ep.memory[node] = (s + out[k], c + 1)

    # -- one step's DUET inputs
    def step_inputs(self, eps: list[Episode], obs: list[dict], outs: list[torch.Tensor]):
        h = outs[0].shape[-1]
        maps = [ep.map_nodes() for ep in eps]
        b, m, k = len(eps), 1 + max(map(len, maps)), 1 + max(len(o["types"]) for o in obs)
        # built in numpy (cheap item writes), then moved once
        g = {"steps": np.zeros((b, m), np.int64), "pos": np.zeros((b, m, GLOBAL_POS_DIM), np.float32),
             "dists": np.zeros((b, m, m), np.float32), "pad": np.ones((b, m), bool),
             "visited": np.zeros((b, m), bool)}
        # DUET's local positions: the start seen from here on every token, then the candidate's own
        l = {"pos": np.zeros((b, k, LOCAL_POS_DIM), np.float32), "pad": np.ones((b, k), bool),
             "cand": np.zeros((b, k), bool), "node": np.zeros((b, k), np.int64)}
        nodes_rows, token_rows = [], []
        for i, (ep, ob, out, nodes) in enumerate(zip(eps, obs, outs, maps)):
            n = len(nodes)
            sums, counts = zip(*(ep.memory[x] for x in nodes))  # a node's embedding: the mean of what saw it
            nodes_rows.append(torch.cat([out.new_zeros(1, h), torch.stack(sums) / out.new_tensor(counts)[:, None]]))
            token_rows.append(torch.cat([out.new_zeros(1, h), out]))
            dist, steps = known_distances(ep, nodes)
            here = nodes.index(ep.current)
            pos = position_feats(ep, nodes, ep.headings[-1], dist[here], steps[here])
            g["pos"][i, 1:n + 1] = pos
            g["dists"][i, 1:n + 1, 1:n + 1] = dist / DIST_SCALE
            g["pad"][i, :n + 1] = False
            g["visited"][i, 1:n + 1] = [x in ep.visited for x in nodes]
            g["steps"][i, 1:n + 1] = [min(ep.visited.get(x, 0), self.max_steps + 1) for x in nodes]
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
        g = {name: torch.from_numpy(x).to(self.device) for name, x in g.items()}
        l = {name: torch.from_numpy(x).to(self.device) for name, x in l.items()}
        g["nodes"] = torch.nn.utils.rnn.pad_sequence(nodes_rows, batch_first=True)
        l["tokens"] = torch.nn.utils.rnn.pad_sequence(token_rows, batch_first=True)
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
        ids, mask = (x.to(self.device) for x in self.text(episodes))
        txt, txt_pad = self.model.encode_text(ids, mask), mask == 0
        eps = [start_episode(self.graphs[e["scan"]], e) for e in episodes]
        goals = [goal_nodes(e) for e in episodes]
        loss = torch.zeros((), device=self.device)
        for t in range(self.max_steps):  # DUET's max_action_len: decision max_steps - 1 is a forced stop
            active = [i for i, e in enumerate(eps) if not e.stopped]
            if not active:
                break
            obs = [self.observe(eps[i], t, iteration) for i in active]
            outs = self.encode_panos(obs)
            for i, ob, out in zip(active, obs, outs):
                self.update_map(eps[i], ob, out)
            g, l, maps = self.step_inputs([eps[i] for i in active], obs, outs)
            res = self.model(txt[active], txt_pad[active], g, l)
            logits = res["fused"]
            if "og" in res:
                self.ground([eps[i] for i in active], obs, res["og"])
            if mode != "greedy":
                experts = [teacher_next(self.graphs[eps[i].scan], eps[i], episodes[i]["path"], t, goals[i])
                           if mode == "teacher"
                           else expert_next(self.graphs[eps[i].scan], eps[i], goals[i]) for i in active]
                target = torch.tensor([0 if x is None else maps[j].index(x) + 1 for j, x in enumerate(experts)],
                                      device=self.device)
                loss = loss + F.cross_entropy(logits, target, reduction="sum") / len(episodes)
                if "og" in res:  # grounding is taught where the target is seen (DUET's gt_end_vps)
                    loss = loss + self.grounding_loss([episodes[i] for i in active], [eps[i] for i in active], obs,
                                                      res["og"], goals=[episodes[i]["visible_from"] for i in active]) \
                        / len(episodes)
            if mode == "teacher":
                action = target
            elif mode == "sample":
                action = torch.multinomial(torch.softmax(logits.detach(), -1), 1, generator=generator).squeeze(1)
            else:
                action = logits.argmax(-1)
            stop_prob = torch.softmax(logits.detach(), -1)[:, 0]
            for j, i in enumerate(active):
                ep, a = eps[i], int(action[j])
                ep.stop_scores[ep.current] = float(stop_prob[j])
                # as in DUET, a sampled training walk stops at its goal: past it the demonstrator
                # could only lead away (a visited node is no action), teaching the agent not to stop there
                forced = mode == "sample" and ep.current in goals[i]
                if a == 0 or forced or t == self.max_steps - 1:
                    # DUET stops at the visited node with the highest stop probability
                    ep.move(max(ep.stop_scores, key=ep.stop_scores.get))
                    ep.stopped = True
                else:
                    ep.move(maps[j][a - 1])
        return (None if mode == "greedy" else loss), eps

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
        last = [None] * len(eps)
        for t in range(max(ts) + 1):
            active = [i for i in range(len(eps)) if t <= ts[i]]
            obs = [self.observe(eps[i], t, iteration) for i in active]
            masks = None if mrm_masks is None else [mrm_masks[i] if t == ts[i] else None for i in active]
            outs = self.encode_panos(obs, masks)
            for i, ob, out in zip(active, obs, outs):
                self.update_map(eps[i], ob, out)
                if t == ts[i]:
                    last[i] = (ob, out)
                else:
                    eps[i].move(episodes[i]["path"][t + 1])
        g, l, maps = self.step_inputs(eps, [x[0] for x in last], [x[1] for x in last])
        return g, l, maps, eps, [x[0] for x in last]
