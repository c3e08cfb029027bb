"""Rule agent_eval: a trained agent's predictions on each evaluation split, scored with the official
metrics; the test split's predictions as the leaderboard submission."""
from panogenpp.eval import evaluate_agent
from panogenpp.workflow import run


def main():
    import torch

    from panogenpp.agent import predict

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    inp, p, out = snakemake.input, snakemake.params, snakemake.output  # noqa: F821

    def predict_split(path, episodes):
        return predict(p.agent, checkpoint=inp.checkpoint, connectivity_dir=p.connectivity_dir,
                       annotations=path, features_path=inp.original, tokenizer_dir=inp.tokenizer,
                       objects_path=inp.get("obj_original"))  # REVERIE's objects

    evaluate_agent(predict_split, dict(zip(p.splits, inp.annotations)), p.connectivity_dir,
                   out.scores, out.episodes, out.submission)


run(snakemake, main)  # noqa: F821
