"""Rule fid_table: Table 6 (FID, KID, CLIP-score, seam score, room probe) of the generated sets, and their paired
FID differences."""
import pandas as pd

from panogenpp.captions import view_captions
from panogenpp.features.extract import encoder_from_config
from panogenpp.quality import fid_table, view_rooms
from panogenpp.tables import plot_differences
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    p = snakemake.params  # noqa: F821
    # every real view's caption, checked before any features are extracted
    captions = {(it.scan, it.viewpoint, it.view): c
                for it, c in view_captions(p.views_dir, snakemake.input.captions)}  # noqa: F821
    real = {s: f"{p.views_dir}/{s}" for s in p.scans}
    generated = {name: {s: f"{p.generated_dir}/{name}/{s}" for s in p.scans} for name in p.sets}
    rooms = view_rooms(p.data_dir, p.scans) if p.world else None  # real scans: no room labels
    out = snakemake.output  # noqa: F821
    fid_table(real, generated, captions, encoder_from_config(p.features), p.quality, p.views, p.seed,
              out.table, p.features["device"], p.labels, out.differences, rooms)
    plot_differences(out.figure, pd.read_csv(out.differences), "fid_table")


run(snakemake, main)  # noqa: F821
