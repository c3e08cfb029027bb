"""Rule panoramas: stitch each viewpoint's 36 views into an equirect panorama."""
from panogenpp.panoramas import stitch_scan
from panogenpp.workflow import run


def main():
    p, v = snakemake.params.panoramas, snakemake.params.views  # noqa: F821
    stitch_scan(snakemake.input[0], snakemake.output[0], p["width"], p["height"], v["vfov"], v["format"])  # noqa: F821


run(snakemake, main)  # noqa: F821
