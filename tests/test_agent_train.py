"""Pre-training and fine-tuning: kill-and-resume gives the uninterrupted run's weights, the same
seed the same weights, the best checkpoint and its log, and predictions in the leaderboard format."""

from __future__ import annotations

import copy
import csv
import importlib

import pytest
import torch

from panogenpp.agent import finetune, predict, pretrain
from panogenpp.config import AGENT_KEYS, merge, pick
from panogenpp.errors import PanogenError
from panogenpp.eval import score_predictions
from panogenpp.mp3d import expand_episodes, load_r2r
from test_agent_model import TINY, agent_world  # noqa: F401  (agent_world: the shared fixture)

CFG = merge(TINY, {
    # DUET's pre-training schedule (warm-up, linear decay, weight decay): a resumed run must pick it up
    "pretrain": {"iterations": 4, "batch_size": 4, "lr": 1e-3, "checkpoint_every": 2,
                 "lr_schedule": "linear", "warmup": 1, "weight_decay": 0.01,
                 "tasks": {"mlm": 1, "mrm": 1, "sap": 1}, "generated_prob": 0.5},
    "finetune": {"iterations": 4, "batch_size": 2, "lr": 1e-3, "lambda_tf": 0.2, "max_steps": 4, "eval_every": 2}})


def run_pretrain(world, out, seed=0, tok=None, **over):
    cfg = copy.deepcopy(CFG)
    cfg["pretrain"].update(over)
    # the keys rule agent_pretrain passes (AGENT_KEYS): a key the library reads and the rule leaves out fails here
    return pretrain(pick(cfg, AGENT_KEYS["pretrain"]), connectivity_dir=world["world"] / "connectivity",
                    annotations=[world["world"] / "annotations" / "R2R_train.json"], features=world["features"],
                    generated=["gen"], tokenizer_dir=tok or world["tok"], out_dir=out, seed=seed)


def run_finetune(world, out, init=None, model=None, **over):
    cfg = copy.deepcopy(CFG)
    cfg["finetune"].update(over)
    cfg["model"].update(model or {})
    ann = world["world"] / "annotations"
    return finetune(pick(cfg, AGENT_KEYS["finetune"]), connectivity_dir=world["world"] / "connectivity",
                    train_annotations=[ann / "R2R_train.json"],
                    val_annotations={"val_seen": ann / "R2R_val_seen.json", "val_unseen": ann / "R2R_val_unseen.json"},
                    features=world["features"], generated=["gen"], replace_prob=0.5, tokenizer_dir=world["tok"],
                    init=init, out_dir=out, seed=0)


def weights(path):
    return torch.load(path, weights_only=True)


def same(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_learning_rate_schedules_by_hand():
    from panogenpp.agent.training import lr_scheduler

    def lrs(**scfg):
        opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=0.1)
        sched, out = lr_scheduler(opt, {"iterations": 10, **scfg}), []
        for _ in range(10):
            out.append(opt.param_groups[0]["lr"])
            opt.step()
            sched.step()
        return out

    # warm-up from 0 over 2 iterations, then down to 0 at iteration 10 in 8 equal steps
    assert lrs(lr_schedule="linear", warmup=2) == pytest.approx([0, 0.05, 0.1] + [0.1 * k / 8 for k in range(7, 0, -1)])
    assert lrs(lr_schedule="constant", warmup=4) == pytest.approx([0, 0.025, 0.05, 0.075] + [0.1] * 6)
    assert lrs(lr_schedule="constant", warmup=0) == [0.1] * 10  # the default: the optimiser's lr, untouched


def test_pretrain_resume_and_determinism(agent_world, tmp_path, capsys):
    run_pretrain(agent_world, tmp_path / "full")
    assert run_pretrain(agent_world, tmp_path / "killed", stop_after=2) == {"iterations": None, "stopped": True}
    assert not (tmp_path / "killed" / "model.pt").exists()
    assert (tmp_path / "killed" / "ckpt" / "last.pt").exists()
    capsys.readouterr()
    run_pretrain(agent_world, tmp_path / "killed")  # resumes at iteration 2 (stop_after is not in the fingerprint)
    assert "starting again" not in capsys.readouterr().err
    full, resumed = weights(tmp_path / "full" / "model.pt"), weights(tmp_path / "killed" / "model.pt")
    assert same(full, resumed)
    with open(tmp_path / "full" / "loss.csv") as f:
        rows = list(csv.DictReader(f))
    with open(tmp_path / "killed" / "loss.csv") as f:
        assert list(csv.DictReader(f)) == rows
    assert [r["iteration"] for r in rows] == ["1", "2", "3", "4"]
    run_pretrain(agent_world, tmp_path / "again")
    assert same(full, weights(tmp_path / "again" / "model.pt"))
    # same config, same bytes: torch.save would name its archive after the random temporary
    assert (tmp_path / "again" / "model.pt").read_bytes() == (tmp_path / "full" / "model.pt").read_bytes()
    run_pretrain(agent_world, tmp_path / "other", seed=1)
    assert not same(full, weights(tmp_path / "other" / "model.pt"))


def test_a_rerun_with_a_new_input_starts_again(agent_world, tmp_path):
    """Snakemake reruns a job whose input changed; its old checkpoint must not be resumed."""
    from panogenpp.agent import build_tokenizer

    run_pretrain(agent_world, tmp_path / "out")  # finished: ckpt/last.pt at the last iteration
    before = weights(tmp_path / "out" / "model.pt")
    texts = [e["instruction"]
             for e in expand_episodes(load_r2r(agent_world["world"] / "annotations" / "R2R_train.json"))]
    build_tokenizer(texts, merge(CFG, {"tokenizer": {"vocab_size": 60}}), tmp_path / "tok2")  # another vocabulary size
    run_pretrain(agent_world, tmp_path / "out", tok=tmp_path / "tok2")
    run_pretrain(agent_world, tmp_path / "fresh", tok=tmp_path / "tok2")
    after = weights(tmp_path / "out" / "model.pt")
    assert same(after, weights(tmp_path / "fresh" / "model.pt"))
    key = "text.embeddings.word_embeddings.weight"
    assert after[key].shape[0] < before[key].shape[0]  # the new vocabulary, not the old checkpoint


def test_a_checkpoint_of_another_layout_starts_again(agent_world, tmp_path, capsys):
    """A checkpoint written before the model changed shape (same config and inputs) is not resumed."""
    run_pretrain(agent_world, tmp_path / "full")
    run_pretrain(agent_world, tmp_path / "old")  # finished: a rerun would only load its last checkpoint
    ckpt = tmp_path / "old" / "ckpt" / "last.pt"
    state = weights(ckpt)
    state["model"]["loc.0.weight"] = state["model"]["loc.0.weight"][:, :4]  # the 4-wide angle input of before
    torch.save(state, ckpt)
    capsys.readouterr()
    run_pretrain(agent_world, tmp_path / "old")
    assert "holds another model or optimiser layout; starting again" in capsys.readouterr().err
    assert same(weights(tmp_path / "full" / "model.pt"), weights(tmp_path / "old" / "model.pt"))


def test_pretraining_exempts_duets_no_decay_parameters_and_finetuning_none(agent_world, tmp_path):
    """DUET's build_optimizer (pretrain_src/optim/misc.py): no weight decay on names holding "bias" or
    "LayerNorm.weight", i.e. the biases and the LayerNorms of its BERT layers (text, cross-modal, MLM
    head); its fine-tuning (agent_base.py) gives AdamW every parameter alike."""
    from panogenpp.agent.training import param_groups
    from test_agent_model import make_agent

    model = make_agent(agent_world)[0].model
    names = {id(p): n for n, p in model.named_parameters()}
    decayed, exempt = param_groups("pretrain", model)
    off = {names[id(p)] for p in exempt["params"]}
    assert exempt["weight_decay"] == 0.0 and "weight_decay" not in decayed
    assert {n for n in off if not n.endswith("bias")} == {
        "text.embeddings.LayerNorm.weight", "text.encoder.layer.0.attention.output.LayerNorm.weight",
        "text.encoder.layer.0.output.LayerNorm.weight", "mlm_head.2.weight",
        *(f"{b}_layers.0.{n}.weight" for b in ("global", "local")
          for n in ("norms.0", "norms.1", "norms.2", "lang_norms.0", "lang_norms.1"))}
    assert {n for n in names.values() if n.endswith("bias")} <= off  # in_proj_bias too
    assert {"dist_bias.weight", "img.1.weight", "loc.1.weight", "pano.norm.weight", "mrm_head.2.weight"}.isdisjoint(off)
    assert len(decayed["params"]) + len(off) == len(names)
    assert [len(g["params"]) for g in param_groups("finetune", model)] == [len(names)]
    run_pretrain(agent_world, tmp_path / "pre", iterations=1)  # CFG: weight_decay 0.01
    groups = weights(tmp_path / "pre" / "ckpt" / "last.pt")["optimizer"]["param_groups"]
    assert [g["weight_decay"] for g in groups] == [0.01, 0.0] and len(groups[1]["params"]) == len(off)


def test_finetune_keeps_best_checkpoint_resumes_and_predicts(agent_world, tmp_path, capsys):
    run_pretrain(agent_world, tmp_path / "pre", iterations=2)
    init = tmp_path / "pre" / "model.pt"
    result = run_finetune(agent_world, tmp_path / "ft", init=init)
    with open(tmp_path / "ft" / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["iteration"] for r in rows] == ["0", "1", "2", "3", "4"]
    evaluated = [r for r in rows if r["sr_val_unseen"]]
    assert [r["iteration"] for r in evaluated] == ["0", "2", "4"]  # 0: the pre-trained agent, not a candidate
    assert rows[0]["loss"] == ""
    srs = [float(r["sr_val_unseen"]) for r in evaluated[1:]]
    best = 2 if srs[0] > srs[1] else 4                        # a tie keeps the later (DUET's >=)
    assert result["best_iteration"] == best and result["best_sr"] == max(srs)

    run_finetune(agent_world, tmp_path / "killed", init=init, stop_after=2)
    capsys.readouterr()
    run_finetune(agent_world, tmp_path / "killed", init=init)  # resumes at iteration 2
    assert "starting again" not in capsys.readouterr().err
    assert same(weights(tmp_path / "ft" / "ckpt" / "last.pt")["model"],
                weights(tmp_path / "killed" / "ckpt" / "last.pt")["model"])
    assert same(weights(tmp_path / "ft" / "best.pt"), weights(tmp_path / "killed" / "best.pt"))

    ann = agent_world["world"] / "annotations" / "R2R_val_unseen.json"
    preds = predict(pick(CFG, AGENT_KEYS["predict"]), checkpoint=tmp_path / "ft" / "best.pt",
                    connectivity_dir=agent_world["world"] / "connectivity",
                    annotations=ann, features_path=agent_world["features"]["original"],
                    tokenizer_dir=agent_world["tok"])
    episodes = expand_episodes(load_r2r(ann))
    assert [p["instr_id"] for p in preds] == [e["instr_id"] for e in episodes]
    for p, e in zip(preds, episodes):
        assert p["trajectory"][0][0] == e["path"][0]
        assert all(len(point) == 3 for point in p["trajectory"])
    rows = score_predictions(preds, episodes, agent_world["world"] / "connectivity")
    # predict reproduces the validation that chose the best checkpoint
    assert 100 * sum(r["SR"] for r in rows) / len(rows) == pytest.approx(result["val"]["sr_val_unseen"])


def test_cvdn_finetuning_keeps_the_best_goal_progress_and_scores_the_region(agent_world, tmp_path):
    """CVDN as PanoGen runs DUET on it: the world's NDH items (the dialog, then the target, as the
    text, its end kept), the teacher on the navigator's path or to a random end viewpoint
    (test_conformance), the checkpoint kept by val_unseen GP (logged beside SR), and predictions
    scored as CVDN is (GP by the nearest end pano)."""
    from panogenpp.agent.text import encode, load_tokenizer
    from panogenpp.eval import load_episodes

    cfg = copy.deepcopy(CFG)
    ann, conn = agent_world["world"] / "annotations", agent_world["world"] / "connectivity"
    result = finetune(cfg, connectivity_dir=conn, train_annotations=[ann / "NDH_train.json"],
                      val_annotations={"val_unseen": ann / "NDH_val_unseen.json"}, features=agent_world["features"],
                      generated=["gen"], replace_prob=0.5, tokenizer_dir=agent_world["tok"], init=None,
                      out_dir=tmp_path / "ft", seed=0, select="GP")
    with open(tmp_path / "ft" / "log.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["gp_val_unseen"]]
    assert [r["iteration"] for r in rows] == ["0", "2", "4"] and all(r["sr_val_unseen"] for r in rows)
    gps = [float(r["gp_val_unseen"]) for r in rows[1:]]
    assert result["best_sr"] == max(gps) and result["best_iteration"] == (2 if gps[0] > gps[1] else 4)
    episodes = load_episodes(ann / "NDH_val_unseen.json", conn)
    preds = predict(cfg, checkpoint=tmp_path / "ft" / "best.pt", connectivity_dir=conn,
                    annotations=ann / "NDH_val_unseen.json", features_path=agent_world["features"]["original"],
                    tokenizer_dir=agent_world["tok"])
    scored = score_predictions(preds, episodes, conn)
    assert sum(r["GP"] for r in scored) / len(scored) == pytest.approx(result["val"]["gp_val_unseen"])
    # a dialog longer than the text length keeps its latest turns and the target, last
    tok = load_tokenizer(agent_world["tok"], 8)
    long = episodes[0]["instruction"]
    assert long.endswith(f"Find the {episodes[0]['target']}.")
    ids, _ = encode(tok, [long], 8, keep_end=True)
    assert ids[0, -2].item() == tok(long)["input_ids"][-2] and ids[0, 1].item() != tok(long)["input_ids"][1]


def test_finetune_by_teacher_forcing_alone(agent_world, tmp_path):
    """lambda_sample 0: no sampled rollout; the loss is lambda_tf times the teacher's, and the
    iterations draw the same batches as the full recipe (its teacher loss at iteration 1 is the same)."""
    run_pretrain(agent_world, tmp_path / "pre", iterations=2)
    init = tmp_path / "pre" / "model.pt"
    run_finetune(agent_world, tmp_path / "tf", init=init, lambda_sample=0.0)
    run_finetune(agent_world, tmp_path / "both", init=init)
    logs = {}
    for name in ("tf", "both"):
        with open(tmp_path / name / "log.csv") as f:
            logs[name] = [r for r in csv.DictReader(f) if r["loss"]]
    assert all(float(r["loss_pid"]) == 0.0 for r in logs["tf"])
    assert all(float(r["loss"]) == pytest.approx(0.2 * float(r["loss_tf"])) for r in logs["tf"])
    assert all(float(r["loss_pid"]) > 0 for r in logs["both"])
    assert float(logs["tf"][0]["loss_tf"]) == pytest.approx(float(logs["both"][0]["loss_tf"]))


def test_sap_samples_that_draw_nothing_are_one_clear_error(agent_world, tmp_path):
    with pytest.raises(PanogenError, match=r"agent.pretrain.sap_samples: .*give ratios for full, prefix, off_path"):
        run_pretrain(agent_world, tmp_path / "pre", sap_samples={"full": 0, "prefix": 0, "off_path": 0})
    assert not (tmp_path / "pre" / "model.pt").exists()


def test_finetune_dropouts_are_seeded_and_each_changes_training(agent_world, tmp_path):
    """DUET's fine-tuning dropouts (features, model): a run with them repeats to the bit, and each
    one alone trains other weights than none (the pre-trained weights load whatever the dropout)."""
    run_pretrain(agent_world, tmp_path / "pre", iterations=2)
    init = tmp_path / "pre" / "model.pt"
    runs = {"none": {}, "both": {"feat_dropout": 0.4, "model": {"dropout": 0.1}},
            "again": {"feat_dropout": 0.4, "model": {"dropout": 0.1}},
            "feat": {"feat_dropout": 0.4}, "model": {"model": {"dropout": 0.1}}}
    last = {}
    for name, over in runs.items():
        run_finetune(agent_world, tmp_path / name, init=init, **over)
        last[name] = weights(tmp_path / name / "ckpt" / "last.pt")["model"]
    assert same(last["both"], last["again"])
    for name in ("both", "feat", "model"):
        assert not same(last[name], last["none"]), name


def test_finetuning_keeps_the_model_dropout_and_duets_optimiser(agent_world, tmp_path, monkeypatch):
    """DUET's --dropout reaches only its Critic: fine-tuning runs every hidden and attention dropout
    at agent.model.dropout (bert-base's 0.1), feat_dropout on the features; AdamW with the stage's
    betas and weight decay (DUET's fine-tuning: torch's defaults)."""
    ft_module = importlib.import_module("panogenpp.agent.finetune")  # the module, not the function

    built = []
    build = ft_module.build_agent
    monkeypatch.setattr(ft_module, "build_agent", lambda *a, **k: built.append(build(*a, **k)) or built[-1])
    run_finetune(agent_world, tmp_path / "ft", model={"dropout": 0.1}, feat_dropout=0.4, iterations=2,
                 betas=[0.9, 0.999], weight_decay=0.01)
    model = built[0].model
    ps = [m.p for m in model.modules() if isinstance(m, torch.nn.Dropout)]
    ps += [m.dropout for m in model.modules() if isinstance(m, torch.nn.MultiheadAttention)]
    assert len(ps) > 10 and set(ps) == {0.1}
    assert model.text.config.hidden_dropout_prob == model.text.config.attention_probs_dropout_prob == 0.1
    assert built[0].feat_dropout == 0.4
    group = weights(tmp_path / "ft" / "ckpt" / "last.pt")["optimizer"]["param_groups"][0]
    assert tuple(group["betas"]) == (0.9, 0.999) and group["weight_decay"] == 0.01


def test_r2r_pretraining_draws_sap_by_its_own_off_path_setting(agent_world, tmp_path, monkeypatch):
    pre_module = importlib.import_module("panogenpp.agent.pretrain")

    seen = []
    draw = pre_module.sap_samples
    monkeypatch.setattr(pre_module, "sap_samples", lambda *a: seen.append(a[-1]) or draw(*a))
    run_pretrain(agent_world, tmp_path / "pre", iterations=1, tasks={"mlm": 0, "mrm": 0, "sap": 1})
    assert seen == ["prefix"]  # config.yaml's sap_off_path.r2r: DUET's R2RTextPathData
    with pytest.raises(PanogenError, match=r"agent.pretrain.sap_off_path: 'back': give one of prefix, walk"):
        run_pretrain(agent_world, tmp_path / "bad", sap_off_path={"r2r": "back", "reverie": "walk"})


def write_extra(path, world, tok_dir, lines=None):
    """A small file in DUET's pre-training layout (R2R_*_enc.jsonl) from the world's R2R_train paths."""
    import json

    from panogenpp.agent.text import load_tokenizer

    tok = load_tokenizer(tok_dir, 80)
    episodes = expand_episodes(load_r2r(world / "annotations" / "R2R_train.json"))[:3]
    items = [{"instr_id": f"aug_{k}", "scan": e["scan"], "path": e["path"], "heading": e["heading"],
              "instr_encoding": tok(e["instruction"])["input_ids"]} for k, e in enumerate(episodes)]
    path.write_text("\n".join(lines if lines is not None else [json.dumps(x) for x in items]) + "\n")
    return episodes, items, tok


def test_extra_instructions_in_duets_pretraining_layout_join_r2r_pretraining(agent_world, tmp_path, monkeypatch):
    pre_module = importlib.import_module("panogenpp.agent.pretrain")
    from panogenpp.agent.extra import load_extra_instructions

    conn = agent_world["world"] / "connectivity"
    episodes, items, tok = write_extra(tmp_path / "aug.jsonl", agent_world["world"], agent_world["tok"])
    loaded = load_extra_instructions(tmp_path / "aug.jsonl", conn, tok)
    assert [e["instr_id"] for e in loaded] == ["aug_0", "aug_1", "aug_2"]
    for e, x, original in zip(loaded, items, episodes):
        assert (e["scan"], e["path"], e["heading"]) == (x["scan"], x["path"], x["heading"])
        assert tok(e["instruction"])["input_ids"] == x["instr_encoding"]  # decoded, encoded again: the same ids
    batches = []
    monkeypatch.setattr(pre_module, "task_loss", lambda agent, task, batch, *a: batches.append(batch) or
                        torch.zeros((), requires_grad=True))
    run_pretrain(agent_world, tmp_path / "pre", iterations=30, extra_instructions=[str(tmp_path / "aug.jsonl")])
    drawn = {e["instr_id"] for b in batches for e in b}
    assert {"aug_0", "aug_1", "aug_2"} & drawn and drawn - {"aug_0", "aug_1", "aug_2"}


@pytest.mark.parametrize("line, message", [
    ('[{"path_id": 1}]', r"line 1: not a JSON object"),                       # R2R's JSON list layout
    ('{"instr_id": "a", "scan": "SCAN", "path": [], "heading": 0}', r"line 1: field 'instr_encoding' is missing"),
    ('{"instr_id": "a", "scan": "SCAN", "path": "x", "heading": 0, "instr_encoding": [2]}',
     r"line 1: field 'path' is str, not list"),
    ('{"instr_id": "a", "scan": "nope", "path": ["x"], "heading": 0, "instr_encoding": [2]}',
     r"line 1: field 'scan' 'nope' is not in .*scans.txt"),
    ('{"instr_id": "a", "scan": "SCAN", "path": ["START", "FAR"], "heading": 0, "instr_encoding": [2]}',
     r"line 1: field 'path\[1\]' .* is not a neighbour of path\[0\]"),
    ('{"instr_id": "a", "scan": "SCAN", "path": ["START"], "heading": 0, "instr_encoding": [99999]}',
     r"line 1: field 'instr_encoding' holds 99999, not a token id of the agent's tokenizer"),
])
def test_an_extra_instructions_file_of_another_layout_is_one_line(agent_world, tmp_path, line, message):
    from panogenpp.agent.extra import load_extra_instructions
    from panogenpp.agent.text import load_tokenizer
    from panogenpp.mp3d import load_graph

    conn = agent_world["world"] / "connectivity"
    item = expand_episodes(load_r2r(agent_world["world"] / "annotations" / "R2R_train.json"))[0]
    graph = load_graph(conn, item["scan"])
    far = next(v for v in graph.viewpoints if v != item["path"][0] and v not in graph.neighbours(item["path"][0]))
    line = line.replace("SCAN", item["scan"]).replace("START", item["path"][0]).replace("FAR", far)
    (tmp_path / "bad.jsonl").write_text(line + "\n")
    with pytest.raises(PanogenError, match=rf"{tmp_path / 'bad.jsonl'}: {message}"):
        load_extra_instructions(tmp_path / "bad.jsonl", conn, load_tokenizer(agent_world["tok"], 80))
