# The result tables from the agents' scores: Table 1 (R2R) and Table 2 (R4R) with the random-walk
# and shortest-path-oracle rows, and the ablations' Tables 3-5 and Figure 6 (panogenpp.experiments).
# (RESULT_TABLES, file name -> ResultTable(task, rows, sanity): rules/common.smk)
from panogenpp.experiments import table_comparisons, table_controls, table_rows


def get_table_input(w):
    task, rows, sanity = RESULT_TABLES[w.table]
    names = [e for _, e in table_rows(config, rows)] + (["random", "oracle"] if sanity else [])
    return [*expand(f"{RESULTS}/agent/{task}/{{name}}/seed{{seed}}/{{file}}.csv", name=names, seed=SEEDS,
                    file=["scores", "episodes"]),
            *expand(f"{WORK}/agent/{task}/{{exp}}/seed{{seed}}/log.csv", exp=[e for _, e in table_rows(config, rows)],
                    seed=SEEDS)]  # the fine-tuning curves


rule table:
    input:
        get_table_input,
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
        rows=lambda w: table_rows(config, RESULT_TABLES[w.table].rows),
        comparisons=lambda w: table_comparisons(config, RESULT_TABLES[w.table].rows),
        controls=lambda w: table_controls(config, RESULT_TABLES[w.table].rows),
        bootstrap=config["experiments"]["bootstrap"],
        paper_effect=config["experiments"]["paper_effect"],
        seed=config["seed"],
        sanity=lambda w: RESULT_TABLES[w.table].sanity,
        seeds=SEEDS,
        task=lambda w: RESULT_TABLES[w.table].task,
        results_dir=RESULTS,
        work_dir=WORK,
    log:
        log_file("tables/{table}"),
    benchmark:
        benchmark_file("tables/{table}")
    script:
        "../workflow_scripts/table.py"
