"""One fine-tuning job as the agent_finetune rule runs it, on a finished run's folder: a whole
process to time with farm-bench, the code under test first on the path (CODE, default this
checkout), so two checkouts can run side by side on the same inputs.

The run folder needs the world, the features and the tokenizer (e.g. the study's:
`snakemake --cores 2 study --configfile configs/study.yaml`). R2R, the outpainting set at p = 0.5
(candidates original, a draw per observation), validated on val_seen and val_unseen, a random
initialisation (pre-training checkpoints of another code version may not load).

Run: CODE=/path/to/checkout python benchmarks/bench_finetune_job.py RUN_DIR ITERATIONS EVAL_EVERY [--config ...]
e.g. farm-bench -n 5 --vs "env CODE=/tmp/base python benchmarks/bench_finetune_job.py /tmp/study 10 10
--config configs/study.yaml" -- python benchmarks/bench_finetune_job.py /tmp/study 10 10 --config configs/study.yaml
"""
import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, os.environ.get("CODE", str(ROOT)))

from panogenpp.agent import finetune  # noqa: E402
from panogenpp.config import add_config_argument, load_config  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir")
    ap.add_argument("iterations", type=int)
    ap.add_argument("eval_every", type=int)
    add_config_argument(ap)
    args = ap.parse_args()
    cfg = load_config(*args.config)
    agent = cfg["agent"]
    # fixed here, not read from the checkout's config, so that two code versions do the same work
    agent["finetune"].update(iterations=args.iterations, eval_every=args.eval_every, replace_candidates=False,
                             keep_per_episode=False)
    run = Path(args.run_dir)
    data, work = run / cfg["data_dir"], run / cfg["work_dir"]
    ann = data / "annotations"
    with tempfile.TemporaryDirectory() as out:
        result = finetune(agent, connectivity_dir=data / "connectivity", train_annotations=[ann / "R2R_train.json"],
                          val_annotations={s: ann / f"R2R_{s}.json" for s in ("val_seen", "val_unseen")},
                          features={"original": work / "features" / "original.hdf5",
                                    "outpaint": work / "features" / "outpaint.hdf5"},
                          generated=["outpaint"], replace_prob=0.5, tokenizer_dir=work / "agent" / "tokenizer",
                          init=None, out_dir=out, seed=0)
    print(result)


if __name__ == "__main__":
    main()
