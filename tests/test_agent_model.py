"""Tokenizer, MLM/MRM/SAP batch construction, DUET's fusion and a single-batch overfit, on the
tiny test world with random per-viewpoint features."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
import torch.nn.functional as F
import yaml

from panogenpp.agent import build_tokenizer, load_tokenizer
from panogenpp.agent.env import Features
from panogenpp.agent.env import expert_next, start_episode
from panogenpp.agent.pretrain import (SAP_SAMPLES, mask_tokens, path_ends, sap_samples, sap_targets, task_loss,
                                      view_mask)
from panogenpp.agent.training import build_agent, episodes_and_graphs
from panogenpp.config import AGENT_KEYS, load_config, merge, pick
from panogenpp.errors import PanogenError
from panogenpp.features import write_shard
from panogenpp.mp3d import expand_episodes, load_graph, load_r2r, load_scans
from panogenpp.seeding import rng

# config.yaml's agent section, smaller (every key the library reads is in it)
TINY = merge(load_config()["agent"], {
    "model": {"hidden": 32, "heads": 2, "ffn": 128, "text_layers": 1, "pano_layers": 1, "cross_layers": 1,
              "max_text": 80},
    "tokenizer": {"vocab_size": 300, "max_length": 80}, "finetune": {"max_steps": 6}})
FEATURE_DIM, LOGITS_DIM = 8, 5
DUET_SAP = {"full": 0.2, "prefix": 0.4, "off_path": 0.4}


def write_features(path, world, seed, keep=lambda scan, vp: True):
    conn = world / "connectivity"
    rows = []
    for scan in load_scans(conn / "scans.txt"):
        for vp in load_graph(conn, scan).nodes:
            if keep(scan, vp):
                rows.append((scan, vp,
                             rng(seed, "test-features", scan, vp).normal(size=(36, FEATURE_DIM + LOGITS_DIM))))
    write_shard(path, rows, 64, 48, 60)
    with h5py.File(path, "a") as f:
        f.attrs["feature_dim"], f.attrs["logits_dim"] = FEATURE_DIM, LOGITS_DIM


@pytest.fixture(scope="session")
def agent_world(world_dir, tmp_path_factory):
    """Tokenizer folder and feature files (original: every viewpoint; gen: every other one)."""
    out = tmp_path_factory.mktemp("agent")
    train = world_dir / "annotations" / "R2R_train.json"
    texts = [e["instruction"] for e in expand_episodes(load_r2r(train))]
    build_tokenizer(texts, pick(TINY, AGENT_KEYS["tokenizer"]), out / "tok")  # the keys rule agent_tokenizer passes
    write_features(out / "orig.h5", world_dir, 0)
    write_features(out / "gen.h5", world_dir, 1, keep=lambda scan, vp: int(vp, 16) % 2 == 0)
    return {"world": world_dir, "tok": out / "tok", "features": {"original": out / "orig.h5", "gen": out / "gen.h5"}}


def make_agent(agent_world, cfg=TINY):
    episodes, graphs = episodes_and_graphs([agent_world["world"] / "annotations" / "R2R_train.json"],
                                     agent_world["world"] / "connectivity")
    return build_agent(cfg, Features(agent_world["features"]), graphs, agent_world["tok"]), episodes


def test_tokenizer_round_trip(agent_world, tmp_path):
    tok = load_tokenizer(agent_world["tok"], 40)
    text = expand_episodes(load_r2r(agent_world["world"] / "annotations" / "R2R_train.json"))[0]["instruction"]
    ids = tok(text)["input_ids"]
    assert ids[0] == tok.cls_token_id and ids[-1] == tok.sep_token_id
    words = [t for t in ids if t not in tok.all_special_ids]
    assert len(words) >= len(text.split()) and tok.unk_token_id not in ids
    assert tok.decode(words).replace(" ", "") == text.lower().replace(" ", "")
    tok.save_pretrained(tmp_path / "again")
    assert load_tokenizer(tmp_path / "again", 40)(text)["input_ids"] == ids
    assert len(tok(text * 5, truncation=True)["input_ids"]) == 40


def test_mlm_masking_rates_and_labels(agent_world):
    tok = load_tokenizer(agent_world["tok"], 80)
    texts = [e["instruction"]
             for e in expand_episodes(load_r2r(agent_world["world"] / "annotations" / "R2R_train.json"))]
    enc = tok(texts * 20, padding=True, return_tensors="pt")
    ids, att = enc["input_ids"], enc["attention_mask"]
    inputs, labels = mask_tokens(ids, att, tok, rng(0, "test"))
    special = torch.isin(ids, torch.tensor(tok.all_special_ids))
    eligible = (att == 1) & ~special
    masked = labels != -100
    assert not (masked & ~eligible).any()                      # never special tokens or padding
    assert torch.equal(labels[masked], ids[masked])            # targets are the original tokens
    assert (labels[~masked] == -100).all()
    assert 0.12 < masked.sum() / eligible.sum() < 0.18         # 15% of the tokens
    share = (inputs[masked] == tok.mask_token_id).float().mean()
    kept = (inputs[masked] == ids[masked]).float().mean()
    assert 0.74 < share < 0.86 and 0.06 < kept < 0.16          # 80% [MASK], 10% kept (+ random hits)
    assert torch.equal(inputs[~masked], ids[~masked])
    assert masked.any(1).all()                                 # at least one per instruction
    m = np.stack([view_mask(37, rng(0, "v", k)) for k in range(400)])
    assert 0.13 < m.mean() < 0.17 and m.any(1).all()


def test_sap_and_mrm_batch_construction(agent_world):
    agent, episodes = make_agent(agent_world)
    batch = episodes[:4]
    ts = [0, 1, len(batch[2]["path"]) - 1, 2]
    g, l, maps, eps, obs = agent.history(batch, ts, 0)
    for e, t, ep, nodes in zip(batch, ts, eps, maps):
        assert ep.path == e["path"][:t + 1]                      # the teacher's history
        assert list(ep.visited) == e["path"][:t + 1]
        assert nodes[:t + 1] == e["path"][:t + 1]
    gt, lt = sap_targets(batch, batch, ts, ["prefix"] * 4, maps, obs, eps, agent.graphs)
    for i, (e, t) in enumerate(zip(batch, ts)):
        if t + 1 == len(e["path"]):
            assert gt[i] == 0 and lt[i] == 0                      # stop at the path's end
        else:
            assert maps[i][gt[i] - 1] == e["path"][t + 1]          # the expert's next node
            assert obs[i]["nodes"][lt[i] - 1] == e["path"][t + 1]
            assert not g["visited"][i, gt[i]] and l["cand"][i, lt[i]]
    # MRM targets are the region logits of the token's view at the current viewpoint
    reader = agent.features.readers["original"]
    for e, t, ob in zip(batch, ts, obs):
        row = reader.get(e["scan"], e["path"][t])
        assert np.array_equal(ob["targets"], row[ob["views"], FEATURE_DIM:])
        assert np.array_equal(ob["feats"], row[ob["views"], :FEATURE_DIM])
        assert sorted(ob["views"][len(ob["nodes"]):] + sorted(set(ob["views"][:len(ob["nodes"])]))) == list(range(36))


def test_sap_samples_come_in_duets_proportions(agent_world):
    agent, episodes = make_agent(agent_world)
    r = rng(0, "sap-test")
    kinds = []
    for _ in range(100):
        kinds += sap_samples(episodes, agent.graphs, DUET_SAP, r, "walk")[2]
    n = len(kinds)
    for kind, p in DUET_SAP.items():  # binomial: within 4 standard deviations
        assert abs(kinds.count(kind) / n - p) < 4 * np.sqrt(p * (1 - p) / n), (kind, kinds.count(kind), n)
    only = sap_samples(episodes, agent.graphs, {"full": 0, "prefix": 0, "off_path": 1}, r, "walk")[2]
    assert set(only) == {"off_path"}


def test_r2r_sap_draws_full_paths_and_prefixes_as_duet(agent_world):
    """DUET's R2RTextPathData: neg_in_gt_path and neg_others both end at a node of path[:-1] drawn
    uniformly, so R2R's SAP is 0.2 whole paths (target stop) and 0.8 prefixes (target: the path's
    next node, globally and locally)."""
    agent, episodes = make_agent(agent_world)
    r = rng(0, "sap-r2r")
    kinds, ends = [], {}
    for _ in range(100):
        walks, ts, ks = sap_samples(episodes, agent.graphs, DUET_SAP, r, "prefix")
        kinds += ks
        for e, w, t, k in zip(episodes, walks, ts, ks):
            assert w is e                                           # never a walk off the path
            assert t == len(e["path"]) - 1 if k == "full" else 0 <= t <= len(e["path"]) - 2
            if k == "prefix":
                ends.setdefault(len(e["path"]), []).append(t)
    n = len(kinds)
    assert set(kinds) == {"full", "prefix"}
    assert abs(kinds.count("full") / n - 0.2) < 4 * np.sqrt(0.2 * 0.8 / n)
    for length, t in ends.items():  # uniform over the path's first length - 1 nodes
        counts = np.bincount(t, minlength=length - 1)
        assert len(counts) == length - 1 and counts.min() > 0.5 * len(t) / (length - 1), (length, counts)
    batch = episodes[:8]
    only_off = {"full": 0, "prefix": 0, "off_path": 1}
    walks, ts, kinds = sap_samples(batch, agent.graphs, only_off, rng(2, "sap"), "prefix")
    g, l, maps, eps, obs = agent.history(walks, ts, 0)
    gt, lt = sap_targets(batch, walks, ts, kinds, maps, obs, eps, agent.graphs)
    for i, (e, t) in enumerate(zip(batch, ts)):
        assert kinds[i] == "prefix" and eps[i].path == e["path"][:t + 1]
        assert maps[i][gt[i] - 1] == e["path"][t + 1] and obs[i]["nodes"][lt[i] - 1] == e["path"][t + 1]


def test_off_path_sap_walks_away_and_is_labelled_toward_the_goal(agent_world):
    agent, episodes = make_agent(agent_world)
    batch = episodes[:8]
    walks, ts, kinds = sap_samples(batch, agent.graphs, {"full": 0, "prefix": 0, "off_path": 1}, rng(1, "sap-test"),
                                   "walk")
    g, l, maps, eps, obs = agent.history(walks, ts, 0)
    gt, lt = sap_targets(batch, walks, ts, kinds, maps, obs, eps, agent.graphs)
    for i, (e, w, t, ep) in enumerate(zip(batch, walks, ts, eps)):
        graph, goal = agent.graphs[e["scan"]], e["path"][-1]
        assert w["path"] == graph.path(e["path"][0], w["path"][-1]) and w["path"][-1] not in e["path"]
        assert w["instruction"] == e["instruction"] and ep.path == w["path"] and t == len(w["path"]) - 1
        # globally: the unvisited map node on the shortest way on toward the goal, by hand
        unvisited = [n for n in maps[i] if n not in ep.visited]
        cost = {n: graph.distance(ep.current, n) + graph.distance(n, goal) for n in unvisited}
        assert maps[i][gt[i] - 1] == expert_next(graph, ep, [goal]) and cost[maps[i][gt[i] - 1]] == min(cost.values())
        assert not g["visited"][i, gt[i]]
        # locally: the candidate (visited or not) on it
        cand = obs[i]["nodes"]
        lcost = [graph.distance(ep.current, c) + graph.distance(c, goal) for c in cand]
        assert lt[i] >= 1 and lcost[lt[i] - 1] == min(lcost) and l["cand"][i, lt[i]]


def test_fusion_maps_local_logits_onto_the_map(agent_world):
    agent, episodes = make_agent(agent_world)
    e = episodes[0]
    g, l, maps, eps, obs = agent.history([e], [1], 0)
    ids, att = agent.text([e])
    with torch.no_grad():
        res = agent.model(agent.model.encode_text(ids, att), att == 0, g, l)
    w = res["weight"][0]
    glob, loc, fused = res["global"][0], res["local"][0], res["fused"][0]
    nodes, ob = maps[0], obs[0]
    back = sum(loc[k + 1] for k, n in enumerate(ob["nodes"]) if n in eps[0].visited)
    # DUET's heads: global and local already scaled by w and 1 - w, the fused logits their mapped sum
    for j, n in enumerate(nodes, start=1):
        if n in eps[0].visited:
            assert fused[j] == -np.inf
        elif n in ob["nodes"]:
            assert fused[j] == pytest.approx(float(glob[j] + loc[ob["nodes"].index(n) + 1]), abs=1e-5)
        else:
            assert fused[j] == pytest.approx(float(glob[j] + back), abs=1e-5)
    assert fused[0] == pytest.approx(float(glob[0] + loc[0]), abs=1e-5)
    assert 0 < w < 1


def test_global_and_local_logits_are_scaled_by_the_fusion_weight(agent_world):
    """pretrain_cmt.py forward_sap: global_sap_head(...) * w and local_sap_head(...) * (1 - w), each
    given its own loss: with w pushed to 1 the local logits vanish, with w at 0 the global ones."""
    agent, episodes = make_agent(agent_world)
    e = episodes[0]
    g, l, maps, eps, obs = agent.history([e], [1], 0)
    ids, att = agent.text([e])
    out = {}
    with torch.no_grad():
        for name, bias in (("global only", 40.0), ("local only", -40.0)):
            agent.model.fuse[-1].bias.fill_(bias)
            out[name] = agent.model(agent.model.encode_text(ids, att), att == 0, g, l)
    glob, loc = out["global only"]["global"][0], out["global only"]["local"][0]
    assert out["global only"]["weight"][0] == pytest.approx(1.0)
    assert torch.isfinite(loc).sum() > 1 and (loc[torch.isfinite(loc)].abs() < 1e-9).all()
    assert torch.isfinite(glob).sum() > 1 and glob[torch.isfinite(glob)].abs().max() > 1e-4
    glob = out["local only"]["global"][0]
    assert (glob[torch.isfinite(glob)].abs() < 1e-9).all()


def test_the_stop_token_is_its_positions_alone(agent_world):
    """vilmodel.py: the [stop] row of both branches is zeros plus the position (and step 0)
    embeddings; nav type 2 is the object type, never the stop token's."""
    agent, episodes = make_agent(agent_world)
    model = agent.model
    g, l, *_ = agent.history(episodes[:2], [1, 0], 0)
    with torch.no_grad():
        gin, lin = model.global_inputs(g), model.local_inputs(l)
        assert torch.allclose(gin[:, 0], model.step.weight[0] + model.gpos(g["pos"][:, 0]))
        assert torch.allclose(lin[:, 0], model.lpos(l["pos"][:, 0]))
        assert torch.allclose(lin[:, 1:], l["tokens"][:, 1:] + model.lpos(l["pos"][:, 1:]))
    assert (g["nodes"][:, 0] == 0).all() and (l["tokens"][:, 0] == 0).all()
    assert model.nav_type.num_embeddings == 3


def test_mlm_reads_both_branches_through_the_tied_decoder(agent_world):
    agent, episodes = make_agent(agent_world)
    model = agent.model
    emb = model.text.embeddings.word_embeddings.weight
    assert model.mlm_head[-1].weight is emb  # BERT's tied MLM decoder: no second vocabulary matrix
    batch = episodes[:2]
    g, l, *_ = agent.history(batch, [len(e["path"]) - 1 for e in batch], 0)
    ids, att = agent.text(batch)

    def logits(g, l):
        return model.mlm(model.encode_text(ids, att), att == 0, g, l)

    with torch.no_grad():
        base = logits(g, l)
        # the map and the current views both reach the text states (DUET's forward_mlm sums the branches)
        assert not torch.allclose(base, logits({**g, "nodes": g["nodes"] + 1.0}, l))
        assert not torch.allclose(base, logits(g, {**l, "tokens": l["tokens"] + 1.0}))
        # the decoder is the word embedding matrix: logits = transform(h) . E^T + bias
        h = model.mlm_head[:-1](torch.randn(3, model.cfg.hidden))
        assert torch.allclose(model.mlm_head[-1](h), h @ emb.T + model.mlm_head[-1].bias, atol=1e-5)
    loss = F.cross_entropy(logits(g, l).flatten(0, 1), ids.flatten())
    loss.backward()
    for branch in (model.global_layers, model.local_layers):
        assert branch[0].cross.in_proj_weight.grad.abs().sum() > 0
    # a checkpoint round trip keeps the tie
    again, _ = make_agent(agent_world)
    again.model.load_state_dict(model.state_dict())
    assert again.model.mlm_head[-1].weight is again.model.text.embeddings.word_embeddings.weight
    assert torch.equal(again.model.mlm_head[-1].weight, emb)


def test_known_distances_count_the_steps_of_the_shortest_path():
    from types import SimpleNamespace

    import networkx as nx

    from panogenpp.agent.walk import known_distances
    g = nx.Graph()
    g.add_edge("a", "b", weight=1.0)
    g.add_edge("b", "c", weight=2.0)
    g.add_edge("a", "c", weight=5.0)  # longer than a-b-c: the path of 3 m has 2 steps
    g.add_edge("c", "d", weight=1.0)
    d, steps = known_distances(SimpleNamespace(known=g), ["a", "b", "c", "d"])
    assert d[0].tolist() == [0.0, 1.0, 3.0, 4.0] and steps[0].tolist() == [0, 1, 2, 3]
    g["a"]["c"]["weight"] = 2.5  # now the direct edge is shorter: one step
    d, steps = known_distances(SimpleNamespace(known=g), ["a", "b", "c", "d"])
    assert d[0].tolist() == [0.0, 1.0, 2.5, 3.5] and steps[0].tolist() == [0, 1, 1, 2]


def test_known_distances_match_networkx_on_maps_with_leaves():
    """Maps as the agent grows them (visited nodes in a chain, each with observed-only leaves; leaves
    are skipped as intermediates): distances and steps equal networkx's shortest paths."""
    from types import SimpleNamespace

    import networkx as nx
    import numpy as np

    from panogenpp.agent.walk import known_distances
    r = np.random.default_rng(3)
    for trial in range(20):
        g = nx.Graph()
        visited = [f"v{i}" for i in range(int(r.integers(1, 8)))]
        for a, b in zip(visited, visited[1:]):
            g.add_edge(a, b, weight=float(r.uniform(1, 3)))
        g.add_nodes_from(visited)
        for i, v in enumerate(visited):
            for j in range(int(r.integers(0, 4))):
                g.add_edge(v, f"o{i}_{j}", weight=float(r.uniform(1, 3)))
            if i and r.random() < 0.5:  # a node seen from two visited nodes: not a leaf
                g.add_edge(visited[i - 1], f"o{i}_0", weight=float(r.uniform(1, 3)))
        nodes = list(g.nodes)
        d, steps = known_distances(SimpleNamespace(known=g), nodes)
        for i, a in enumerate(nodes):
            length, path = nx.single_source_dijkstra(g, a)
            assert np.allclose(d[i], [length[b] for b in nodes], rtol=0, atol=1e-12), trial
            assert steps[i].tolist() == [len(path[b]) - 1 for b in nodes], trial


def test_position_features_are_duets(agent_world):
    from panogenpp.agent.walk import DIST_SCALE, STEP_SCALE
    agent, episodes = make_agent(agent_world)
    e = next(x for x in episodes if len(x["path"]) >= 3)
    g, l, maps, eps, obs = agent.history([e], [1], 0)  # one step along the path
    ep, nodes, ob = eps[0], maps[0], obs[0]
    assert g["pos"].shape[-1] == 7 and l["pos"].shape[-1] == 14
    start, here = e["path"][0], e["path"][1]
    assert ep.current == here and nodes[0] == start
    graph = agent.graphs[e["scan"]]
    edge = float(np.linalg.norm(graph.positions[here] - graph.positions[start]))
    cur = g["pos"][0, 1 + nodes.index(here)]
    assert cur.tolist() == pytest.approx([0, 1, 0, 1, 0, 0, 0], abs=1e-6)
    st = g["pos"][0, 1]  # the start, one edge back
    assert st[4].item() == pytest.approx(edge / DIST_SCALE, abs=1e-5)
    assert st[5].item() == pytest.approx(ep.known[start][here]["weight"] / DIST_SCALE, abs=1e-5)
    assert st[6].item() == pytest.approx(1 / STEP_SCALE)
    assert st[0] ** 2 + st[1] ** 2 == pytest.approx(1.0, abs=1e-5)
    v = len(ob["types"])
    # every local token (stop and views) carries the start's position; candidates add their own
    assert torch.equal(l["pos"][0, :v + 1, :7], st.expand(v + 1, 7))
    for j, node in enumerate(ob["nodes"]):
        assert torch.equal(l["pos"][0, j + 1, 7:], g["pos"][0, 1 + nodes.index(node)])
    assert not l["pos"][0, 0, 7:].any() and not l["pos"][0, len(ob["nodes"]) + 1:v + 1, 7:].any()


def tiny_lxmert(folder, vocab_size, **over):
    """A random-weight LxmertForPreTraining folder of the TINY agent's sizes (2 language, 2 cross, 1 visual layer)."""
    from transformers import LxmertConfig, LxmertForPreTraining
    sizes = {"vocab_size": vocab_size, "hidden_size": 32, "num_attention_heads": 2, "intermediate_size": 128,
             "l_layers": 2, "x_layers": 2, "r_layers": 1, "visual_feat_dim": 8, "visual_pos_dim": 4,
             "max_position_embeddings": 80, "num_qa_labels": 3, "num_object_labels": 5, "num_attr_labels": 4, **over}
    torch.manual_seed(3)
    LxmertForPreTraining(LxmertConfig(**sizes)).save_pretrained(folder)
    return folder


def test_lxmert_initialises_the_text_and_both_cross_branches(agent_world, tmp_path):
    from transformers import LxmertForPreTraining

    from panogenpp.agent.model import lxmert_names
    vocab = len(load_tokenizer(agent_world["tok"], 80))
    folder = tiny_lxmert(tmp_path / "lxmert", vocab)
    agent, _ = make_agent(agent_world, merge(TINY, {"model": {"lxmert_init": str(folder)}}))
    ours = dict(agent.model.named_parameters(remove_duplicate=False))
    theirs = LxmertForPreTraining.from_pretrained(folder).state_dict()
    names = lxmert_names(1, 1)
    for target, sources in names.items():  # every mapped tensor is LXMERT's, q/k/v packed in order
        assert torch.equal(ours[target], torch.cat([theirs[s] for s in sources])), target
    x = "lxmert.encoder.x_layers.0"
    q, k, v = (theirs[f"{x}.visual_attention.att.{n}.weight"] for n in ("query", "key", "value"))
    assert torch.equal(agent.model.local_layers[0].cross.in_proj_weight[32:64], k)  # rows 32-63: the keys
    assert torch.equal(agent.model.mlm_head[-1].weight, theirs["lxmert.embeddings.word_embeddings.weight"])
    # every LXMERT tensor is used or is one DUET leaves out too: the second language and cross layers
    # (the agent has one of each), the visual encoder and its object-relation layers, pooler, heads
    used = {s for sources in names.values() for s in sources}
    left = {n for n in theirs if n not in used}
    skipped = ("lxmert.encoder.layer.1.", "lxmert.encoder.x_layers.1.", "lxmert.encoder.r_layers.",
               "lxmert.encoder.visn_fc.", "lxmert.pooler.", "cls.seq_relationship.", "cls.predictions.decoder.",
               "obj_predict_head.", "answer_head.")
    assert left and all(n.startswith(skipped) for n in left), sorted(n for n in left if not n.startswith(skipped))
    # our parameters not from LXMERT: DUET's own (view embeddings, panorama encoder, positions, heads)
    own = {n.split(".")[0] for n in ours if n not in names}
    assert own == {"img", "loc", "nav_type", "img_norm", "pano", "step", "gpos", "lpos", "dist_bias",
                   "global_head", "local_head", "fuse", "mlm_head", "mrm_head"}
    assert {n for n in ours if n not in names and n.startswith("mlm_head")} == {"mlm_head.3.weight"}  # tied


def test_an_lxmert_of_other_sizes_is_one_clear_error(agent_world, tmp_path):
    vocab = len(load_tokenizer(agent_world["tok"], 80))
    wide = tiny_lxmert(tmp_path / "wide", vocab, hidden_size=48, num_attention_heads=2)
    with pytest.raises(PanogenError, match=rf"lxmert_init {wide}: does not fit the agent \(agent.model.hidden 32 "
                                           r"against LXMERT's 48\); size agent.model"):
        make_agent(agent_world, merge(TINY, {"model": {"lxmert_init": str(wide)}}))
    other_vocab = tiny_lxmert(tmp_path / "vocab", vocab + 7)
    with pytest.raises(PanogenError, match=rf"its vocabulary {vocab + 7} against the tokenizer's {vocab}"):
        make_agent(agent_world, merge(TINY, {"model": {"lxmert_init": str(other_vocab)}}))
    with pytest.raises(PanogenError, match="bert_init and lxmert_init both given"):
        make_agent(agent_world, merge(TINY, {"model": {"lxmert_init": str(wide), "bert_init": str(wide)}}))
    with pytest.raises(PanogenError, match=rf"lxmert_init '{tmp_path / 'none'}': cannot be loaded"):
        make_agent(agent_world, merge(TINY, {"model": {"lxmert_init": str(tmp_path / "none")}}))


def test_model_overfits_a_single_batch(agent_world):
    agent, episodes = make_agent(agent_world)
    batch = episodes[:4]
    opt = torch.optim.AdamW(agent.model.parameters(), lr=3e-3)
    losses = []
    for it in range(80):  # the house-protocol test world's batch: 5.1 -> 0.59 at 40
        loss = task_loss(agent, "sap", batch, 0, rng(0, "fixed"), DUET_SAP, "walk", 1.0)  # the same samples every time
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10


def test_tokenizer_vocabulary_by_hand(tmp_path):
    from panogenpp.agent.text import SPECIAL
    from panogenpp.errors import PanogenError

    def cfg(size):
        return merge(TINY, {"tokenizer": {"vocab_size": size}})

    build_tokenizer(["Go left. go", "Turn LEFT"], cfg(100), tmp_path / "t")
    tok = load_tokenizer(tmp_path / "t", 20)
    chars = list(".efglnortu")
    expected = SPECIAL + chars + ["##" + c for c in chars] + ["go", "left", "turn"]  # count 2, 2, then 1
    assert sorted(tok.get_vocab(), key=tok.get_vocab().get) == expected
    assert tok.tokenize("go often") == ["go", "o", "##f", "##t", "##e", "##n"]  # unseen word: characters
    build_tokenizer(["Go left. go", "Turn LEFT"], cfg(27), tmp_path / "cap")
    capped = load_tokenizer(tmp_path / "cap", 20).get_vocab()
    assert sorted(capped, key=capped.get) == expected[:27]  # go, left kept; turn cut
    with pytest.raises(PanogenError, match="vocab_size 15"):  # 5 special + 7 characters x 2
        build_tokenizer(["Go left. go"], cfg(15), tmp_path / "small")


@pytest.mark.workflow  # two fresh Python processes (torch imports): the slow tier
def test_tokenizer_same_bytes_in_every_process(tmp_path):
    """tokenizers' WordPieceTrainer gave another vocabulary per process (hash-map order)."""
    import subprocess
    import sys

    code = ("import sys; from panogenpp.agent import build_tokenizer; from panogenpp.config import load_config; "
            "build_tokenizer([f'walk past the {w} and stop at door {i}' for i, w in enumerate("
            "'bed sofa sink stove table lamp rug chair desk tub'.split() * 7)], load_config()['agent'], sys.argv[1])")
    for name in ("a", "b"):
        subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], check=True)
    assert (tmp_path / "a" / "tokenizer.json").read_bytes() == (tmp_path / "b" / "tokenizer.json").read_bytes()


def test_rollouts_longer_than_the_step_embeddings_are_refused(agent_world):
    # a node first visited at step 17 would index row 17 of the 17 rows (0..max_steps + 1)
    cfg = {**TINY, "model": {**TINY["model"], "max_steps": 15}, "finetune": {"max_steps": 20}}
    with pytest.raises(PanogenError, match=r"agent.finetune.max_steps is 20 but agent.model.max_steps is 15.*"
                                           r"at least 20"):
        make_agent(agent_world, cfg)
    agent, _ = make_agent(agent_world, {**cfg, "finetune": {"max_steps": 15}})
    assert agent.max_steps == 15 and agent.model.step.num_embeddings == 17


def test_the_default_text_length_reads_every_instruction_whole(world_dir, tmp_path):
    # R4R joins two R2R instructions; a shorter max_text silently cuts off the part that leads to the goal
    cfg = load_config()["agent"]
    build_tokenizer([e["instruction"] for e in expand_episodes(load_r2r(world_dir / "annotations" / "R2R_train.json"))],
                    cfg, tmp_path / "tok")
    tok = load_tokenizer(tmp_path / "tok", 10_000)
    lengths = {task: max(len(tok(e["instruction"])["input_ids"]) for split in ("train", "val_seen", "val_unseen")
                         for e in expand_episodes(load_r2r(world_dir / "annotations" / f"{task}_{split}.json")))
               for task in ("R2R", "R4R")}
    assert (lengths["R4R"] > lengths["R2R"]
            and lengths["R4R"] <= cfg["model"]["max_text"] == cfg["tokenizer"]["max_length"]), lengths


def test_a_sampled_training_walk_stops_at_its_goal(agent_world):
    """DUET's training rollouts end at the goal: an untrained agent samples its way about, and no
    walk that reaches its goal visits anything after it (12 decisions: random walks get there)."""
    agent, episodes = make_agent(agent_world, merge(TINY, {"finetune": {"max_steps": 12}}))
    reached = 0
    for k in range(8):
        _, walks = agent.rollout(episodes, "sample", 0, torch.Generator().manual_seed(k))
        for e, walk in zip(episodes, walks):
            goal = e["path"][-1]
            if goal in walk.visited:
                reached += 1
                assert list(walk.visited)[-1] == goal, (e["instr_id"], list(walk.visited))
    assert reached >= 3  # the check saw walks that got there


def test_feature_dropout_acts_only_while_the_model_trains(agent_world):
    agent, episodes = make_agent(agent_world)
    obs = [agent.observe(start_episode(agent.graphs[e["scan"]], e), 0, 0) for e in episodes[:2]]
    agent.model.eval()
    plain = agent.encode_panos(obs)
    agent.feat_dropout = 0.4
    assert all(torch.equal(a, b) for a, b in zip(plain, agent.encode_panos(obs)))  # eval: no dropout
    agent.model.train()
    torch.manual_seed(0)
    dropped = agent.encode_panos(obs)
    assert not all(torch.equal(a, b) for a, b in zip(plain, dropped))


def test_a_rollout_makes_at_most_max_steps_minus_one_moves(agent_world, monkeypatch):
    """DUET's rollout stops every walk at t == max_action_len - 1: max_steps decisions, the last a
    forced stop, so at most max_steps - 1 moves (14 at DUET's 15), even for an agent that never stops."""
    agent, episodes = make_agent(agent_world, merge(TINY, {"finetune": {"max_steps": 4}}))
    forward, calls = agent.model.forward, []

    def never_stop(*args, **kwargs):
        res = forward(*args, **kwargs)
        calls.append(1)
        fused = res["fused"].clone()
        movable = torch.isfinite(fused[:, 1:]).any(1)
        fused[movable, 0] = float("-inf")  # stop only where no unvisited node is left
        return {**res, "fused": fused}

    monkeypatch.setattr(agent.model, "forward", never_stop)
    with torch.no_grad():
        _, eps = agent.rollout(episodes[:6], "greedy")
    moves = [len(ep.visited) - 1 for ep in eps]  # each move goes to an unvisited map node
    assert max(moves) == 3 and all(m <= 3 for m in moves) and len(calls) == 4
    assert all(ep.stopped for ep in eps)


def test_mrm_ends_on_the_whole_path_or_a_prefix_as_duets_mrc_dataset():
    """MrcDataset: end_vp_pos_ratio (R2R's 0.2) of the samples on the whole path, the rest at a
    node of path[:-1] drawn uniformly; a one-node path is whole."""
    batch = [{"path": list("ABCDE")}] * 2000 + [{"path": ["A"]}]
    assert path_ends(batch, 1.0, rng(0, "mrm")) == [4] * 2000 + [0]
    prefix = path_ends(batch, 0.0, rng(0, "mrm"))
    assert prefix[-1] == 0 and set(prefix[:-1]) == {0, 1, 2, 3}
    assert np.bincount(prefix[:-1]).min() > 400  # about 500 each
    whole = np.array(path_ends(batch, 0.2, rng(1, "mrm"))[:-1]) == 4
    assert abs(whole.mean() - 0.2) < 4 * np.sqrt(0.2 * 0.8 / 2000)


def test_twin_walks_and_seen_panoramas_are_computed_once_with_the_same_results(agent_world, monkeypatch):
    """Fine-tuning walks its teacher-forced and sampled rollouts side by side. Without dropout a walk and
    its twin (the same episode, walked the same way so far: every pair at step 0) are computed once,
    each episode's text is encoded once and a panorama seen before in the rollout (same place, heading
    and set) is not encoded again. The losses, walks, gradients and observation counts are those of the
    two rollouts run one at a time with every walk computed on its own. With dropout every walk is its
    own row (its own masks)."""
    from panogenpp.agent import walk

    agent, episodes = make_agent(agent_world)
    agent.model.train()
    forward, encode, rows, panoramas = agent.model.forward, agent.encode_batch, [], []

    def counted_forward(*args, **kwargs):
        rows.append(args[2]["pad"].shape[0])
        return forward(*args, **kwargs)

    def counted_encode(obs, masks=None):
        panoramas.append(len(obs))
        return encode(obs, masks)

    agent.model.forward, agent.encode_batch = counted_forward, counted_encode

    def run(walk_them):
        agent.model.zero_grad()
        rows.clear()
        panoramas.clear()
        seen = agent.features.observed
        losses, walks = walk_them()
        (0.2 * losses[0] + losses[1]).backward()
        grads = [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in agent.model.parameters()]
        return (losses, [[w.path for w in ws] for ws in walks], grads, agent.features.observed - seen, list(rows),
                sum(panoramas))

    def alone():
        (t, teacher), (s, sampled) = (agent.rollout(episodes, "teacher", 3),
                                      agent.rollout(episodes, "sample", 3, torch.Generator().manual_seed(5)))
        return [t, s], [teacher, sampled]

    with monkeypatch.context() as m:  # the reference: nothing shared (as if dropout were drawn, at p = 0)
        m.setattr(walk, "draws_dropout", lambda model: True)
        a = run(alone)
    b = run(lambda: agent.rollouts(episodes, ("teacher", "sample"), 3, torch.Generator().manual_seed(5)))
    torch.testing.assert_close(torch.stack(b[0]), torch.stack(a[0]), rtol=1e-5, atol=1e-6)
    assert b[1] == a[1] and b[3] == a[3] == a[5]  # the same walks, every observation counted
    for x, y in zip(b[2], a[2]):
        torch.testing.assert_close(x, y, rtol=1e-4, atol=1e-6)
    n = len(episodes)
    assert b[4][0] == n and sum(b[4]) <= sum(a[4]) - n  # step 0: every walk has its twin
    assert b[5] < a[5] - n  # fewer panoramas encoded than observed: the twins' and the ones seen before
    agent.feat_dropout = 0.4
    dropped = run(lambda: agent.rollouts(episodes, ("teacher", "sample"), 3, torch.Generator().manual_seed(5)))
    assert dropped[4][0] == 2 * n


def test_self_attention_and_the_panorama_layer_are_torchs_own():
    """model.self_attention and pano_layer against nn.MultiheadAttention and nn.TransformerEncoderLayer
    with the same weights: outputs and every gradient, padded keys and an additive bias included."""
    from torch import nn

    from panogenpp.agent.model import padding_mask, pano_layer, self_attention
    torch.manual_seed(0)
    x = torch.randn(3, 5, 8)
    pad = torch.tensor([[0, 0, 0, 0, 0], [0, 0, 0, 1, 1], [0, 1, 1, 1, 1]], dtype=torch.bool)
    bias = torch.randn(3, 5, 5)
    attn = nn.MultiheadAttention(8, 2, batch_first=True)

    def both(ours, theirs, module):
        out = []
        for f in (ours, theirs):
            module.zero_grad()
            xi = x.clone().requires_grad_()
            y = f(xi)
            (y * torch.linspace(-1, 1, y.numel()).view_as(y)).sum().backward()  # every output weighed differently
            out.append((y, xi.grad, [p.grad.clone() for p in module.parameters()]))
        (y, gx, gp), (y2, gx2, gp2) = out
        torch.testing.assert_close(y, y2)
        torch.testing.assert_close(gx, gx2)
        for a, b in zip(gp, gp2):
            torch.testing.assert_close(a, b)

    both(lambda xi: self_attention(attn, xi, padding_mask(pad)),
         lambda xi: attn(xi, xi, xi, key_padding_mask=pad, need_weights=False)[0], attn)
    masked = bias.masked_fill(pad[:, None, :], float("-inf"))
    both(lambda xi: self_attention(attn, xi, masked[:, None]),
         lambda xi: attn(xi, xi, xi, attn_mask=masked.repeat_interleave(2, dim=0), need_weights=False)[0], attn)
    layer = nn.TransformerEncoderLayer(8, 2, 16, 0.0, activation="gelu", batch_first=True, norm_first=True)
    both(lambda xi: pano_layer(layer, xi, padding_mask(pad)), lambda xi: layer(xi, src_key_padding_mask=pad), layer)
    mask = padding_mask(pad)
    assert mask.shape == (3, 1, 1, 5) and mask[1, 0, 0].tolist() == [0, 0, 0, -np.inf, -np.inf]


def test_a_rollout_computes_the_last_local_layer_on_the_candidates_alone(agent_world):
    """every_token=False (what a rollout asks): the same fused logits and gradients as the whole local
    branch, with the last local layer run on the stop and candidate tokens only."""
    cfg = merge(TINY, {"model": {"cross_layers": 2}})
    agent, episodes = make_agent(agent_world, cfg)
    batch = episodes[:4]
    ids, att = agent.text(batch)
    out = {}
    for every in (True, False):
        agent.model.zero_grad()
        g, l, maps, eps, obs = agent.history(batch, [0, 1, 2, 1], 0)  # the panoramas' encoding is in the graph
        res = agent.model(agent.model.encode_text(ids, att), att == 0, g, l, every_token=every)
        fused = res["fused"]
        (fused.masked_fill(~torch.isfinite(fused), 0) * torch.linspace(1, 2, fused.shape[1])).sum().backward()
        out[every] = res, [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in agent.model.parameters()]
    (whole, grads), (trimmed, grads2) = out[True], out[False]
    n = max(len(o["nodes"]) for o in obs) + 1  # the stop and the most candidates of a walk
    assert trimmed["local"].shape == (4, n) < whole["local"].shape and trimmed["local_out"].shape[1] == n
    torch.testing.assert_close(trimmed["fused"], whole["fused"])
    torch.testing.assert_close(trimmed["local"], whole["local"][:, :n])
    assert torch.isinf(whole["local"][:, n:]).all()  # nothing beyond the candidates was read
    for a, b in zip(grads, grads2):
        torch.testing.assert_close(a, b)


def test_map_nodes_are_the_mean_of_what_saw_them(agent_world):
    """A visited node's embedding is the mean of its (last) panorama's view tokens, an observed one's
    the mean of the candidate tokens that saw it (DUET's graph memory), computed by hand from the
    encoded panoramas of each step."""
    agent, episodes = make_agent(agent_world)
    e = next(x for x in episodes if len(x["path"]) >= 4)
    encoded, observed = [], []
    encode, observe = agent.encode_batch, agent.observe

    def recorded_encode(obs, masks=None):
        out = encode(obs, masks)
        encoded.append(out[0].detach())
        return out

    def recorded_observe(ep, step, iteration):
        ob = observe(ep, step, iteration)
        observed.append((ep.current, ob))
        return ob

    agent.encode_batch, agent.observe = recorded_encode, recorded_observe
    g, l, maps, eps, obs = agent.history([e], [3], 0)
    seen: dict = {}
    last: dict = {}
    for (here, ob), tokens in zip(observed, encoded):
        last[here] = tokens[:ob["n_views"]].mean(0)
        for k, node in enumerate(ob["nodes"]):
            seen.setdefault(node, []).append(tokens[k])
    for j, node in enumerate(maps[0], start=1):
        want = last[node] if node in eps[0].visited else torch.stack(seen[node]).mean(0)
        torch.testing.assert_close(g["nodes"][0, j].detach(), want, rtol=1e-5, atol=1e-6)
    assert len(eps[0].visited) == 4 and len(maps[0]) > 4  # visited and observed-only nodes both checked
    assert not g["nodes"][0, 0].any()  # the stop row
