"""The resumable training loop the pre-training tools share (tools.pretrain_sd, tools.pretrain_clip).

A phase trains for a wall-clock budget (`minutes`); after 20 steps the budget is turned into a
fixed step count (`planned_steps`, saved), so the learning-rate schedule depends on the step only
and `max_steps` reproduces a run exactly. A checkpoint is written every `checkpoint_minutes` to the
work folder; a restarted run resumes from it, and a checkpoint made with other settings is refused
(`run_identity`). Raising a finished phase's `minutes` or `max_steps` trains it on.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch

from panogenpp.errors import PanogenError
from panogenpp.seeding import derive_seed

BUDGET_KEYS = ("minutes", "max_steps")


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def torch_gen(seed: int, *keys) -> torch.Generator:
    return torch.Generator().manual_seed(derive_seed(seed, *keys) % (2**63))


def lr_factor(step: int, warmup: int, planned: int) -> float:
    """Linear warm-up, then cosine decay to 10% over the planned steps."""
    if step < warmup:
        return (step + 1) / warmup
    frac = min(1.0, (step - warmup) / max(1, planned - warmup))
    return 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * frac))


class Checkpoint:
    def __init__(self, work: Path, phase: str):
        self.path = Path(work) / f"{phase}.pt"

    def load(self) -> dict | None:
        if not self.path.is_file():
            return None
        return torch.load(self.path, map_location="cpu", weights_only=True)

    def save(self, state: dict) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.path)


class EMA:
    def __init__(self, modules: dict, decay: float):
        self.decay = decay
        self.shadow = {k: copy.deepcopy(m).requires_grad_(False) for k, m in modules.items()}

    @torch.no_grad()
    def update(self, modules: dict, step: int) -> None:
        d = min(self.decay, (1 + step) / (10 + step))
        for k, m in modules.items():
            ps = [p for p in self.shadow[k].parameters()]
            torch._foreach_lerp_(ps, [p.detach() for p in m.parameters()], 1 - d)

    def state_dict(self) -> dict:
        return {k: m.state_dict() for k, m in self.shadow.items()}

    def load_state_dict(self, state: dict) -> None:
        for k, m in self.shadow.items():
            m.load_state_dict(state[k])


def run_identity(cfg: dict, pcfg: dict, model_key: str) -> str:
    """What a phase's checkpoint must have been trained with to be resumed, as canonical JSON: the
    seed, the corpus, the model(s) (the tool config's `model_key` section) and the phase's settings,
    except the budget (raising `minutes` or `max_steps` extends a phase) and where or how fast things
    run (cache folder, render workers)."""
    corpus = {k: v for k, v in cfg["corpus"].items() if k not in ("cache_dir", "workers")}
    return json.dumps({"seed": cfg["seed"], "corpus": corpus, "model": cfg[model_key],
                       "phase": {k: v for k, v in pcfg.items() if k not in BUDGET_KEYS}}, sort_keys=True)


def _differences(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{path}.{k}".lstrip("."))]
    return [] if a == b else [path or "(all)"]


def run_phase(name: str, pcfg: dict, cfg: dict, model_key: str, work: Path, trainables: dict, param_groups,
              step_fn, ema_modules: dict | None = None) -> dict:
    """Train `trainables` with AdamW on `step_fn(step) -> (loss tensor, dict of floats)` for the
    phase's budget, resuming from its checkpoint. Returns a summary (steps, planned steps, minutes,
    final losses). pcfg: minutes, max_steps, warmup_steps (and ema_decay with ema_modules)."""
    ckpt = Checkpoint(work, name)
    opt = torch.optim.AdamW(param_groups, weight_decay=0.0)
    base_lrs = [g["lr"] for g in opt.param_groups]
    ema = EMA(ema_modules, pcfg["ema_decay"]) if ema_modules else None
    identity = run_identity(cfg, pcfg, model_key)
    state = ckpt.load()
    step, elapsed, planned, history = 0, 0.0, None, []
    if state is not None and state["identity"] != identity:
        diff = _differences(json.loads(state["identity"]), json.loads(identity))
        raise PanogenError(f"{ckpt.path}: a checkpoint of phase {name!r} made with other settings "
                           f"({', '.join(diff[:6])}); restore them to resume it, or delete {ckpt.path} "
                           "(or set work_dir to a new folder) to train anew")
    if state is not None:
        for k, m in trainables.items():
            m.load_state_dict(state["models"][k])
        if ema:
            ema.load_state_dict(state["ema"])
        # a finished phase trains on only when its budget was raised since (not when it just ran fast)
        raised = pcfg["minutes"] > state["minutes"] or state["max_steps"] < pcfg["max_steps"]
        extend = (raised and state["step"] < pcfg["max_steps"]
                  and state["elapsed"] < 0.98 * pcfg["minutes"] * 60)
        if state["done"] and not extend:
            log(f"{name}: done earlier ({state['step']} steps, {state['elapsed'] / 60:.1f} min)")
            return {**state["summary"], "resumed": True}
        if state["done"]:
            log(f"{name}: extending a finished phase ({state['step']} steps) to the larger budget of "
                f"{pcfg['max_steps']} steps, {pcfg['minutes']} min")
        opt.load_state_dict(state["opt"])
        step, elapsed, planned, history = state["step"], state["elapsed"], state["planned"], list(state["history"])
        log(f"{name}: resuming at step {step} ({elapsed / 60:.1f} min of {pcfg['minutes']})")
    # the step plan is (re)made from the speed of the first 20 steps of this process
    plan_from, plan_elapsed = step, elapsed
    budget = pcfg["minutes"] * 60.0
    every = cfg["checkpoint_minutes"] * 60.0

    def snapshot(done: bool, summary: dict | None = None) -> None:
        s = {"models": {k: m.state_dict() for k, m in trainables.items()}, "opt": opt.state_dict(),
             "step": step, "elapsed": elapsed, "planned": planned, "history": history[-2000:], "done": done,
             "minutes": pcfg["minutes"], "max_steps": pcfg["max_steps"], "identity": identity}
        if ema:
            s["ema"] = ema.state_dict()
        if summary is not None:
            s["summary"] = summary
        ckpt.save(s)

    for m in trainables.values():
        m.train()
    last_ckpt = time.time()
    t_log, n_log = time.time(), 0
    while True:
        if plan_from is not None and step >= plan_from + 20:
            rate = (elapsed - plan_elapsed) / (step - plan_from)
            planned = int(min(pcfg["max_steps"], step + max(0.0, budget - elapsed) / rate))
            plan_from = None
            log(f"{name}: {rate:.2f} s/step -> planned_steps = {planned}")
        limit = planned if plan_from is None else pcfg["max_steps"]  # the plan is being (re)made
        if step >= limit or elapsed > 1.15 * budget:
            break
        t0 = time.time()
        f = lr_factor(step, pcfg["warmup_steps"], planned or pcfg["max_steps"])
        for g, lr in zip(opt.param_groups, base_lrs):
            g["lr"] = lr * f
        loss, parts = step_fn(step)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_([p for g in opt.param_groups for p in g["params"]], 1.0)
        opt.step()
        if ema:
            ema.update(ema_modules, step)
        step += 1
        elapsed += time.time() - t0
        history.append({"step": step, "loss": loss.item(), **parts})
        n_log += 1
        if step % 25 == 0 or step == 1:
            recent = history[-25:]
            keys = [k for k in recent[-1] if k != "step"]
            avg = ", ".join(f"{k} {np.mean([h[k] for h in recent]):.4f}" for k in keys)
            log(f"{name} step {step}/{planned or '?'} {avg} | {(time.time() - t_log) / n_log:.2f} s/step, "
                f"{elapsed / 60:.1f} min")
            t_log, n_log = time.time(), 0
        if time.time() - last_ckpt > every:
            snapshot(False)
            last_ckpt = time.time()
            log(f"{name}: checkpoint at step {step}")
    tail = history[-100:]
    summary = {"steps": step, "planned_steps": planned, "train_minutes": round(elapsed / 60, 2),
               "final_losses": {k: round(float(np.mean([h[k] for h in tail])), 5) for k in tail[-1] if k != "step"}
               if tail else {}}
    snapshot(True, summary)
    log(f"{name}: finished {summary}")
    return summary


def ema_weights(work: Path, name: str) -> dict:
    """The EMA weights a finished phase's checkpoint holds, per trainable."""
    return Checkpoint(work, name).load()["ema"]
