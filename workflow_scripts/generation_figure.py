"""Rule generation_figure: original vs generated panoramas side by side."""
from panogenpp.generation.figure import comparison_figure
from panogenpp.workflow import run


def main():
    p = snakemake.params  # noqa: F821
    comparison_figure(p.panoramas_dir, p.sets, p.scans, p.rows, snakemake.output[0])  # noqa: F821


run(snakemake, main)  # noqa: F821
