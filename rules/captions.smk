# Captions of every view of the captioned scans (JSONL per scan), and PanoGen's captions.json.


def get_captions_input(w):
    inputs = {"views": f"{WORK}/views/{w.scan}"}
    if config["captions"]["backend"] == "world":
        inputs["metadata"] = f"{DATA}/v1/scans/{w.scan}/world_metadata.json"
    return inputs


rule captions:
    input:
        unpack(get_captions_input),
    output:
        f"{WORK}/captions/{{scan}}.jsonl",
    params:
        captions=pick(config["captions"], [k for k in config["captions"] if k != "splits"]),  # splits: which scans
        seed=config["seed"],
        data_dir=DATA,
    resources:
        gpu=gpus("captions"),
    log:
        log_file("captions/{scan}"),
    benchmark:
        benchmark_file("captions/{scan}")
    script:
        "../workflow_scripts/captions.py"


rule captions_json:
    input:
        expand(f"{WORK}/captions/{{scan}}.jsonl", scan=CAPTION_SCANS),
    output:
        f"{WORK}/captions/captions.json",
    log:
        log_file("captions/captions_json"),
    benchmark:
        benchmark_file("captions/captions_json")
    script:
        "../workflow_scripts/captions_json.py"
