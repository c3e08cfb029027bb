# Quality of the generated environments (Table 6): FID, KID, CLIP-score, seam score and the room probe's
# accuracy of every configured generated set (generate.sets: the rows of Table 6) against the original
# views of the same scans. The room labels are the embedded world's metadata; real scans have none.


rule fid_table:
    input:
        real=expand(f"{WORK}/views/{{scan}}", scan=GEN_SCANS),
        generated=expand(f"{WORK}/generated/{{set}}/{{scan}}", set=MAIN_SETS, scan=GEN_SCANS),
        captions=expand(f"{WORK}/captions/{{scan}}.jsonl", scan=GEN_SCANS),
        metadata=(expand(f"{DATA}/v1/scans/{{scan}}/world_metadata.json", scan=GEN_SCANS)
                  if config["world"] is not None else []),
    output:
        table=report(f"{RESULTS}/fid_table.csv", caption="../report/fid_table.rst", category="Tables"),
        differences=f"{RESULTS}/fid_table_differences.csv",
        figure=report(f"{RESULTS}/figures/fid_table_differences.png", caption="../report/fid_differences.rst",
                      category="Tables"),
    params:
        sets=MAIN_SETS,
        labels={s: GEN_SETS[s].label for s in MAIN_SETS},
        scans=GEN_SCANS,
        generated_dir=f"{WORK}/generated",
        views_dir=f"{WORK}/views",
        data_dir=DATA,
        world=config["world"] is not None,
        features=config["features"],
        quality=config["quality"],
        views=view_settings("original"),
        seed=config["seed"],
    threads: 1
    resources:
        gpu=gpus("features"),
    log:
        log_file("fid_table"),
    benchmark:
        benchmark_file("fid_table")
    script:
        "../workflow_scripts/fid_table.py"
