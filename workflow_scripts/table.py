"""Rule table: one result table (r2r_table, r4r_table, ablation_*) from the agents' score files, with
the paired comparisons of its rows (their differences, intervals and plot) and the rows' fine-tuning
curves."""
from panogenpp.tables import (COLUMNS, COMPARED, SPLITS, TASK_COLUMNS, TASK_COMPARED, build_table, compare,
                              finetune_curves, plot_differences, plot_finetune_curves, with_differences, write_csv)
from panogenpp.workflow import run


def main():
    p, out, w = snakemake.params, snakemake.output, snakemake.wildcards  # noqa: F821
    rows = list(map(tuple, p.rows)) + ([("random walk", "random"), ("shortest-path oracle", "oracle")]
                                       if p.sanity else [])
    table, long = build_table(rows, lambda exp, seed: f"{p.results_dir}/agent/{p.task}/{exp}/seed{seed}/scores.csv",
                              p.seeds, columns=TASK_COLUMNS.get(p.task, COLUMNS))
    diffs = compare([tuple(c) for c in p.comparisons], {exp: label for label, exp in rows},
                    lambda exp, seed: f"{p.results_dir}/agent/{p.task}/{exp}/seed{seed}/episodes.csv", p.seeds,
                    SPLITS, p.bootstrap["resamples"], p.bootstrap["level"], p.seed, w.table,
                    metrics=TASK_COMPARED.get(p.task, COMPARED),
                    paper_effect=p.paper_effect if p.task == "R2R" else None,  # the paper's gain is R2R's SR
                    controls=p.controls)
    table = with_differences(table, diffs)
    write_csv(out.scores, long)
    write_csv(out.differences, diffs)
    write_csv(out.table, table)
    plot_differences(out.figure, diffs, w.table)
    curves = finetune_curves(p.rows, lambda exp, seed: f"{p.work_dir}/agent/{p.task}/{exp}/seed{seed}/log.csv", p.seeds)
    write_csv(out.curves, curves)
    plot_finetune_curves(out.curves_figure, curves, w.table)
    print(table.to_string(index=False))


run(snakemake, main)  # noqa: F821
