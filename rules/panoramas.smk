# Stitched equirect panoramas of a set of views: "original" or a generated set.

def views_folder(set, scan):
    return f"{WORK}/views/{scan}" if set == "original" else f"{WORK}/generated/{set}/{scan}"


def panorama_views(w):
    return views_folder(w.set, w.scan)


rule panoramas:
    input:
        panorama_views,
    output:
        directory(f"{WORK}/panoramas/{{set}}/{{scan}}"),
    params:
        panoramas=config["panoramas"],
        views=config["views"],
        format=lambda w: config["views"]["format"] if w.set == "original" else "png",
    log:
        f"{LOGS}/panoramas/{{set}}/{{scan}}.log",
    benchmark:
        f"{LOGS}/benchmarks/panoramas/{{set}}/{{scan}}.tsv"
    script:
        "../workflow_scripts/panoramas.py"
