"""Pre-training and fine-tuning: kill-and-resume gives the uninterrupted run's weights, the same
seed the same weights, the best checkpoint and its log, and predictions in the leaderboard format."""

from __future__ import annotations

import copy
import csv

import pytest
import torch

from panogenpp.agent import finetune, predict, pretrain
from panogenpp.config import merge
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
    return pretrain(cfg, connectivity_dir=world["world"] / "connectivity",
                    annotations=[world["world"] / "annotations" / "R2R_train.json"], features=world["features"],
                    generated=["gen"], tokenizer_dir=tok or world["tok"], out_dir=out, seed=seed)


def run_finetune(world, out, init=None, **over):
    cfg = copy.deepcopy(CFG)
    cfg["finetune"].update(over)
    ann = world["world"] / "annotations"
    return finetune(cfg, connectivity_dir=world["world"] / "connectivity", train_annotations=[ann / "R2R_train.json"],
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


def test_pretrain_resume_and_determinism(agent_world, tmp_path):
    run_pretrain(agent_world, tmp_path / "full")
    assert run_pretrain(agent_world, tmp_path / "killed", stop_after=2) == {"iterations": None, "stopped": True}
    assert not (tmp_path / "killed" / "model.pt").exists()
    assert (tmp_path / "killed" / "ckpt" / "last.pt").exists()
    run_pretrain(agent_world, tmp_path / "killed")  # resumes at iteration 2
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
    texts = [e["instruction"] for e in expand_episodes(load_r2r(agent_world["world"] / "annotations" / "R2R_train.json"))]
    build_tokenizer(texts, merge(CFG, {"tokenizer": {"vocab_size": 60}}), tmp_path / "tok2")  # another vocabulary size
    run_pretrain(agent_world, tmp_path / "out", tok=tmp_path / "tok2")
    run_pretrain(agent_world, tmp_path / "fresh", tok=tmp_path / "tok2")
    after = weights(tmp_path / "out" / "model.pt")
    assert same(after, weights(tmp_path / "fresh" / "model.pt"))
    key = "text.embeddings.word_embeddings.weight"
    assert after[key].shape[0] < before[key].shape[0]  # the new vocabulary, not the old checkpoint


def test_finetune_keeps_best_checkpoint_resumes_and_predicts(agent_world, tmp_path):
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
    best = 2 if srs[0] >= srs[1] else 4                       # a tie keeps the earlier
    assert result["best_iteration"] == best and result["best_sr"] == max(srs)

    run_finetune(agent_world, tmp_path / "killed", init=init, stop_after=2)
    run_finetune(agent_world, tmp_path / "killed", init=init)
    assert same(weights(tmp_path / "ft" / "ckpt" / "last.pt")["model"], weights(tmp_path / "killed" / "ckpt" / "last.pt")["model"])
    assert same(weights(tmp_path / "ft" / "best.pt"), weights(tmp_path / "killed" / "best.pt"))

    ann = agent_world["world"] / "annotations" / "R2R_val_unseen.json"
    preds = predict(CFG, checkpoint=tmp_path / "ft" / "best.pt", connectivity_dir=agent_world["world"] / "connectivity",
                    annotations=ann, features_path=agent_world["features"]["original"], tokenizer_dir=agent_world["tok"])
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
    assert result["best_sr"] == max(gps) and result["best_iteration"] == (2 if gps[0] >= gps[1] else 4)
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
    runs = {"none": {}, "both": {"feat_dropout": 0.4, "dropout": 0.5}, "again": {"feat_dropout": 0.4, "dropout": 0.5},
            "feat": {"feat_dropout": 0.4}, "model": {"dropout": 0.5}}
    last = {}
    for name, over in runs.items():
        run_finetune(agent_world, tmp_path / name, init=init, **over)
        last[name] = weights(tmp_path / name / "ckpt" / "last.pt")["model"]
    assert same(last["both"], last["again"])
    for name in ("both", "feat", "model"):
        assert not same(last[name], last["none"]), name
