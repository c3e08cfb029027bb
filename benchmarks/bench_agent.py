"""Agent throughput and the feature reader's memory.

1. Training iterations per second (pre-training, fine-tuning) of the embedded-default DUET on a
   world folder (default data/world), random per-viewpoint features of the given size, and
   greedy prediction (validation, evaluation) of the fine-tuned agent on R2R val_unseen.
2. Peak RSS of a worker process that reads every viewpoint once, through FeatureReader (lazy
   HDF5, LRU cache) against the baseline of loading the whole file into a dict first, as DUET's
   data loader does; each in a fresh process, on a synthetic DUET-sized file (36 x (768 + 1000)).

Run: OMP_NUM_THREADS=1 python benchmarks/bench_agent.py [--world data/world --viewpoints 1500]
(figures go to benchmarks/RESULTS.md by hand)
"""
import argparse
import copy
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

WORKER = r"""
import sys, h5py, numpy as np
def hwm():  # peak RSS of this process image in MiB (VmHWM; unlike ru_maxrss it is not inherited over exec)
    line = next(l for l in open("/proc/self/status") if l.startswith("VmHWM"))
    return int(line.split()[1]) / 1024
path, mode = sys.argv[1], sys.argv[2]
base = hwm()
if mode == "reader":
    from panogenpp.features import FeatureReader
    r = FeatureReader(path)
    keys = r.keys()
    total = sum(float(r.get(*k.split("_"))[0, 0]) for k in keys)
else:  # DUET: every viewpoint's features in a dict, then reads from RAM
    with h5py.File(path, "r") as f:
        store = {k: f[k][...].astype(np.float32) for k in f}
    total = sum(float(store[k][0, 0]) for k in store)
print(base, hwm())
"""


def memory(args, tmp):
    path = Path(tmp) / "duet_sized.h5"
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        for i in range(args.viewpoints):
            f.create_dataset(f"scan{i // 100:03d}_{i:032x}", data=rng.standard_normal((36, args.dim), np.float32))
    size = path.stat().st_size / 2**20
    out = {}
    for mode in ("reader", "dict"):
        res = subprocess.run([sys.executable, "-c", WORKER, str(path), mode],
                             capture_output=True, text=True, check=True)
        out[mode] = [float(x) for x in res.stdout.split()]
    print(f"\nfeature file: {args.viewpoints} viewpoints x (36, {args.dim}) float32 = {size:.0f} MiB")
    for mode, (base, peak) in out.items():
        print(f"  {mode:6s}: peak RSS {peak:7.0f} MiB"
              f" (interpreter + imports {base:.0f} MiB, growth {peak - base:.0f} MiB)")
    print(f"  ratio dict / reader (peak RSS): {out['dict'][1] / out['reader'][1]:.1f}x")


def throughput(args, tmp):
    from panogenpp.agent import build_tokenizer, finetune, predict, pretrain
    from panogenpp.config import load_config
    from panogenpp.features import write_shard
    from panogenpp.mp3d import expand_episodes, load_graph, load_r2r, load_scans

    world = Path(args.world)
    conn, ann = world / "connectivity", world / "annotations"
    cfg = copy.deepcopy(load_config(*args.config)["agent"])
    feats = Path(tmp) / "orig.h5"
    rng = np.random.default_rng(0)
    write_shard(feats, [(s, vp, rng.standard_normal((36, args.feature_dim)))
                        for s in load_scans(conn / "scans.txt") for vp in load_graph(conn, s).nodes], 128, 96, 60)
    build_tokenizer([e["instruction"] for e in expand_episodes(load_r2r(ann / "R2R_train.json"))],
                    cfg, Path(tmp) / "tok")
    n = args.iterations
    cfg["pretrain"].update(iterations=n, checkpoint_every=n)
    cfg["finetune"].update(iterations=n, eval_every=n)
    common = dict(connectivity_dir=conn, features={"original": feats}, generated=[],
                  tokenizer_dir=Path(tmp) / "tok", seed=0)
    t, c = time.perf_counter(), time.process_time()
    pretrain(cfg, annotations=[ann / "R2R_train.json"], out_dir=Path(tmp) / "pre", **common)
    pre = time.perf_counter() - t, time.process_time() - c
    t, c = time.perf_counter(), time.process_time()
    finetune(cfg, train_annotations=[ann / "R2R_train.json"], val_annotations={}, replace_prob=0.0, init=None,
             out_dir=Path(tmp) / "ft", **common)
    ft = time.perf_counter() - t, time.process_time() - c
    t, c = time.perf_counter(), time.process_time()
    preds = predict(cfg, checkpoint=Path(tmp) / "ft" / "best.pt", connectivity_dir=conn,
                    annotations=ann / "R2R_val_unseen.json", features_path=feats, tokenizer_dir=Path(tmp) / "tok")
    ev = time.perf_counter() - t, time.process_time() - c
    print(f"\nagent on {world} (features 36 x {args.feature_dim}), {n} iterations each, set-up included "
          "(wall; CPU time of this process, which contention inflates less):")
    print(f"  pretrain: {pre[0]:.1f} s wall, {pre[1]:.1f} s CPU, {n / pre[1]:.2f} it/s per CPU second "
          f"(batch {cfg['pretrain']['batch_size']})")
    print(f"  finetune: {ft[0]:.1f} s wall, {ft[1]:.1f} s CPU, {n / ft[1]:.2f} it/s per CPU second "
          f"(batch {cfg['finetune']['batch_size']}, teacher + sampled rollout)")
    print(f"  greedy:   {ev[0]:.1f} s wall, {ev[1]:.1f} s CPU, {len(preds) / ev[1]:.1f} episodes per CPU second "
          f"({len(preds)} R2R val_unseen episodes, batch {cfg['finetune']['eval_batch_size']})")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--world", default="data/world")
    ap.add_argument("--config", nargs="*", default=[],
                    help="config overlays whose agent section is timed (default: config.yaml's)")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--feature-dim", type=int, default=144)
    ap.add_argument("--viewpoints", type=int, default=1500)
    ap.add_argument("--dim", type=int, default=768 + 1000)
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        memory(args, tmp)
        if args.world and Path(args.world).exists():
            throughput(args, tmp)


if __name__ == "__main__":
    main()
