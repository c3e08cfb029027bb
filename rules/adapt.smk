# LoRA domain adaptation of the text-to-image and inpainting base models (Algorithm 1).

TRAIN_SCANS = [s for s in SCANS if SPLIT_OF[s] == "train"]
ADAPTER_FILES = ["pytorch_lora_weights.safetensors", "loss.csv", "loss.png", "adapter.json"]


rule adapt:
    input:
        captions=expand(f"{WORK}/captions/{{scan}}.jsonl", scan=TRAIN_SCANS),
        views=expand(f"{WORK}/views/{{scan}}", scan=TRAIN_SCANS),
    output:
        [f"{WORK}/adapters/{{kind}}/{name}" for name in ADAPTER_FILES],
    wildcard_constraints:
        kind="text2img|inpaint",
    params:
        base=lambda w: config["diffusion"][w.kind],
        adapt={**config["adapt"], "device": config["diffusion"]["device"], "dtype": config["diffusion"]["dtype"]},
        seed=config["seed"],
        views_dir=f"{WORK}/views",
    threads: 2
    resources:
        gpu=1 if config["diffusion"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/adapt/{{kind}}.log",
    benchmark:
        f"{LOGS}/benchmarks/adapt/{{kind}}.tsv"
    script:
        "../workflow_scripts/adapt.py"
