# Stitched equirect panoramas of a set of views (original now; generated sets reuse the rule).

rule panoramas:
    input:
        f"{WORK}/views/{{scan}}",
    output:
        directory(f"{WORK}/panoramas/original/{{scan}}"),
    params:
        panoramas=config["panoramas"],
        views=config["views"],
    log:
        f"{LOGS}/panoramas/original/{{scan}}.log",
    benchmark:
        f"{LOGS}/benchmarks/panoramas/original/{{scan}}.tsv"
    script:
        "../workflow_scripts/panoramas.py"
