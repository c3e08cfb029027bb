"""Rule object_features: REVERIE's object features of one environment set (its views, BBoxes.json's boxes)."""
from panogenpp.workflow import run


def main():
    import torch

    from panogenpp.features.extract import encoder_from_config
    from panogenpp.features.objects import encode_objects

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    folders = dict(zip(snakemake.params.scans, snakemake.input.views))  # noqa: F821
    encode_objects(encoder_from_config(snakemake.params.features), folders, snakemake.input.boxes,  # noqa: F821
                   snakemake.output[0], snakemake.params.views)  # noqa: F821


run(snakemake, main)  # noqa: F821
