# LoRA domain adaptation of the text-to-image and inpainting base models (Algorithm 1): the main
# adapters ({work}/adapters/{kind}/) and those of the adapter ablations (Table 5: panoramas used for
# training, Figure 6: LoRA rank), the same training with one setting changed
# ({work}/adapters/{variant}/{kind}/, panogenpp.experiments.adapter_variants).
import re

TRAIN_SCANS = [s for s in SCANS if SPLIT_OF[s] == "train"]
ADAPTER_FILES = ["pytorch_lora_weights.safetensors", "loss.csv", "loss.png", "adapter.json"]


def adapter_kind(w):
    return w.adapter.rpartition("/")[2]


def adapter_settings(w):
    variant = w.adapter.rpartition("/")[0]
    return {**config["adapt"], **ADAPTER_VARIANTS.get(variant, {}), **pick(config["diffusion"], ["device", "dtype"])}


def get_adapt_base_input(w):
    return base_weights(config["diffusion"][adapter_kind(w)])


rule adapt:
    input:
        captions=expand(f"{WORK}/captions/{{scan}}.jsonl", scan=TRAIN_SCANS),
        views=expand(f"{WORK}/views/{{scan}}", scan=TRAIN_SCANS),
        base=get_adapt_base_input,
    output:  # the loss plot also goes into `snakemake --report`
        [report(f"{WORK}/adapters/{{adapter}}/{name}", caption="../report/adapt_loss.rst",
                category="Domain adaptation", subcategory="{adapter}")
         if name == "loss.png" else f"{WORK}/adapters/{{adapter}}/{name}" for name in ADAPTER_FILES],
    wildcard_constraints:  # text2img, inpaint, or {variant}/ before either
        adapter="(({})/)?(text2img|inpaint)".format("|".join(map(re.escape, ADAPTER_VARIANTS)) or "(?!)"),
    params:
        base=lambda w: config["diffusion"][adapter_kind(w)],
        kind=adapter_kind,
        adapt=adapter_settings,
        seed=config["seed"],
        views_dir=f"{WORK}/views",
    threads: config["diffusion"]["threads"]
    resources:
        gpu=gpus("diffusion"),
    log:
        log_file("adapt/{adapter}"),
    benchmark:
        benchmark_file("adapt/{adapter}")
    script:
        "../workflow_scripts/adapt.py"
