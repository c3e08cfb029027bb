"""An agent iteration's cost on the study's sizes (configs/study.yaml's agent: hidden 64, one layer
each, fine-tuning batch 16 and 10 steps, text up to 200 tokens): seconds per fine-tuning iteration
(teacher-forced + sampled rollout, its backward and step), per pre-training iteration, and per
greedy validation of R2R val_unseen (540 episodes, eval_batch_size 64), each timed apart, without
validation inside the training loops.

The code under test comes first on the path (CODE, default this checkout), so two checkouts time
the same work on the same inputs; the inputs are made by this checkout (`prepare`) once:
the study world's houses and episodes (skyboxes of 8 px: the agent reads no pixels), random
features of the study's widths (128 + 39 logits) for every viewpoint, a generated set for every
training viewpoint (fine-tuning at p = 0.5, as the study's augmented rows), and the tokenizer.

Run: python benchmarks/bench_agent_iteration.py prepare DIR
     CODE=/path/to/checkout python benchmarks/bench_agent_iteration.py time DIR [--iterations 10]
     CODE=/path/to/checkout python benchmarks/bench_agent_iteration.py study S [--iterations 10]
(`study`: fine-tuning alone on the study's own work, S a finished study run folder: see study_job;
alternate the two checkouts' runs; figures go to benchmarks/RESULTS.md by hand). A training
stage's figure runs from its first iteration's start to its last's (set-up and the last checkpoint
left out: about half a second); greedy validation's is the whole call. The CPU time of the process
is the figure on a shared machine, where contention inflates wall time.
"""
import argparse
import copy
import importlib
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, os.environ.get("CODE", str(ROOT)))

import numpy as np  # noqa: E402
import yaml  # noqa: E402

STUDY = ROOT / "configs" / "study.yaml"


def prepare(out: Path):
    from panogenpp.agent import build_tokenizer
    from panogenpp.config import load_config
    from panogenpp.features import write_shard
    from panogenpp.mp3d import expand_episodes, load_graph, load_r2r, load_scans
    from panogenpp.world import plan, write_annotations, write_scan

    cfg = load_config(STUDY)
    wcfg = copy.deepcopy(cfg["world"])
    wcfg["skybox"].update(size=8, small=False)
    world = out / "world"
    entries = plan(cfg["seed"], wcfg)
    if not (world / "annotations").exists():  # a world made before is kept (its houses take minutes)
        for e in entries:
            write_scan(cfg["seed"], wcfg, e, world, progress=False)
        write_annotations(cfg["seed"], wcfg, world)
    conn = world / "connectivity"
    train = {e["scan"] for e in entries if e["split"] == "train"}
    rng = np.random.default_rng(0)
    items = [(s, vp) for s in load_scans(conn / "scans.txt") for vp in load_graph(conn, s).nodes]
    attrs = {"feature_dim": 128, "logits_dim": 39}
    write_shard(out / "original.hdf5", [(s, vp, rng.standard_normal((36, 167))) for s, vp in items], 128, 96, 60,
                attrs)
    write_shard(out / "generated.hdf5", [(s, vp, rng.standard_normal((36, 167))) for s, vp in items if s in train],
                128, 96, 60, attrs)
    build_tokenizer([e["instruction"] for e in expand_episodes(load_r2r(world / "annotations" / "R2R_train.json"))],
                    cfg["agent"], out / "tokenizer")


def clocked(module) -> list:
    """Wrap `module.train` so that each iteration's start is clocked (wall, CPU): the iterations' own
    cost, without the set-up before them or the checkpoint after the last."""
    marks, inner = [], module.train

    def train(stage, scfg, model, seed, out_dir, step, *args, **kwargs):
        def clocked_step(it):
            marks.append((time.perf_counter(), time.process_time()))
            return step(it)
        return inner(stage, scfg, model, seed, out_dir, clocked_step, *args, **kwargs)

    module.train = train
    return marks


def study_agent() -> dict:
    """This checkout's resolved agent section (config.yaml + the study's overlay) read by the code under
    test as an overlay of its own config, so both codes do the same work (the rest of the study's config
    may hold keys an older code does not know)."""
    from panogenpp.config import load_config, merge

    agent = merge(yaml.safe_load((ROOT / "config.yaml").read_text())["agent"],
                  yaml.safe_load(STUDY.read_text())["agent"])
    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as f:
        yaml.safe_dump({"agent": agent}, f)
        f.flush()
        return copy.deepcopy(load_config(f.name)["agent"])


def study_job(args):
    """The study's own fine-tuning work: its outpainting row's seed 0 from that row's pre-trained model
    (a trained agent: its walks are a study job's, not an untrained one's), p = 0.5, the study's
    world, features and tokenizer, from the study run folder args.dir."""
    import panogenpp
    from panogenpp.agent import finetune

    s = Path(args.dir)
    world, work = s / "data" / "study_world", s / "work" / "study"
    cfg = study_agent()
    n = args.iterations
    cfg["finetune"].update(iterations=n, eval_every=n)
    from transformers import BertModel  # noqa: F401  (imported before the clocks start)
    marks = clocked(importlib.import_module("panogenpp.agent.finetune"))
    with tempfile.TemporaryDirectory() as tmp:
        res = finetune(cfg, connectivity_dir=world / "connectivity", train_annotations=[world / "annotations" /
                       "R2R_train.json"], val_annotations={}, features={
                           "original": work / "features" / "original.hdf5",
                           "outpaint": work / "features" / "outpaint.hdf5"},
                       generated=["outpaint"], replace_prob=0.5, tokenizer_dir=work / "agent" / "tokenizer",
                       init=work / "agent" / "pretrain" / "outpaint" / "seed0" / "model.pt", out_dir=Path(tmp),
                       seed=0)
    wall, cpu = ((b - a) / (len(marks) - 1) for a, b in zip(marks[0], marks[-1]))
    print(f"code {Path(panogenpp.__file__).parents[1]}: the study's fine-tuning, s/iteration (wall, CPU of this "
          f"process) {wall:.3f} {cpu:.3f}; replaced share {res['replaced_share']:.4f}, load {os.getloadavg()[0]:.1f}")


def timed(args):
    import panogenpp
    import torch
    from panogenpp.agent import finetune, pretrain
    from panogenpp.agent.env import Features
    from panogenpp.agent.training import build_agent, episodes_and_graphs
    from panogenpp.agent.finetune import greedy

    d = Path(args.dir)
    world = d / "world"
    ann, conn = world / "annotations", world / "connectivity"
    cfg = study_agent()
    n = args.iterations
    cfg["pretrain"].update(iterations=n, checkpoint_every=n)
    cfg["finetune"].update(iterations=n, eval_every=n)
    feats = {"original": d / "original.hdf5", "generated": d / "generated.hdf5"}
    common = dict(connectivity_dir=conn, features=feats, generated=["generated"], tokenizer_dir=d / "tokenizer",
                  seed=0)
    out = {}
    from transformers import BertModel  # noqa: F401  (imported before the clocks start: seconds, once per job)
    marks = {stage: clocked(importlib.import_module(f"panogenpp.agent.{stage}")) for stage in ("pretrain", "finetune")}
    with tempfile.TemporaryDirectory() as tmp:
        pretrain(cfg, annotations=[ann / "R2R_train.json"], out_dir=Path(tmp) / "pre", **common)
        res = finetune(cfg, train_annotations=[ann / "R2R_train.json"], val_annotations={}, replace_prob=0.5,
                       init=None, out_dir=Path(tmp) / "ft", **common)
        for stage, m in marks.items():  # from the first iteration's start to the last's: n - 1 whole iterations
            out[stage] = tuple((b - a) / (len(m) - 1) for a, b in zip(m[0], m[-1]))
        eps, graphs = episodes_and_graphs([ann / "R2R_val_unseen.json"], conn)
        agent = build_agent(cfg, Features({"original": feats["original"]}), graphs, d / "tokenizer")
        agent.model.load_state_dict(torch.load(Path(tmp) / "ft" / "best.pt", weights_only=True))
        t, c = time.perf_counter(), time.process_time()
        preds = greedy(agent, eps, int(cfg["finetune"]["eval_batch_size"]))
        out["greedy"] = time.perf_counter() - t, time.process_time() - c
    # a digest of the results, to compare across code versions (equal where the code keeps the results)
    moves = sum(len(p["trajectory"]) for p in preds)
    print(f"code {Path(panogenpp.__file__).parents[1]}: s/iteration (wall, CPU of this process) pretrain "
          f"{out['pretrain'][0]:.3f} {out['pretrain'][1]:.3f}, finetune {out['finetune'][0]:.3f} "
          f"{out['finetune'][1]:.3f}; greedy val_unseen ({len(preds)} episodes) {out['greedy'][0]:.2f} s "
          f"{out['greedy'][1]:.2f} s; replaced share {res['replaced_share']:.4f}, predicted path points {moves}, "
          f"load {os.getloadavg()[0]:.1f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("prepare", "time", "study"))
    ap.add_argument("dir")
    ap.add_argument("--iterations", type=int, default=10)
    args = ap.parse_args()
    {"prepare": lambda a: prepare(Path(a.dir)), "time": timed, "study": study_job}[args.what](args)


if __name__ == "__main__":
    main()
