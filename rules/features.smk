# View features for the agent (DUET's HDF5 layout): one job per set, which loads the encoder once and
# writes a shard per scan (kept by a killed job) before merging them (panogenpp.features.extract.encode_set).
# "original" has every scan (the agent needs all splits); a generated set (the configured ones and
# the ablations' of rules/generate.smk) has the scans it generated, its views encoded at the frame
# they were drawn at (generate.frame), as PanoGen's features saw its 512 x 512 outputs.
import re

FEATURE_SETS = {"original": SCANS, **{s: GEN_SCANS for s in GEN_SETS}}


def encoder_input(w):  # a local encoder folder is an input: new weights, new features
    return [config["features"]["encoder"]] if os.path.isdir(config["features"]["encoder"]) else []


rule features:
    input:
        views=lambda w: [views_folder(w.set, scan) for scan in FEATURE_SETS[w.set]],  # rules/common.smk
        encoder=encoder_input,
    output:
        f"{WORK}/features/{{set}}.hdf5",
    wildcard_constraints:
        set="|".join(map(re.escape, FEATURE_SETS)),
    params:
        scans=lambda w: FEATURE_SETS[w.set],
        features=config["features"],
        views=lambda w: {**config["views"], "format": config["views"]["format"] if w.set == "original" else "png"},
        frame=lambda w: None if w.set == "original" else set_settings(config, GEN_SETS[w.set])[0]["frame"],
    threads: 1
    resources:
        gpu=gpus("features"),
    log:
        log_file("features/{set}"),
    benchmark:
        benchmark_file("features/{set}")
    script:
        "../workflow_scripts/features.py"


rule object_features:  # REVERIE: the objects of BBoxes.json, cropped from the same views (panogenpp.features.objects)
    input:
        views=lambda w: [views_folder(w.set, scan) for scan in FEATURE_SETS[w.set]],
        boxes=f"{DATA}/annotations/BBoxes.json",
        encoder=encoder_input,
    output:
        f"{WORK}/features/objects/{{set}}.hdf5",
    wildcard_constraints:
        set="|".join(map(re.escape, FEATURE_SETS)),
    params:
        scans=lambda w: FEATURE_SETS[w.set],
        features=config["features"],
        views=lambda w: {**config["views"], "format": config["views"]["format"] if w.set == "original" else "png"},
    threads: 1
    resources:
        gpu=gpus("features"),
    log:
        log_file("object_features/{set}"),
    benchmark:
        benchmark_file("object_features/{set}")
    script:
        "../workflow_scripts/object_features.py"
