"""Rule captions: caption the 36 views of every viewpoint of one scan (resumable JSONL)."""
from pathlib import Path

from panogenpp.captions import caption_scan, captioner_fingerprint, make_captioner
from panogenpp.workflow import run


def main():
    p = snakemake.params  # noqa: F821
    views = Path(snakemake.input.views)  # noqa: F821
    captioner = make_captioner(p.captions, p.seed, p.data_dir)
    caption_scan(captioner, views.name, views.parent, snakemake.output[0], p.captions["batch_size"],  # noqa: F821
                 fingerprint=captioner_fingerprint(p.captions, p.seed, p.data_dir, views.name))


run(snakemake, main)  # noqa: F821
