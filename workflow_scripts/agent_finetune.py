"""Rule agent_finetune: DUET fine-tuning (SAP + pseudo interactive demonstrator) with p% replacement."""
from pathlib import Path

from panogenpp.agent import finetune
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    inp, p, w = snakemake.input, snakemake.params, snakemake.wildcards  # noqa: F821
    gen_set = p.experiment["set"]
    sets = ["original"] + ([gen_set] if gen_set else [])
    features = {s: inp[s] for s in sets}
    objects = {s: inp[f"obj_{s}"] for s in sets} if "bboxes" in inp.keys() else None  # REVERIE
    agent = {**p.agent, "finetune": {**p.agent["finetune"], **p.experiment["finetune"]}}  # the set's own augmentation
    finetune(agent, connectivity_dir=p.connectivity_dir, train_annotations=[inp.train],
             val_annotations=dict(zip(p.val_splits, inp.val)), features=features,
             generated=[gen_set] if gen_set else [], replace_prob=p.experiment["replace_prob"],
             tokenizer_dir=inp.tokenizer, init=inp.pretrained, out_dir=Path(snakemake.output[0]).parent,  # noqa: F821
             seed=int(w.seed), select=p.select, objects=objects)


run(snakemake, main)  # noqa: F821
