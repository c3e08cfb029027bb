"""Rule captions_json: PanoGen's captions.json layout from the per-scan JSONL files."""
from panogenpp.captions import export_captions_json
from panogenpp.workflow import run


def main():
    export_captions_json(list(snakemake.input), snakemake.output[0])  # noqa: F821


run(snakemake, main)  # noqa: F821
