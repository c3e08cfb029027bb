"""DUET fine-tuning (Algorithm 2, lines 8-16) and greedy prediction.

Each iteration: a teacher-forced rollout (the agent follows the annotated path, which on R4R
is not the shortest one) weighted by lambda_tf, plus, weighted by lambda_sample (DUET's 1), a
rollout whose actions are sampled from the agent's fused logits with the pseudo interactive
demonstrator's choice as the target at every step (j minimising d(current, j) + d(j, goal)); it
stops at the goal, as DUET's training rollouts do.  Dropout: feat_dropout on the view features
(DUET's --feat_dropout) and agent.model.dropout in the model, as in pre-training (DUET's
--dropout reaches only its Critic, which dagger training never uses; its navigation model keeps
bert-base-uncased's 0.1); validation has neither.  Visited viewpoints' features are replaced by a
generated set's with probability replace_prob.  Every eval_every iterations the agent is scored greedily on the
validation splits with panogenpp.eval, and once before the first iteration (the log's iteration 0:
where the curve starts); the fine-tuned checkpoint with the best val_unseen SR (GP on CVDN) is kept
(on a tie, the later one: DUET's and PanoGen's `>=`).
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..eval import aggregate, score_predictions
from ..seeding import derive_seed, rng
from .env import Features, teacher_path
from ..io import run_fingerprint
from .training import build_agent, episodes_and_graphs, load_weights, run_config, save_state, train


@torch.inference_mode()  # no autograd bookkeeping at all (validation's share of fine-tuning is large)
def greedy(agent, episodes: list[dict], batch_size: int) -> list[dict]:
    """Leaderboard predictions [{instr_id, trajectory: [[vp, heading, elevation], ...]}], and on
    REVERIE `pred_objid`: the object grounded where the agent stopped (-1 where it sees none)."""
    agent.model.eval()
    out = []
    for s in range(0, len(episodes), batch_size):
        _, eps = agent.rollout(episodes[s:s + batch_size], "greedy")
        for e in eps:
            item = {"instr_id": e.instr_id, "trajectory": e.trajectory()}
            if agent.features.objects is not None:
                item["pred_objid"] = e.grounded.get(e.current, -1)
            out.append(item)
    return out


def finetune(cfg: dict, *, connectivity_dir, train_annotations, val_annotations: dict, features: dict,
             generated: list, replace_prob: float, tokenizer_dir, init, out_dir, seed: int, select: str = "SR",
             objects: dict | None = None) -> dict:
    """See panogenpp.agent.  select: the val_unseen metric the kept checkpoint is best at (SR; GP
    on CVDN, validated beside SR). objects: REVERIE's object features, keyed as `features` (RGS
    is validated beside SR). Returns {"best_iteration", "best_sr" (that metric at the best),
    "val": {metric_split: value at best}}."""
    fcfg = cfg["finetune"]
    episodes, graphs = episodes_and_graphs(train_annotations, connectivity_dir)
    val = {split: episodes_and_graphs([p], connectivity_dir) for split, p in val_annotations.items()}
    for eps, g in val.values():
        graphs.update(g)
    feats = Features(features, generated, replace_prob if generated else 0.0,
                     keep_per_episode=bool(fcfg["keep_per_episode"]),
                     replace_candidates=bool(fcfg["replace_candidates"]), seed=seed, stage="finetune",
                     objects=objects)
    agent = build_agent(cfg, feats, graphs, tokenizer_dir, seed)
    agent.feat_dropout = float(fcfg["feat_dropout"])
    if init:
        load_weights(agent.model, init)
    # validation always sees the original environments
    original = Features({"original": features["original"]},
                        objects=None if objects is None else {"original": objects["original"]})
    val_agent = type(agent)(agent.model, agent.tokenizer, original, graphs, agent.max_text, agent.max_steps,
                            agent.device, max_objects=agent.max_objects)
    batch_size = min(int(fcfg["batch_size"]), len(episodes))
    lam, lam_sample = float(fcfg["lambda_tf"]), float(fcfg["lambda_sample"])
    eval_batch = int(fcfg["eval_batch_size"])
    out_dir = Path(out_dir)
    split_key = "val_unseen" if "val_unseen" in val else next(iter(val), None)

    def step(it):
        r = rng(seed, "finetune", it)
        batch = [episodes[i] for i in r.choice(len(episodes), batch_size, replace=False)]
        batch = [teacher_path(graphs[e["scan"]], e, rng(seed, "finetune", it, "teacher", e["instr_id"]),
                              float(fcfg["ndh_navigator_path"]), bool(fcfg["reverie_multi_endpoints"])) for e in batch]
        if not lam_sample:  # teacher forcing alone
            tf, _ = agent.rollout(batch, "teacher", it)
            return {"loss": lam * tf, "loss_tf": tf.item(), "loss_pid": 0.0}
        gen = torch.Generator(agent.device).manual_seed(derive_seed(seed, "finetune", it, "sample") % 2**63)
        (tf, pid), _ = agent.rollouts(batch, ("teacher", "sample"), it, gen)  # side by side: one model call a step
        return {"loss": lam * tf + lam_sample * pid, "loss_tf": tf.item(), "loss_pid": pid.item()}

    metrics = ("SR",) + ((select,) if select != "SR" else ()) + (("RGS",) if objects else ())

    def validate() -> dict:
        out = {}
        for split, (eps, _) in val.items():
            scores = aggregate(score_predictions(greedy(val_agent, eps, eval_batch), eps, graphs))
            out.update({f"{m.lower()}_{split}": scores[m] for m in metrics})
        return out

    def after(it, row, extra):
        if it % int(fcfg["eval_every"]) and it != int(fcfg["iterations"]):
            return
        row.update(validate())
        score = row.get(f"{select.lower()}_{split_key}", 0.0)  # no validation split: the first checkpoint is kept
        if "best_sr" not in extra or score >= extra["best_sr"]:  # a tie keeps the later, as DUET's
            extra.update(best_sr=score, best_iteration=it,
                         best_val={k: v for k, v in row.items() if k.split("_")[0] in {m.lower() for m in metrics}})
            save_state(out_dir / "best.pt", agent.model.state_dict())

    cfg_run = {**fcfg, "checkpoint_every": fcfg["eval_every"]}  # a checkpoint at each validation
    fp = run_fingerprint({"agent": run_config(cfg), "seed": seed, "replace_prob": replace_prob},
                         connectivity=connectivity_dir, train=train_annotations, val=val_annotations, features=features,
                         generated=generated, tokenizer=tokenizer_dir, init=init, objects=objects)
    # iteration 0, the pre-trained agent, starts the validation curve; only fine-tuned checkpoints are kept
    extra = train("finetune", cfg_run, agent.model, seed, out_dir, step, after, log_name="log.csv", fingerprint=fp,
                  before=validate)
    # of this process's iterations (a resumed run counts the ones after its checkpoint)
    print(f"finetune: {feats.replaced_share:.3f} of {feats.observed} observations from a generated set "
          f"(replace_prob {replace_prob}{'' if generated else ', no generated set'})")
    if extra is None:
        return {"stopped": True, "replaced_share": feats.replaced_share}
    return {"stopped": False, "best_iteration": extra["best_iteration"], "best_sr": extra["best_sr"],
            "val": extra["best_val"], "replaced_share": feats.replaced_share}


def predict(cfg: dict, *, checkpoint, connectivity_dir, annotations, features_path, tokenizer_dir,
            objects_path=None) -> list[dict]:
    """Greedy predictions of the agent at `checkpoint` for every episode of `annotations` (with
    `objects_path`, REVERIE's object features, and pred_objid)."""
    episodes, graphs = episodes_and_graphs([annotations], connectivity_dir)
    feats = Features({"original": features_path}, objects=None if objects_path is None else {"original": objects_path})
    agent = build_agent(cfg, feats, graphs, tokenizer_dir)
    load_weights(agent.model, checkpoint)
    return greedy(agent, episodes, int(cfg["finetune"]["eval_batch_size"]))
