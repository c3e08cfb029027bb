"""Rule panoramas: stitch each viewpoint's 36 views (original or generated) into an equirect panorama."""
from panogenpp.panoramas import stitch_scan
from panogenpp.workflow import run


def main():
    p = snakemake.params  # noqa: F821
    stitch_scan(snakemake.input[0], snakemake.output[0], p.panoramas["width"], p.panoramas["height"],  # noqa: F821
                p.views["vfov"], p.views["format"])


run(snakemake, main)  # noqa: F821
