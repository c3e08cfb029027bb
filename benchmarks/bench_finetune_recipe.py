"""Fine-tuning recipes side by side: the validation curve of DUET fine-tuning (no generated set)
from one pre-trained agent, under the config's recipe and under variants of its loss weights.

Each variant fine-tunes the same pre-trained model with the same seeds (the same batches) and
prints, per validation, val_seen / val_unseen SR and the mean teacher-forcing loss of the
iterations since the previous one (the teacher's loss on the annotated path: it falls while the
agent learns to follow the reference, it rises when another term pulls the agent away from it).

Needs the run's pre-trained DUET agent, features and tokenizer:
snakemake --cores 2 <work_dir>/agent/pretrain/none/seed0/model.pt [--configfile OVERLAY].

Run: python benchmarks/bench_finetune_recipe.py [--config configs/study.yaml] [--iterations 100]
     [--variant name:lambda_tf:lambda_sample:lr ...]  (default: the config's recipe, "duet", and
     teacher forcing alone, "teacher": 1.0:0.0 at the config's lr)
"""
import argparse
import csv
import platform
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from panogenpp.agent import finetune  # noqa: E402
from panogenpp.config import add_config_argument, load_config, merge  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_config_argument(ap)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--eval-every", type=int, default=20)
    ap.add_argument("--variant", nargs="+", default=None, metavar="NAME:LAMBDA_TF:LAMBDA_SAMPLE:LR")
    ap.add_argument("--init", default=None, help="the pre-trained model.pt (default: the run's DUET agent of --seed)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = load_config(*args.config)
    fcfg = cfg["agent"]["finetune"]
    variants = args.variant or [f"duet:{fcfg['lambda_tf']}:{fcfg['lambda_sample']}:{fcfg['lr']}",
                                f"teacher:1.0:0.0:{fcfg['lr']}"]
    data, work = ROOT / cfg["data_dir"], ROOT / cfg["work_dir"]
    ann = data / "annotations"
    init = Path(args.init) if args.init else work / "agent" / "pretrain" / "none" / f"seed{args.seed}" / "model.pt"
    for need in (init, work / "features" / "original.hdf5", work / "agent" / "tokenizer"):
        if not need.exists():
            sys.exit(f"bench_finetune_recipe: {need} is missing; run the workflow to it (snakemake --cores 2 "
                     f"{work.relative_to(ROOT)}/agent/pretrain/none/seed{args.seed}/model.pt) first")
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, 1 thread; "
          f"config {' + '.join(['config.yaml', *args.config])},"
          f" DUET seed {args.seed} from {init}, {args.iterations} iterations")
    print("variant,lambda_tf,lambda_sample,lr,iteration,sr_val_seen,sr_val_unseen,mean_loss_tf")
    for spec in variants:
        name, lam_tf, lam_sample, lr = spec.split(":")
        agent = merge(cfg["agent"], {"finetune": {"iterations": args.iterations, "eval_every": args.eval_every,
                                                  "lambda_tf": float(lam_tf), "lambda_sample": float(lam_sample),
                                                  "lr": float(lr), "stop_after": None}})
        t0 = time.time()
        with tempfile.TemporaryDirectory() as out:
            finetune(agent, connectivity_dir=data / "connectivity", train_annotations=[ann / "R2R_train.json"],
                     val_annotations={s: ann / f"R2R_{s}.json" for s in ("val_seen", "val_unseen")},
                     features={"original": work / "features" / "original.hdf5"}, generated=[], replace_prob=0.0,
                     tokenizer_dir=work / "agent" / "tokenizer", init=init, out_dir=out, seed=args.seed)
            with open(Path(out) / "log.csv") as f:
                rows = list(csv.DictReader(f))
        since = []
        for r in rows:
            if r["loss_tf"]:
                since.append(float(r["loss_tf"]))
            if r["sr_val_unseen"]:
                mean = f"{sum(since) / len(since):.3f}" if since else ""
                print(f"{name},{lam_tf},{lam_sample},{lr},{r['iteration']},{float(r['sr_val_seen']):.2f},"
                      f"{float(r['sr_val_unseen']):.2f},{mean}")
                since = []
        print(f"# {name}: {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
