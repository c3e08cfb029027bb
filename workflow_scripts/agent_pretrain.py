"""Rule agent_pretrain: DUET pre-training (MLM, MRM, SAP; on REVERIE also OG) on the original and one generated set."""
from pathlib import Path

from panogenpp.agent import pretrain
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    inp, p, w = snakemake.input, snakemake.params, snakemake.wildcards  # noqa: F821
    sets = ["original"] + ([w.pset] if w.pset != "none" else [])
    features = {s: inp[s] for s in sets}
    objects = {s: inp[f"obj_{s}"] for s in sets} if "bboxes" in inp.keys() else None  # REVERIE
    pretrain(p.agent, connectivity_dir=p.connectivity_dir, annotations=[inp.annotations], features=features,
             generated=sets[1:], tokenizer_dir=inp.tokenizer, out_dir=Path(snakemake.output[0]).parent,  # noqa: F821
             seed=int(w.seed), objects=objects)


run(snakemake, main)  # noqa: F821
