"""Rule generate: one environment set's generated panoramas for one scan."""
from pathlib import Path

from panogenpp.captions import read_captions
from panogenpp.generation import EnvironmentGenerator, check_inputs, generate_scan, select_viewpoints
from panogenpp.mp3d import load_connectivity
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    p, inp = snakemake.params, snakemake.input  # noqa: F821
    scan = snakemake.wildcards.scan  # noqa: F821
    gcfg = {**p.generate, **{k: v for k, v in p.spec.items() if k == "mask_strategy"}}
    adapters = None
    if p.spec["adapters"]:
        adapters = {Path(f).parent.name: str(Path(f).parent) for f in inp.adapters}
    captions = {(r["viewpoint"], r["view"]): r["caption"] for r in read_captions(inp.captions)}
    included = [v.image_id for v in load_connectivity(inp.connectivity) if v.included]
    vps = select_viewpoints(included, p.generate["max_per_scan"], p.seed, scan)
    # inputs are checked before the models are loaded and any generation starts
    check_inputs(scan, vps, captions, p.views_dir, p.views["format"], p.spec["setting"] == "inpaint", inp.captions)
    gen = EnvironmentGenerator(snakemake.wildcards.set, p.spec["setting"], p.diffusion, adapters, gcfg,  # noqa: F821
                               p.views, p.seed)
    generate_scan(gen, scan, vps, captions, p.views_dir, p.views["format"], snakemake.output[0])  # noqa: F821


run(snakemake, main)  # noqa: F821
