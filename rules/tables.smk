# The result tables from the agents' scores: Table 1 (R2R) and Table 2 (R4R) with the random-walk
# and shortest-path-oracle rows, and the ablations' Tables 3-5 and Figure 6 (panogenpp.experiments).
from panogenpp.experiments import TABLES, table_comparisons, table_rows

# file name -> (task, rows of panogenpp.experiments.table_rows, with the sanity rows)
RESULT_TABLES = {"r2r_table": ("R2R", "r2r", True), "r4r_table": ("R4R", "r2r", True), "cvdn_table": ("CVDN", "r2r", True),
                 "reverie_table": ("REVERIE", "r2r", True),
                 **{f"ablation_{t}": ("R2R", t, False) for t in TABLES if t != "r2r"}}


def table_inputs(w):
    task, rows, sanity = RESULT_TABLES[w.table]
    names = [e for _, e in table_rows(config, rows)] + (["random", "oracle"] if sanity else [])
    return [*expand(f"{RESULTS}/agent/{task}/{{name}}/seed{{seed}}/{{file}}.csv", name=names, seed=SEEDS,
                    file=["scores", "episodes"]),
            *expand(f"{WORK}/agent/{task}/{{exp}}/seed{{seed}}/log.csv", exp=[e for _, e in table_rows(config, rows)],
                    seed=SEEDS)]  # the fine-tuning curves


rule table:
    input:
        table_inputs,
    output:
        table=report(f"{RESULTS}/{{table}}.csv", caption="../report/agent_table.rst", category="Tables"),
        scores=f"{RESULTS}/{{table}}_scores.csv",
        differences=f"{RESULTS}/{{table}}_differences.csv",
        figure=report(f"{RESULTS}/figures/{{table}}_differences.png", caption="../report/table_differences.rst",
                      category="Tables"),
        curves=f"{RESULTS}/{{table}}_finetune.csv",
        curves_figure=report(f"{RESULTS}/figures/{{table}}_finetune.png", caption="../report/finetune_curves.rst",
                             category="Tables"),
    wildcard_constraints:
        table="|".join(RESULT_TABLES),
    params:
        rows=lambda w: table_rows(config, RESULT_TABLES[w.table][1]),
        comparisons=lambda w: table_comparisons(config, RESULT_TABLES[w.table][1]),
        bootstrap=config["experiments"]["bootstrap"],
        seed=config["seed"],
        sanity=lambda w: RESULT_TABLES[w.table][2],
        seeds=SEEDS,
        task=lambda w: RESULT_TABLES[w.table][0],
        results_dir=RESULTS,
        work_dir=WORK,
    log:
        log_file("tables/{table}"),
    benchmark:
        benchmark_file("tables/{table}")
    script:
        "../workflow_scripts/table.py"
