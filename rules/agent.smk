# The VLN agent (DUET): tokenizer, pre-training (MLM, MRM, SAP) and fine-tuning (SAP + PID with p%
# environment replacement) per experiment and seed, evaluation, and the result tables.
import re

from panogenpp.experiments import TABLES, experiments, table_rows

EXPERIMENTS = experiments(config)
SEEDS = config["experiments"]["seeds"]
PRETRAIN_WITH_GENERATED = config["experiments"]["pretrain_with_generated"]
AGENT_TASKS = {"R2R": ["val_seen", "val_unseen"], "R4R": ["val_seen", "val_unseen"]}
TABLE_TASK = {"r2r": "R2R", "r4r": "R4R", **{t: "R2R" for t in TABLES if t != "r2r"}}
TABLE_FILE = {"r2r": "r2r_table", "r4r": "r4r_table", **{t: f"ablation_{t}" for t in TABLES if t != "r2r"}}


def _alternatives(names):
    return "|".join(re.escape(n) for n in names)


wildcard_constraints:
    exp=_alternatives(EXPERIMENTS),
    pset=_alternatives(["none", *GEN_SETS]),
    task="R2R|R4R",
    seed=r"\d+",
    sanity="random|oracle",


def pretrain_set(exp):
    s = EXPERIMENTS[exp]["set"]
    return s if (s is not None and PRETRAIN_WITH_GENERATED) else "none"


def features_for(gen_set):
    return {"original": f"{WORK}/features/original.hdf5",
            **({gen_set: f"{WORK}/features/{gen_set}.hdf5"} if gen_set not in (None, "none") else {})}


rule agent_tokenizer:
    input:
        f"{DATA}/annotations/R2R_train.json",
    output:
        directory(f"{WORK}/agent/tokenizer"),
    params:
        agent=config["agent"],
    log:
        f"{LOGS}/agent_tokenizer.log",
    benchmark:
        f"{LOGS}/benchmarks/agent_tokenizer.tsv"
    script:
        "../workflow_scripts/agent_tokenizer.py"


rule agent_pretrain:
    input:
        unpack(lambda w: {"tokenizer": rules.agent_tokenizer.output[0],
                          "annotations": f"{DATA}/annotations/R2R_train.json",
                          "connectivity": f"{DATA}/connectivity/scans.txt",
                          **features_for(w.pset)}),
    output:
        f"{WORK}/agent/pretrain/{{pset}}/seed{{seed}}/model.pt",
    params:
        agent=config["agent"],
        connectivity_dir=f"{DATA}/connectivity",
    threads: config["agent"]["threads"]
    resources:
        gpu=1 if config["agent"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/agent_pretrain/{{pset}}/seed{{seed}}.log",
    benchmark:
        f"{LOGS}/benchmarks/agent_pretrain/{{pset}}/seed{{seed}}.tsv"
    script:
        "../workflow_scripts/agent_pretrain.py"


rule agent_finetune:
    input:
        unpack(lambda w: {"tokenizer": rules.agent_tokenizer.output[0],
                          "pretrained": f"{WORK}/agent/pretrain/{pretrain_set(w.exp)}/seed{w.seed}/model.pt",
                          "train": f"{DATA}/annotations/{w.task}_train.json",
                          "val": [f"{DATA}/annotations/{w.task}_{s}.json" for s in AGENT_TASKS[w.task]],
                          "connectivity": f"{DATA}/connectivity/scans.txt",
                          **features_for(EXPERIMENTS[w.exp]["set"])}),
    output:
        f"{WORK}/agent/{{task}}/{{exp}}/seed{{seed}}/best.pt",
    params:
        agent=config["agent"],
        experiment=lambda w: EXPERIMENTS[w.exp],
        val_splits=lambda w: AGENT_TASKS[w.task],
        connectivity_dir=f"{DATA}/connectivity",
    threads: config["agent"]["threads"]
    resources:
        gpu=1 if config["agent"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/agent_finetune/{{task}}/{{exp}}/seed{{seed}}.log",
    benchmark:
        f"{LOGS}/benchmarks/agent_finetune/{{task}}/{{exp}}/seed{{seed}}.tsv"
    script:
        "../workflow_scripts/agent_finetune.py"


def eval_splits(task):
    return AGENT_TASKS[task] + (["test"] if task == "R2R" else [])


rule agent_eval:
    input:
        checkpoint=rules.agent_finetune.output[0],
        tokenizer=rules.agent_tokenizer.output[0],
        features=f"{WORK}/features/original.hdf5",
        annotations=lambda w: [f"{DATA}/annotations/{w.task}_{s}.json" for s in eval_splits(w.task)],
        connectivity=f"{DATA}/connectivity/scans.txt",
    output:
        scores=f"{RESULTS}/agent/{{task}}/{{exp}}/seed{{seed}}/scores.csv",
        episodes=f"{RESULTS}/agent/{{task}}/{{exp}}/seed{{seed}}/episodes.csv",
        submission=f"{RESULTS}/agent/{{task}}/{{exp}}/seed{{seed}}/submission.json",
    params:
        agent=config["agent"],
        splits=lambda w: eval_splits(w.task),
        connectivity_dir=f"{DATA}/connectivity",
    threads: config["agent"]["threads"]
    resources:
        gpu=1 if config["agent"]["device"].startswith("cuda") else 0,
    log:
        f"{LOGS}/agent_eval/{{task}}/{{exp}}/seed{{seed}}.log",
    benchmark:
        f"{LOGS}/benchmarks/agent_eval/{{task}}/{{exp}}/seed{{seed}}.tsv"
    script:
        "../workflow_scripts/agent_eval.py"


use rule agent_eval as sanity_eval with:
    params:
        agent=None,  # the random walk and the oracle read no agent settings: changing them reruns neither
    input:
        annotations=lambda w: [f"{DATA}/annotations/{w.task}_{s}.json" for s in eval_splits(w.task)],
        connectivity=f"{DATA}/connectivity/scans.txt",
    output:
        scores=f"{RESULTS}/agent/{{task}}/{{sanity}}/seed{{seed}}/scores.csv",
        episodes=f"{RESULTS}/agent/{{task}}/{{sanity}}/seed{{seed}}/episodes.csv",
        submission=f"{RESULTS}/agent/{{task}}/{{sanity}}/seed{{seed}}/submission.json",
    log:
        f"{LOGS}/sanity_eval/{{task}}/{{sanity}}/seed{{seed}}.log",
    benchmark:
        f"{LOGS}/benchmarks/sanity_eval/{{task}}/{{sanity}}/seed{{seed}}.tsv"


def table_inputs(table, with_sanity):
    task = TABLE_TASK[table]
    exps = [e for _, e in table_rows(config, "r2r" if table == "r4r" else table)]
    sanity = ["random", "oracle"] if with_sanity else []
    return expand(f"{RESULTS}/agent/{task}/{{name}}/seed{{seed}}/scores.csv", name=[*exps, *sanity], seed=SEEDS)


for _table in ["r2r", "r4r", *[t for t in TABLES if t != "r2r"]]:

    rule:
        name:
            f"{TABLE_FILE[_table]}"
        input:
            table_inputs(_table, _table in ("r2r", "r4r")),
        output:
            table=report(f"{RESULTS}/{TABLE_FILE[_table]}.csv", caption="../report/agent_table.rst", category="Tables"),
            scores=f"{RESULTS}/{TABLE_FILE[_table]}_scores.csv",
        params:
            rows=table_rows(config, "r2r" if _table == "r4r" else _table),
            sanity=_table in ("r2r", "r4r"),
            seeds=SEEDS,
            task=TABLE_TASK[_table],
            results_dir=RESULTS,
        log:
            f"{LOGS}/tables/{TABLE_FILE[_table]}.log",
        benchmark:
            f"{LOGS}/benchmarks/tables/{TABLE_FILE[_table]}.tsv"
        script:
            "../workflow_scripts/tables.py"
