"""Rule sanity_eval: the random walk's or the shortest-path oracle's predictions on each evaluation
split, scored as an agent's are (the tables' sanity rows)."""
from panogenpp.eval import agent_predictions, evaluate_agent
from panogenpp.workflow import run


def main():
    inp, p, w, out = snakemake.input, snakemake.params, snakemake.wildcards, snakemake.output  # noqa: F821

    def predict_split(path, episodes):
        return agent_predictions(episodes, p.connectivity_dir, w.sanity, seed=int(w.seed),
                                 bboxes=inp.get("bboxes"))  # REVERIE: the objects the agents can point at

    evaluate_agent(predict_split, dict(zip(p.splits, inp.annotations)), p.connectivity_dir,
                   out.scores, out.episodes, out.submission)


run(snakemake, main)  # noqa: F821
