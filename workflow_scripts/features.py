"""Rules features (one scan's shard) and features_merge (a set's shards into one HDF5 file)."""
from pathlib import Path

from panogenpp.features import merge_shards
from panogenpp.workflow import run


def main():
    if snakemake.rule == "features_merge":  # noqa: F821
        merge_shards(list(snakemake.input), snakemake.output[0])  # noqa: F821
        return
    import torch

    from panogenpp.features.extract import encode_scan, encoder_from_config

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    folder = Path(snakemake.input[0])  # the views; input.encoder (if local) is read by the encoder  # noqa: F821
    encode_scan(encoder_from_config(snakemake.params.features), folder, snakemake.wildcards.scan,  # noqa: F821
                snakemake.output[0], snakemake.params.views)  # noqa: F821


run(snakemake, main)  # noqa: F821
