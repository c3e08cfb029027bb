# View features for the agent (DUET's HDF5 layout): one job per set, which loads the encoder once and
# writes a shard per scan (kept by a killed job) before merging them (panogenpp.features.extract.encode_set).
# "original" has every scan (the agent needs all splits); a generated set (the configured ones and
# the ablations', GEN_SETS of rules/common.smk) has the scans it generated, its views encoded at the frame
# they were drawn at (generate.frame), as PanoGen's features saw its 512 x 512 outputs; a control's views
# (rendered or copied at the views' size) as the originals are.
import re

FEATURE_SETS = {"original": SCANS, **{s: GEN_SCANS for s in GEN_SETS}}


def get_encoder_input(w):  # a local encoder folder is an input: new weights, new features
    return [config["features"]["encoder"]] if os.path.isdir(config["features"]["encoder"]) else []


def get_set_views_input(w):
    return [views_folder(w.set, scan) for scan in FEATURE_SETS[w.set]]  # rules/common.smk


rule features:
    input:
        views=get_set_views_input,
        encoder=get_encoder_input,
    output:
        f"{WORK}/features/{{set}}.hdf5",
    wildcard_constraints:
        set="|".join(map(re.escape, FEATURE_SETS)),
    params:
        scans=lambda w: FEATURE_SETS[w.set],
        features=config["features"],
        views=lambda w: view_settings(w.set),
        # a diffusion set's frame; the originals' and the controls' views are at the views' size
        frame=lambda w: set_generate_settings(w.set)["frame"] if w.set in DIFFUSION_SETS else None,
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
        views=get_set_views_input,
        boxes=f"{DATA}/annotations/BBoxes.json",
        encoder=get_encoder_input,
    output:
        f"{WORK}/features/objects/{{set}}.hdf5",
    wildcard_constraints:
        set="|".join(map(re.escape, FEATURE_SETS)),
    params:
        scans=lambda w: FEATURE_SETS[w.set],
        features=config["features"],
        views=lambda w: view_settings(w.set),
    threads: 1
    resources:
        gpu=gpus("features"),
    log:
        log_file("object_features/{set}"),
    benchmark:
        benchmark_file("object_features/{set}")
    script:
        "../workflow_scripts/object_features.py"
