"""What pre-training and fine-tuning share: building the agent from files, the seeded, resumable
optimisation loop (AdamW with the stage's betas, weight_decay and grad_clip) and atomic checkpoints.

Resuming: every iteration draws its batch and reseeds torch from (seed, stage, iteration), and a
checkpoint holds the model, the optimiser and the log (no RNG state), so a run killed after a
checkpoint and restarted ends with exactly the weights of an uninterrupted run. A checkpoint also
holds the fingerprint of the run's config and input files, and only the same run resumes from it:
Snakemake reruns a job when an input changed (a new tokenizer, new features), and that run must
start again rather than continue, or finish as, the old one."""

from __future__ import annotations

import csv
import math
import sys
import warnings
from pathlib import Path

import torch

from ..devices import torch_device
from ..errors import PanogenError, rebuild_command
from ..io import atomic_path, write_torch
from ..eval import load_episodes
from ..mp3d import load_graph
from ..seeding import derive_seed
from .env import Features
from .model import DUET, DUETConfig, no_weight_decay
from .text import load_tokenizer
from .walk import Agent


def run_config(cfg: dict) -> dict:
    """The agent config as a run's fingerprint sees it: stop_after only says where a run pauses, so
    the run resumed without it (or with another) is the same run."""
    return {**cfg, **{s: {k: v for k, v in cfg[s].items() if k != "stop_after"}
                      for s in ("pretrain", "finetune") if s in cfg}}  # a stage's rule passes only its keys


def episodes_and_graphs(paths, connectivity_dir) -> tuple[list[dict], dict]:
    """Episodes of R2R-family files (validated by panogenpp.eval) and their scans' graphs."""
    episodes = [e for p in paths for e in load_episodes(p, connectivity_dir)]
    if not episodes:
        raise PanogenError(f"{', '.join(map(str, paths))}: no episodes; check the annotation files")
    return episodes, {s: load_graph(connectivity_dir, s) for s in sorted({e["scan"] for e in episodes})}


def build_agent(cfg: dict, features: Features, graphs: dict, tokenizer_dir, seed: int = 0) -> Agent:
    """The agent with a freshly initialised DUET, its initial weights seeded from (seed, "init")."""
    device = torch_device(cfg["device"], "agent.device")
    torch.set_num_threads(int(cfg["threads"]))
    tokenizer = load_tokenizer(tokenizer_dir, cfg["model"]["max_text"])
    torch.manual_seed(derive_seed(seed, "init") % 2**63)
    mcfg = DUETConfig.from_config(cfg["model"], vocab_size=len(tokenizer), feature_dim=features.feature_dim,
                                  logits_dim=features.logits_dim, objects=features.objects is not None)
    model = DUET(mcfg).to(device)
    steps = int(cfg["finetune"]["max_steps"])
    if steps > mcfg.max_steps:  # the step embeddings would be indexed past their end
        raise PanogenError(f"agent.finetune.max_steps is {steps} but agent.model.max_steps is "
                           f"{mcfg.max_steps}: the model has step embeddings for that many steps; "
                           f"raise agent.model.max_steps to at least {steps} (pre-training reruns) or lower "
                           f"agent.finetune.max_steps")
    return Agent(model, tokenizer, features, graphs, mcfg.max_text, steps, device,
                 max_objects=int(cfg["max_objects"]))


def load_weights(model: torch.nn.Module, path) -> None:
    """A pre-trained model.pt or fine-tuned best.pt into `model`, or one line naming the file: one that
    is not a torch state dict (cut short, another file), or the weights of another agent.model."""
    retrain = f"train it again: {rebuild_command(path)}"
    if not Path(path).is_file():
        raise PanogenError(f"{path}: agent weights missing; {retrain}")
    try:
        with warnings.catch_warnings():  # a file not torch's own warns about its "pickle protocol" first
            warnings.simplefilter("ignore")
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises whatever its unpickler meets in a file not its own
        raise PanogenError(f"{path}: not a torch file of agent weights ({type(exc).__name__}); {retrain}") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PanogenError(f"{path}: not a state dict of agent weights; {retrain}")
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    if missing or unexpected:
        raise PanogenError(f"{path}: weights do not fit the configured model ({len(missing)} missing, "
                           f"{len(unexpected)} unexpected, e.g. {(missing + unexpected)[0]}); "
                           "use the same agent.model config as the run that wrote them")
    shaped = [k for k in own if tuple(state[k].shape) != tuple(own[k].shape)]
    if shaped:
        k = shaped[0]
        raise PanogenError(f"{path}: weights of another model size ({len(shaped)} tensors differ, e.g. {k} "
                           f"{tuple(state[k].shape)} against the configured {tuple(own[k].shape)}); "
                           "use the same agent.model config as the run that wrote them")
    model.load_state_dict(state)


def save_state(path, state: dict) -> None:
    write_torch(path, state)


def write_log(path, rows: list[dict]) -> None:
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)


def lr_scheduler(opt, scfg: dict):
    """transformers' schedules: a linear warm-up over `warmup` iterations, then the learning rate
    constant or decaying linearly to 0 at the last iteration (DUET's pre-training: 10,000 of 100,000)."""
    from transformers import get_constant_schedule_with_warmup, get_linear_schedule_with_warmup

    warmup = int(scfg["warmup"])
    if scfg["lr_schedule"] == "linear":
        return get_linear_schedule_with_warmup(opt, warmup, int(scfg["iterations"]))
    return get_constant_schedule_with_warmup(opt, warmup)


def param_groups(stage: str, model: torch.nn.Module) -> list[dict]:
    """AdamW's parameter groups: pre-training's exempts DUET's no-decay parameters (model.no_weight_decay,
    as pretrain_src/optim/misc.py); fine-tuning's decays every parameter, as DUET's agent_base.py passes
    them all to AdamW."""
    named = list(model.named_parameters())
    if stage != "pretrain":
        return [{"params": [p for _, p in named]}]
    return [{"params": [p for n, p in named if not no_weight_decay(n)]},
            {"params": [p for n, p in named if no_weight_decay(n)], "weight_decay": 0.0}]


def fits(state: dict, model: torch.nn.Module, opt) -> bool:
    """Whether a checkpoint's model and optimiser state have the shapes of `model` and `opt`."""
    own = model.state_dict()
    theirs = state["model"]
    groups = [len(g["params"]) for g in state["optimizer"]["param_groups"]]
    return (set(theirs) == set(own) and all(theirs[k].shape == own[k].shape for k in own)
            and groups == [len(g["params"]) for g in opt.param_groups])


def train(stage: str, scfg: dict, model: torch.nn.Module, seed: int, out_dir, step, after=None,
          log_name: str = "loss.csv", fingerprint: str | None = None, before=None) -> dict | None:
    """Run `scfg['iterations']` of `step(it) -> {"loss": tensor, other floats}` with resuming, a
    checkpoint every `scfg['checkpoint_every']` iterations.

    `after(it, row, extra)` runs at each checkpoint (before it is written) and may add columns to
    the row and keys to `extra` (kept in the checkpoint).  `before()` runs once, before the first
    iteration of a run that starts from scratch, and returns the log's row for iteration 0 (the
    model as it was given).  Returns the final `extra`, or None when `stop_after` ended this run
    early (as a kill would; the next run resumes)."""
    out_dir = Path(out_dir)
    ckpt = out_dir / "ckpt" / "last.pt"
    opt = torch.optim.AdamW(param_groups(stage, model), lr=float(scfg["lr"]), betas=tuple(map(float, scfg["betas"])),
                            weight_decay=float(scfg["weight_decay"]), foreach=True)
    sched = lr_scheduler(opt, scfg)
    start, rows, extra = 0, [], {}
    state = torch.load(ckpt, map_location="cpu", weights_only=True) if ckpt.exists() else None
    if state is not None and state.get("fingerprint") != fingerprint:
        print(f"{stage}: {ckpt} is from a run with other inputs or settings; starting again", file=sys.stderr)
        state = None
    if state is not None and not fits(state, model, opt):  # written by a version with another layout
        print(f"{stage}: {ckpt} holds another model or optimiser layout; starting again", file=sys.stderr)
        state = None
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        start, rows, extra = state["iteration"], state["rows"], state["extra"]
    if state is None and before is not None:
        rows.append({"iteration": 0, **before()})
    total, every = int(scfg["iterations"]), int(scfg["checkpoint_every"])
    stop_after = scfg["stop_after"]
    clip = float(scfg["grad_clip"])
    for it in range(start, total):
        torch.manual_seed(derive_seed(seed, stage, it) % 2**63)
        model.train()
        losses = step(it)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), clip, foreach=True)
        opt.step()
        sched.step()
        row = {"iteration": it + 1,
               **{k: float(v.detach()) if torch.is_tensor(v) else float(v) for k, v in losses.items()}}
        if not math.isfinite(row["loss"]):
            raise PanogenError(f"{stage}: loss is {row['loss']} at iteration {it + 1}; lower {stage}.lr")
        rows.append(row)
        done = it + 1
        if done % every == 0 or done == total or (stop_after and done - start >= stop_after):
            if after is not None:
                after(done, row, extra)
            save_state(ckpt, {"model": model.state_dict(), "optimizer": opt.state_dict(),
                              "scheduler": sched.state_dict(), "iteration": done,
                              "rows": rows, "extra": extra, "fingerprint": fingerprint})
            write_log(out_dir / log_name, rows)
            if stop_after and done - start >= stop_after and done < total:
                return None
    return extra
