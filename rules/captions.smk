# Captions of every view of the captioned scans (JSONL per scan), and PanoGen's captions.json.

CAPTION_SCANS = [s for s in SCANS if SPLIT_OF[s] in config["captions"]["splits"]]


def caption_inputs(w):
    inputs = {"views": f"{WORK}/views/{w.scan}"}
    if config["captions"]["backend"] == "world":
        inputs["metadata"] = f"{DATA}/v1/scans/{w.scan}/world_metadata.json"
    return inputs


rule captions:
    input:
        unpack(caption_inputs),
    output:
        f"{WORK}/captions/{{scan}}.jsonl",
    params:
        captions=config["captions"],
        views=config["views"],
        seed=config["seed"],
        data_dir=DATA,
    resources:
        gpu=1 if config["captions"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/captions/{{scan}}.log",
    benchmark:
        f"{LOGS}/benchmarks/captions/{{scan}}.tsv"
    script:
        "../workflow_scripts/captions.py"


rule captions_json:
    input:
        expand(f"{WORK}/captions/{{scan}}.jsonl", scan=CAPTION_SCANS),
    output:
        f"{WORK}/captions/captions.json",
    log:
        f"{LOGS}/captions/captions_json.log",
    benchmark:
        f"{LOGS}/benchmarks/captions/captions_json.tsv"
    script:
        "../workflow_scripts/captions_json.py"
