# Generated environments: one folder per (set, scan) of 36 views per panorama, and a figure.

import re

from panogenpp.experiments import generated_sets

GEN_SETS = generated_sets(config)  # the configured sets, then the ablations' (panogenpp.experiments)
MAIN_SETS = list(config["generate"]["sets"])
GEN_SCANS = [s for s in SCANS if SPLIT_OF[s] in config["generate"]["splits"]]


def generate_inputs(w):
    s = GEN_SETS[w.set]
    inputs = {"captions": f"{WORK}/captions/{w.scan}.jsonl", "connectivity": f"{DATA}/connectivity/{w.scan}_connectivity.json"}
    inputs["base"] = base_weights("inpaint") + (base_weights("text2img") if s["setting"] == "outpaint" else [])
    if s["setting"] == "inpaint":
        inputs["views"] = f"{WORK}/views/{w.scan}"
    if s["adapters"]:
        kinds = ["inpaint"] + (["text2img"] if s["setting"] == "outpaint" else [])
        variant = f"{s['adapter']}/" if "adapter" in s else ""
        inputs["adapters"] = [f"{WORK}/adapters/{variant}{k}/pytorch_lora_weights.safetensors" for k in kinds]
    return inputs


rule generate:
    input:
        unpack(generate_inputs),
    output:
        directory(f"{WORK}/generated/{{set}}/{{scan}}"),
    wildcard_constraints:
        set="|".join(map(re.escape, GEN_SETS)),
    params:
        spec=lambda w: GEN_SETS[w.set],
        generate=config["generate"],
        diffusion=config["diffusion"],
        views=config["views"],
        seed=config["seed"],
        views_dir=f"{WORK}/views",
    threads: config["diffusion"]["threads"]
    resources:
        gpu=1 if config["diffusion"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/generate/{{set}}/{{scan}}.log",
    benchmark:
        f"{LOGS}/benchmarks/generate/{{set}}/{{scan}}.tsv"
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
        f"{LOGS}/generation_figure.log",
    benchmark:
        f"{LOGS}/benchmarks/generation_figure.tsv"
    script:
        "../workflow_scripts/generation_figure.py"
