"""Rule agent_tokenizer: the agent's tokenizer folder. tokenizer.name set (real: bert-base-uncased):
that tokenizer, saved; null: a WordPiece vocabulary trained on the training instructions."""
from panogenpp.agent import build_tokenizer, load_tokenizer
from panogenpp.io import atomic_dir
from panogenpp.mp3d import load_r2r
from panogenpp.workflow import run


def main():
    cfg, out = snakemake.params.agent, snakemake.output[0]  # noqa: F821
    tcfg = cfg["tokenizer"]
    if tcfg["name"]:
        with atomic_dir(out) as tmp:
            load_tokenizer(tcfg["name"], tcfg["max_length"]).save_pretrained(tmp)
        return
    instructions = [text for item in load_r2r(snakemake.input[0]) for text in item["instructions"]]  # noqa: F821
    build_tokenizer(instructions, cfg, out, source=snakemake.input[0])  # noqa: F821


run(snakemake, main)  # noqa: F821
