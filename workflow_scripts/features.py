"""Rule features: every scan of one environment set encoded into the set's HDF5 file."""
from panogenpp.workflow import run


def main():
    import torch

    from panogenpp.features.extract import encode_set, encoder_from_config

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    folders = dict(zip(snakemake.params.scans, snakemake.input.views))  # noqa: F821
    encode_set(encoder_from_config(snakemake.params.features), folders, snakemake.output[0],  # noqa: F821
               snakemake.params.views, snakemake.params.frame)  # noqa: F821


run(snakemake, main)  # noqa: F821
