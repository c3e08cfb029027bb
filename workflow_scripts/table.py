"""Rule table: one result table (r2r_table, r4r_table, ablation_*) from the agents' score files."""
from panogenpp.tables import build_table, write_csv
from panogenpp.workflow import run


def main():
    p, out = snakemake.params, snakemake.output  # noqa: F821
    rows = list(map(tuple, p.rows)) + ([("random walk", "random"), ("shortest-path oracle", "oracle")]
                                       if p.sanity else [])
    table, long = build_table(rows, lambda exp, seed: f"{p.results_dir}/agent/{p.task}/{exp}/seed{seed}/scores.csv",
                              p.seeds)
    write_csv(out.scores, long)
    write_csv(out.table, table)
    print(table.to_string(index=False))


run(snakemake, main)  # noqa: F821
