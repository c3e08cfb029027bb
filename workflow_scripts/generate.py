"""Rule generate: one environment set's generated panoramas for one scan, or for all its scans."""
from pathlib import Path

from panogenpp.captions import read_captions
from panogenpp.generation import EnvironmentGenerator, check_inputs, commit_scan, generate_scan, select_viewpoints
from panogenpp.mp3d import load_connectivity
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    p, inp, out = snakemake.params, snakemake.input, snakemake.output  # noqa: F821
    adapters = None
    if p.spec["adapters"]:
        adapters = {Path(f).parent.name: str(Path(f).parent) for f in inp.adapters}
    jobs = []
    for scan, captions_file, connectivity, out_dir in zip(p.scans, inp.captions, inp.connectivity, out):
        captions = {(r["viewpoint"], r["view"]): r["caption"] for r in read_captions(captions_file)}
        included = [v.image_id for v in load_connectivity(connectivity) if v.included]
        vps = select_viewpoints(included, p.generate["max_per_scan"], p.seed, scan)
        # every scan's inputs are checked before the models are loaded and any generation starts
        check_inputs(scan, vps, captions, p.views_dir, p.views["format"], p.spec["setting"] == "inpaint", captions_file)
        jobs.append((scan, vps, captions, out_dir))
    gen = EnvironmentGenerator(snakemake.wildcards.set, p.spec["setting"], p.diffusion, adapters, p.generate,  # noqa: F821
                               p.views, p.seed)
    for scan, vps, captions, out_dir in jobs:
        generate_scan(gen, scan, vps, captions, p.views_dir, p.views["format"], out_dir, commit=False)
    for *_, out_dir in jobs:  # the outputs appear together, once every scan is finished
        commit_scan(out_dir)


run(snakemake, main)  # noqa: F821
