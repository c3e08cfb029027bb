"""Rule adapt: train one LoRA adapter (text2img or inpaint, main or an ablation's) on the training scans'
(view, caption) pairs."""
from pathlib import Path

from panogenpp.adapt import train_adapter, training_pairs
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821  (as many as the rule's threads)
    p = snakemake.params  # noqa: F821
    pairs = training_pairs(p.views_dir, list(snakemake.input.captions), p.adapt["max_panoramas"], p.seed)  # noqa: F821
    out_dir = Path(snakemake.output[0]).parent  # noqa: F821
    train_adapter(p.base, p.kind, pairs, p.adapt, out_dir, p.seed)


run(snakemake, main)  # noqa: F821
