"""Rule controls: a control set's views (restyled: the world rendered again in another style; shuffled:
another covered viewpoint's originals) for every generated scan, in the generated sets' layout."""
from panogenpp.controls import commit_scans, restyle_scan, shuffle_scan, shuffle_sources
from panogenpp.generation import select_viewpoints
from panogenpp.mp3d import load_connectivity
from panogenpp.workflow import run


def main():
    p, inp, out = snakemake.params, snakemake.input, snakemake.output  # noqa: F821
    name = snakemake.wildcards.set  # noqa: F821
    graphs = {scan: load_connectivity(f) for scan, f in zip(p.scans, inp.connectivity)}
    covered = {scan: select_viewpoints([v.image_id for v in vps if v.included], p.max_per_scan, p.seed, scan)
               for scan, vps in graphs.items()}
    if p.setting == "restyle":
        for scan, out_dir in zip(p.scans, out):
            restyle_scan(name, p.seed, p.world, p.entries[scan] if p.entries else None, graphs[scan], covered[scan],
                         p.views, out_dir)
    else:
        sources = shuffle_sources(p.seed, covered)
        for scan, out_dir in zip(p.scans, out):
            shuffle_scan(name, p.seed, scan, sources, p.views_dir, p.views["format"], out_dir)
    commit_scans(out)


run(snakemake, main)  # noqa: F821
