"""DUET pre-training (Algorithm 2, lines 1-7): MLM, MRM and SAP, one task per batch drawn by the
configured ratios (DUET's task mixing), over the original and the generated environments.

Each task sees a walked history (the nodes visited, as the agent's map holds them), as DUET's
pre-training draws them:
* MLM: the whole path; 15% of the instruction's tokens (never special or padding), 80% [MASK],
  10% a random token, 10% kept; predicted from text states that attend to the map.
* MRM: the whole path with probability pretrain.mrm_whole_path, else the path up to a node before
  its end, drawn uniformly (DUET's MrcDataset: R2R's end_vp_pos_ratio 0.2, REVERIE's 1); 15% of the
  last panorama's view tokens (at least one) zeroed; the local
  branch's outputs there predict the region classes: KL(softmax(target logits) || prediction),
  or the view features by regression when the feature file has no logits.
* SAP: per episode one of DUET's three samples, by the ratios of pretrain.sap_samples (DUET's
  SapDataset: 0.2 / 0.4 / 0.4): `full`, the whole path (target: stop); `prefix`, the path up to a
  node before its end, drawn uniformly (target: the path's next node); `off_path`, by
  pretrain.sap_off_path: `prefix` again (DUET's R2RTextPathData, whose neg_others is a prefix:
  R2R's pre-training draws 0.2 full, 0.8 prefixes) or `walk`, the shortest walk from the start to
  a node off the path (DUET's ReverieTextPathData; target: the pseudo interactive demonstrator's
  choice toward the goal, globally the unvisited map node j minimising d(current, j) + d(j, goal),
  locally the candidate doing so).  REVERIE's draws and targets are its ReverieTextPathData's: the
  ends are the viewpoints that see the target (`full`), path nodes that do not (`prefix`) and nodes
  that are neither (`off_path`), and every target is the demonstrator's toward those viewpoints
  (sap_samples, sap_targets).  CE on the global, local and fused logits, the first two
  scaled by the fusion weight as DUET's pretrain_cmt.py forward_sap scales them (model.py).
* OG (REVERIE, where the agent has object features): the whole path; CE of the object-grounding
  logits at its end toward the target object (DUET's object grounding task).  Without objects the
  task is left out of the draw, so R2R's batches are those of mlm/mrm/sap alone.

R2R's pre-training (no objects) also reads pretrain.extra_instructions, files in DUET's pre-training
layout (agent/extra.py: PREVALENT's augmented instructions in DUET's r2r_pretrain.json).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import PanogenError
from ..seeding import rng
from ..io import run_fingerprint
from ..mp3d import load_graph
from .env import Features, expert_next, token_count
from .extra import load_extra_instructions
from .text import load_tokenizer
from .training import build_agent, episodes_and_graphs, run_config, save_state, train

TASKS = ("mlm", "mrm", "sap", "og")


def mask_tokens(ids: torch.Tensor, attention: torch.Tensor, tokenizer, r: np.random.Generator, prob=0.15):
    """BERT masking: (inputs, labels) with labels -100 wherever a token is not masked."""
    ids = ids.clone()
    specials = set(tokenizer.all_special_ids)  # the tokenizer builds that list anew at each access
    special = torch.tensor([[t in specials for t in row] for row in ids.tolist()])
    eligible = (attention == 1) & ~special
    pick = torch.from_numpy(r.random(ids.shape) < prob) & eligible
    for i in range(len(ids)):  # at least one masked token per instruction
        if not pick[i].any() and eligible[i].any():
            pick[i, int(r.choice(np.flatnonzero(eligible[i].numpy())))] = True
    labels = torch.where(pick, ids, torch.full_like(ids, -100))
    u = torch.from_numpy(r.random(ids.shape))
    normal = [t for t in range(len(tokenizer)) if t not in specials]
    random_ids = torch.from_numpy(np.asarray(normal)[r.integers(len(normal), size=ids.shape)])
    ids[pick & (u < 0.8)] = tokenizer.mask_token_id
    swap = pick & (u >= 0.8) & (u < 0.9)
    ids[swap] = random_ids[swap]
    return ids, labels


def view_mask(n: int, r: np.random.Generator, prob=0.15) -> np.ndarray:
    mask = r.random(n) < prob
    if not mask.any():
        mask[int(r.integers(n))] = True
    return mask


SAP_SAMPLES = ("full", "prefix", "off_path")
OFF_PATH = ("prefix", "walk")  # what an off_path draw is (pretrain.sap_off_path)


def sap_goals(e: dict) -> list[str]:
    """Where SAP's demonstrator heads: REVERIE's viewpoints that see the target (visible_from, DUET's
    pos_vps), R2R's path end."""
    return list(e.get("visible_from") or [e["path"][-1]])


def sap_samples(batch: list[dict], graphs: dict, ratios: dict, r: np.random.Generator, off_path: str):
    """One SAP sample per episode (see the module docstring): (walks, ts, kinds), where walks[i]
    is the episode with `path` the walk to be replayed and ts[i] its last step.  off_path "prefix"
    makes an off_path draw a prefix (DUET's R2R).  A path of one node has no prefix, a scan whose
    every node lies on the path no off-path node: those become `full` and `prefix`.
    REVERIE (an episode with visible_from), as DUET's ReverieTextPathData get_input draws its ends:
    `full` the shortest walk to a viewpoint of visible_from; `prefix` ends at a node of the path that
    does not see the target (any of its nodes where all do); `off_path` at a node neither on the
    path nor seeing the target."""
    p = np.array([float(ratios[k]) for k in SAP_SAMPLES])
    walks, ts, kinds = [], [], []
    for e in batch:
        kind, path = SAP_SAMPLES[int(r.choice(len(SAP_SAMPLES), p=p / p.sum()))], e["path"]
        graph, seen = graphs[e["scan"]], e.get("visible_from") or []
        reachable = [v for v in seen if graph.distance(path[0], v) < float("inf")]
        if kind == "full" and reachable:
            walk = graph.path(path[0], reachable[int(r.integers(len(reachable)))])
            walks.append({**e, "path": walk}), ts.append(len(walk) - 1), kinds.append(kind)
            continue
        if kind == "off_path" and off_path == "walk":
            on = set(path) | set(seen)
            others = [v for v in graph.nodes if v not in on and graph.distance(path[0], v) < float("inf")]
            if others:
                walk = graph.path(path[0], others[int(r.integers(len(others)))])
                walks.append({**e, "path": walk}), ts.append(len(walk) - 1), kinds.append(kind)
                continue
        if kind != "full" and len(path) > 1:
            if seen:  # DUET's neg_in_gt_path: a node of the path that does not see the target
                ends = [i for i, v in enumerate(path) if v not in seen] or list(range(len(path)))
                t = ends[int(r.integers(len(ends)))]
            else:
                t = int(r.integers(len(path) - 1))
            walks.append(e), ts.append(t), kinds.append("prefix")
        else:
            walks.append(e), ts.append(len(path) - 1), kinds.append("full")
    return walks, ts, kinds


def sap_targets(episodes, walks, ts, kinds, maps, obs, eps, graphs):
    """(global, local) target indices (0 = stop): R2R's on the path, its next node (stop at its
    end); off it, and on REVERIE everywhere (DUET's ReverieTextPathData get_act_labels), the
    demonstrator's choice toward sap_goals: stop at a goal, else globally the unvisited map node j
    minimising d(current, j) + min_g d(j, g), locally the candidate doing so."""
    g, l = [], []
    for e, w, t, kind, nodes, ob, ep in zip(episodes, walks, ts, kinds, maps, obs, eps):
        if kind != "off_path" and not e.get("visible_from"):
            nxt = w["path"][t + 1] if t + 1 < len(w["path"]) else None
            g.append(0 if nxt is None else nodes.index(nxt) + 1)
            l.append(0 if nxt is None else ob["nodes"].index(nxt) + 1)
            continue
        graph, goals = graphs[e["scan"]], sap_goals(e)
        nxt = expert_next(graph, ep, goals)
        g.append(0 if nxt is None else nodes.index(nxt) + 1)
        costs = [graph.distance(ep.current, c) + min(graph.distance(c, x) for x in goals) for c in ob["nodes"]]
        l.append(0 if ep.current in goals else int(np.argmin(costs)) + 1)
    return torch.tensor(g), torch.tensor(l)


def path_ends(batch: list[dict], whole: float, r: np.random.Generator) -> list[int]:
    """MRM's last step per episode: the whole path with probability `whole`, else a node of
    path[:-1] drawn uniformly (DUET's MrcDataset: end_vp_pos_ratio, else neg_in_gt_path)."""
    return [len(e["path"]) - 1 if len(e["path"]) == 1 or r.random() < whole else int(r.integers(len(e["path"]) - 1))
            for e in batch]


def task_loss(agent, task: str, batch: list[dict], it: int, r: np.random.Generator,
              sap_ratios: dict, off_path: str, mrm_whole: float) -> torch.Tensor:
    model = agent.model
    d = agent.device
    ts = [len(e["path"]) - 1 for e in batch]  # MLM and OG: the whole path
    ids, att = agent.text(batch)
    if task == "mlm":
        inputs, labels = (x.to(d) for x in mask_tokens(ids, att, agent.tokenizer, r))
        g, l, *_ = agent.history(batch, ts, it)
        logits = model.mlm(model.encode_text(inputs, att.to(d)), att.to(d) == 0, g, l)
        return F.cross_entropy(logits.flatten(0, 1), labels.flatten(), ignore_index=-100)
    ids, att = ids.to(d), att.to(d)
    pad = att == 0
    if task == "og":
        g, l, maps, eps, obs = agent.history(batch, ts, it)
        res = model(model.encode_text(ids, att), pad, g, l)
        return agent.grounding_loss(batch, eps, obs, res["og"], [[e["path"][-1]] for e in batch]) / len(batch)
    if task == "mrm":
        ts = path_ends(batch, mrm_whole, r)
        masks = [view_mask(token_count(agent.graphs[e["scan"]], e["path"][t]), r) for e, t in zip(batch, ts)]
        g, l, maps, eps, obs = agent.history(batch, ts, it, mrm_masks=masks)
        res = model(model.encode_text(ids, att), pad, g, l)
        preds = torch.cat([model.mrm(res["local_out"][i, 1:len(m) + 1][torch.from_numpy(m).to(d)])
                           for i, m in enumerate(masks)])
        if agent.features.logits_dim:
            target = torch.cat([torch.softmax(torch.from_numpy(ob["targets"][m]), -1) for ob, m in zip(obs, masks)])
            return F.kl_div(F.log_softmax(preds, -1), target.to(d), reduction="batchmean")
        target = torch.cat([torch.from_numpy(ob["feats"][m]) for ob, m in zip(obs, masks)]).to(d)
        return F.mse_loss(preds, target)
    walks, ts, kinds = sap_samples(batch, agent.graphs, sap_ratios, r, off_path)
    g, l, maps, eps, obs = agent.history(walks, ts, it)
    res = model(model.encode_text(ids, att), pad, g, l)
    gt, lt = (x.to(d) for x in sap_targets(batch, walks, ts, kinds, maps, obs, eps, agent.graphs))
    return F.cross_entropy(res["global"], gt) + F.cross_entropy(res["local"], lt) + F.cross_entropy(res["fused"], gt)


def pretrain(cfg: dict, *, connectivity_dir, annotations, features: dict, generated: list, tokenizer_dir,
             out_dir, seed: int, objects: dict | None = None) -> dict:
    """See panogenpp.agent (objects: REVERIE's object features, keyed as `features`; they add the
    OG task).  Returns {"iterations", "stopped"} (stopped: ended by stop_after)."""
    pcfg = cfg["pretrain"]
    weights = {k: float(v) for k, v in pcfg["tasks"].items()}
    if not weights or set(weights) - set(TASKS) or sum(weights.values()) <= 0:
        raise PanogenError(f"agent.pretrain.tasks: {weights}: give positive ratios for some of {', '.join(TASKS)}")
    sap_ratios = {k: float(v) for k, v in pcfg["sap_samples"].items()}
    if set(sap_ratios) != set(SAP_SAMPLES) or sum(sap_ratios.values()) <= 0:
        raise PanogenError(f"agent.pretrain.sap_samples: {sap_ratios}: give ratios for {', '.join(SAP_SAMPLES)} "
                           "(DUET's: 0.2, 0.4, 0.4), some positive")
    kind = "reverie" if objects is not None else "r2r"
    off_path, mrm_whole = pcfg["sap_off_path"][kind], float(pcfg["mrm_whole_path"][kind])
    if off_path not in OFF_PATH:
        raise PanogenError(f"agent.pretrain.sap_off_path: {off_path!r}: give one of {', '.join(OFF_PATH)}")
    names = sorted(k for k in weights if objects is not None or k != "og")
    if sum(weights[k] for k in names) <= 0:
        raise PanogenError(f"agent.pretrain.tasks: {weights}: only og is positive, and these annotations have no "
                           "objects (og is REVERIE's); give mlm, mrm or sap a positive ratio")
    probs = np.array([weights[k] for k in names]) / sum(weights[k] for k in names)
    episodes, graphs = episodes_and_graphs(annotations, connectivity_dir)
    extra = list(pcfg["extra_instructions"]) if objects is None else []  # DUET's R2R: + PREVALENT's
    if extra:
        tokenizer = load_tokenizer(tokenizer_dir, cfg["model"]["max_text"])
        for path in extra:
            episodes += load_extra_instructions(path, connectivity_dir, tokenizer)
        graphs.update({s: load_graph(connectivity_dir, s) for s in sorted({e["scan"] for e in episodes} - set(graphs))})
    feats = Features(features, generated, float(pcfg["generated_prob"]) if generated else 0.0,
                     replace_candidates=bool(pcfg["replace_candidates"]), seed=seed,
                     stage="pretrain", per_batch=True, objects=objects)
    agent = build_agent(cfg, feats, graphs, tokenizer_dir, seed)
    batch_size = min(int(pcfg["batch_size"]), len(episodes))

    def step(it):
        r = rng(seed, "pretrain", it)
        task = names[int(r.choice(len(names), p=probs))]
        batch = [episodes[i] for i in r.choice(len(episodes), batch_size, replace=False)]
        loss = task_loss(agent, task, batch, it, r, sap_ratios, off_path, mrm_whole)
        return {"loss": loss, **{f"loss_{k}": loss.item() if k == task else float("nan") for k in names}}

    out_dir = Path(out_dir)
    fp = run_fingerprint({"agent": run_config(cfg), "seed": seed}, connectivity=connectivity_dir,
                         annotations=annotations, features=features, generated=generated, tokenizer=tokenizer_dir,
                         objects=objects, extra_instructions=extra)
    extra = train("pretrain", pcfg, agent.model, seed, out_dir, step, fingerprint=fp)
    if extra is None:
        return {"iterations": None, "stopped": True}
    save_state(out_dir / "model.pt", agent.model.state_dict())
    return {"iterations": int(pcfg["iterations"]), "stopped": False}
