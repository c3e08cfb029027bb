"""Rule world_annotations: R2R/R4R/NDH episodes, scans.txt and splits.json for the world."""
from panogenpp.workflow import run
from panogenpp.world import write_annotations


def main():
    p = snakemake.params  # noqa: F821
    write_annotations(p.seed, p.world, p.data_dir)


run(snakemake, main)  # noqa: F821
