"""Rule agent_tokenizer: the agent's WordPiece vocabulary from the training instructions."""
from panogenpp.agent import build_tokenizer
from panogenpp.mp3d import load_r2r
from panogenpp.workflow import run


def main():
    instructions = [text for item in load_r2r(snakemake.input[0]) for text in item["instructions"]]  # noqa: F821
    build_tokenizer(instructions, snakemake.params.agent, snakemake.output[0])  # noqa: F821


run(snakemake, main)  # noqa: F821
