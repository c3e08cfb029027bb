"""Rule agent_pretrain: DUET pre-training (MLM, MRM, SAP) on the original and one generated set."""
from pathlib import Path

from panogenpp.agent import pretrain
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    inp, p, w = snakemake.input, snakemake.params, snakemake.wildcards  # noqa: F821
    features = {"original": inp.original}
    if w.pset != "none":
        features[w.pset] = inp[w.pset]
    pretrain(p.agent, connectivity_dir=p.connectivity_dir, annotations=[inp.annotations], features=features,
             generated=[k for k in features if k != "original"], tokenizer_dir=inp.tokenizer,
             out_dir=Path(snakemake.output[0]).parent, seed=int(w.seed))  # noqa: F821


run(snakemake, main)  # noqa: F821
