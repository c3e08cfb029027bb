# LoRA domain adaptation of the text-to-image and inpainting base models (Algorithm 1).

import os

from panogenpp.experiments import adapter_variants

TRAIN_SCANS = [s for s in SCANS if SPLIT_OF[s] == "train"]
ADAPTER_VARIANTS = adapter_variants(config)
ADAPTER_FILES = ["pytorch_lora_weights.safetensors", "loss.csv", "loss.png", "adapter.json"]


def base_weights(kind):
    """A local base model's weight files (new base weights, new adapters); none for a model id."""
    base = config["diffusion"][kind]
    parts = ["unet/diffusion_pytorch_model.safetensors", "vae/diffusion_pytorch_model.safetensors",
             "text_encoder/model.safetensors"]
    return [f"{base}/{p}" for p in parts] if os.path.isdir(base) else []


rule adapt:
    input:
        captions=expand(f"{WORK}/captions/{{scan}}.jsonl", scan=TRAIN_SCANS),
        views=expand(f"{WORK}/views/{{scan}}", scan=TRAIN_SCANS),
        base=lambda w: base_weights(w.kind),
    output:  # the loss plot also goes into `snakemake --report`
        [report(f"{WORK}/adapters/{{kind}}/{name}", caption="../report/adapt_loss.rst", category="Domain adaptation",
                subcategory="{kind}") if name == "loss.png" else f"{WORK}/adapters/{{kind}}/{name}"
         for name in ADAPTER_FILES],
    wildcard_constraints:
        kind="text2img|inpaint",
    params:
        base=lambda w: config["diffusion"][w.kind],
        adapt={**config["adapt"], "device": config["diffusion"]["device"], "dtype": config["diffusion"]["dtype"]},
        seed=config["seed"],
        views_dir=f"{WORK}/views",
    threads: config["diffusion"]["threads"]
    resources:
        gpu=1 if config["diffusion"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/adapt/{{kind}}.log",
    benchmark:
        f"{LOGS}/benchmarks/adapt/{{kind}}.tsv"
    script:
        "../workflow_scripts/adapt.py"


# The adapter ablations (Table 5: panoramas used for training, Figure 6: LoRA rank): the same
# training with one setting changed (panogenpp.experiments.adapter_variants).
use rule adapt as adapt_variant with:
    output:
        [f"{WORK}/adapters/{{variant}}/{{kind}}/{name}" for name in ADAPTER_FILES],
    wildcard_constraints:
        kind="text2img|inpaint",
        variant="|".join(ADAPTER_VARIANTS),
    params:
        base=lambda w: config["diffusion"][w.kind],
        adapt=lambda w: {**config["adapt"], **ADAPTER_VARIANTS[w.variant], "device": config["diffusion"]["device"],
                         "dtype": config["diffusion"]["dtype"]},
        seed=config["seed"],
        views_dir=f"{WORK}/views",
    log:
        f"{LOGS}/adapt/{{variant}}/{{kind}}.log",
    benchmark:
        f"{LOGS}/benchmarks/adapt/{{variant}}/{{kind}}.tsv"
