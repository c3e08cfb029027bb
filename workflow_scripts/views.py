"""Rule views: slice one scan's skyboxes into the 36 views of each viewpoint."""
from panogenpp.mp3d import load_connectivity
from panogenpp.views import slice_scan
from panogenpp.workflow import run


def main():
    v = snakemake.params.views  # noqa: F821
    slice_scan(load_connectivity(snakemake.input.connectivity), snakemake.input.images,  # noqa: F821
               snakemake.output[0], v["source"], v["width"], v["height"], v["vfov"], v["format"])  # noqa: F821


run(snakemake, main)  # noqa: F821
