"""Rules agent_eval and sanity_eval: predictions of a trained agent (or of the random-walk / oracle
sanity agents) on each evaluation split, scored with the official metrics; the test split's
predictions as the leaderboard submission."""
from panogenpp.eval import agent_predictions, evaluate_agent
from panogenpp.workflow import run


def main():
    import torch

    torch.set_num_threads(snakemake.threads)  # noqa: F821
    inp, p, w = snakemake.input, snakemake.params, snakemake.wildcards  # noqa: F821
    if "sanity" in w.keys():
        def predict_split(path, episodes):
            return agent_predictions(episodes, p.connectivity_dir, w.sanity, seed=int(w.seed))
    else:
        from panogenpp.agent import predict

        def predict_split(path, episodes):
            return predict(p.agent, checkpoint=inp.checkpoint, connectivity_dir=p.connectivity_dir,
                           annotations=path, features_path=inp.features, tokenizer_dir=inp.tokenizer)
    out = snakemake.output  # noqa: F821
    evaluate_agent(predict_split, dict(zip(p.splits, inp.annotations)), p.connectivity_dir,
                   out.scores, out.episodes, out.submission)


run(snakemake, main)  # noqa: F821
