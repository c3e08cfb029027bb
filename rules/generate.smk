# Generated environments: one folder per (set, scan) of 36 views per panorama, and a figure.
# generate.job_per: "scan" makes one job per (set, scan) (a cluster's unit); "set" one job per set,
# which loads the libraries and models once for all its scans (on 2 CPU cores that is a third of a scan's time).

import re

GEN_PER_SET = config["generate"]["job_per"] == "set"
GEN_JOB = "{set}" if GEN_PER_SET else "{set}/{scan}"  # a job's wildcards, in its log and benchmark names


def generate_scans(w):
    return GEN_SCANS if GEN_PER_SET else [w.scan]


def get_generate_input(w):
    s, scans = GEN_SETS[w.set], generate_scans(w)
    inputs = {"captions": [f"{WORK}/captions/{scan}.jsonl" for scan in scans],
              "connectivity": [f"{DATA}/connectivity/{scan}_connectivity.json" for scan in scans]}
    models = set_settings(config, s)[1]  # the set's own base models (PanoGen's inpainting model)
    inputs["base"] = base_weights(models["inpaint"]) + (base_weights(models["text2img"])
                                                        if s.setting == "outpaint" else [])
    if s.setting == "inpaint":
        inputs["views"] = [f"{WORK}/views/{scan}" for scan in scans]
    if s.adapters:
        kinds = ["inpaint"] + (["text2img"] if s.setting == "outpaint" else [])
        variant = f"{s.adapter}/" if s.adapter else ""
        inputs["adapters"] = [f"{WORK}/adapters/{variant}{k}/pytorch_lora_weights.safetensors" for k in kinds]
    return inputs


rule generate:
    input:
        unpack(get_generate_input),
    output:  # one folder per scan, in generate_scans' order
        [directory(f"{WORK}/generated/{{set}}/{scan}") for scan in GEN_SCANS] if GEN_PER_SET
        else directory(f"{WORK}/generated/{{set}}/{{scan}}"),
    wildcard_constraints:
        set="|".join(map(re.escape, DIFFUSION_SETS)),  # the controls are rules/controls.smk's
    params:
        scans=generate_scans,
        spec=lambda w: {"setting": GEN_SETS[w.set].setting, "adapters": GEN_SETS[w.set].adapters},  # no label
        generate=lambda w: set_generate_settings(w.set),
        diffusion=lambda w: set_diffusion_settings(w.set),
        views=view_settings("original"),  # the views it starts from
        seed=config["seed"],
        views_dir=f"{WORK}/views",
    threads: config["diffusion"]["threads"]
    resources:
        gpu=gpus("diffusion"),
    log:
        log_file(f"generate/{GEN_JOB}"),
    benchmark:
        benchmark_file(f"generate/{GEN_JOB}")
    script:
        "../workflow_scripts/generate.py"


rule generation_figure:
    input:
        expand(f"{WORK}/panoramas/{{set}}/{{scan}}", set=["original", *MAIN_SETS], scan=GEN_SCANS),
    output:
        report(f"{RESULTS}/figures/generation_comparison.png", caption="../report/generation_figure.rst",
               category="Generated environments"),
    params:
        sets=["original", *MAIN_SETS],
        scans=GEN_SCANS,
        panoramas_dir=f"{WORK}/panoramas",
        rows=3,
    log:
        log_file("generation_figure"),
    benchmark:
        benchmark_file("generation_figure")
    script:
        "../workflow_scripts/generation_figure.py"
