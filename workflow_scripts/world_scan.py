"""Rule world_scan: generate, render and write one house of the procedural world."""
from pathlib import Path

from panogenpp.workflow import run
from panogenpp.world import scan_paths, write_scan


def main():
    p, out = snakemake.params, snakemake.output
    expected = scan_paths(p.data_dir, p.entry["scan"])
    assert {k: Path(v) for k, v in expected.items()} == {k: Path(getattr(out, k)) for k in expected}
    write_scan(p.seed, p.world, p.entry, p.data_dir)


run(snakemake, main)  # noqa: F821  (snakemake is injected by the script directive)
