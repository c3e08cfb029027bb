# Stitched equirect panoramas of a set of views: "original" or a generated set.


rule panoramas:
    input:
        lambda w: views_folder(w.set, w.scan),  # rules/common.smk
    output:
        directory(f"{WORK}/panoramas/{{set}}/{{scan}}"),
    params:
        panoramas=config["panoramas"],
        views=lambda w: view_settings(w.set),
    log:
        log_file("panoramas/{set}/{scan}"),
    benchmark:
        benchmark_file("panoramas/{set}/{scan}")
    script:
        "../workflow_scripts/panoramas.py"
