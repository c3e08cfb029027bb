# The procedural world, written in the Matterport3D / R2R file layout under data_dir (WORLD, its plan: the Snakefile).
R2R_SPLITS = ["train", "val_seen", "val_unseen", "test"]
R4R_SPLITS = ["train", "val_seen", "val_unseen"]


rule world_scan:
    output:
        connectivity=f"{DATA}/connectivity/{{scan}}_connectivity.json",
        skybox=directory(f"{DATA}/v1/scans/{{scan}}/matterport_skybox_images"),
        metadata=f"{DATA}/v1/scans/{{scan}}/world_metadata.json",
    params:
        entry=lambda w: WORLD[w.scan],
        seed=config["seed"],
        # the houses' keys: episodes and r4r are the annotations' only
        world=pick(config["world"], [k for k in config["world"] if k not in ("episodes", "r4r")]),
        data_dir=DATA,
    log:
        log_file("world_scan/{scan}"),
    benchmark:
        benchmark_file("world_scan/{scan}")
    script:
        "../workflow_scripts/world_scan.py"


rule world_annotations:
    input:
        connectivity=expand(f"{DATA}/connectivity/{{scan}}_connectivity.json", scan=WORLD),
        metadata=expand(f"{DATA}/v1/scans/{{scan}}/world_metadata.json", scan=WORLD),
    output:
        r2r=expand(f"{DATA}/annotations/R2R_{{split}}.json", split=R2R_SPLITS),
        r4r=expand(f"{DATA}/annotations/R4R_{{split}}.json", split=R4R_SPLITS),
        ndh=expand(f"{DATA}/annotations/NDH_{{split}}.json", split=R2R_SPLITS),
        reverie=expand(f"{DATA}/annotations/REVERIE_{{split}}.json", split=R2R_SPLITS),
        bboxes=f"{DATA}/annotations/BBoxes.json",
        splits=f"{DATA}/annotations/splits.json",
        scans=f"{DATA}/connectivity/scans.txt",
    params:
        seed=config["seed"],
        world=config["world"],
        data_dir=DATA,
    log:
        log_file("world_annotations"),
    benchmark:
        benchmark_file("world_annotations")
    script:
        "../workflow_scripts/world_annotations.py"


rule world:
    input:
        rules.world_annotations.output,
        expand(f"{DATA}/v1/scans/{{scan}}/matterport_skybox_images", scan=WORLD),
