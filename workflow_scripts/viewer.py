"""Rule viewer: the static environments viewer ({results}/viewer/index.html)."""
from panogenpp.viewer import build_viewer
from panogenpp.workflow import run


def main():
    p, out = snakemake.params, snakemake.output[0]  # noqa: F821
    data = build_viewer(out, p.note, p.sets, p.scans, p.panoramas_dir, p.views_dirs, p.views_format, p.connectivity_dir,
                        p.caption_files, snakemake.input.annotations)  # noqa: F821
    count = sum(len(e["viewpoints"]) for e in data["scans"].values())
    print(f"{out}/index.html: {len(data['scans'])} scans, {count} viewpoints, sets {', '.join(p.sets)}"
          + (f"; {data['note']}" if data["note"] else ""))


run(snakemake, main)  # noqa: F821
