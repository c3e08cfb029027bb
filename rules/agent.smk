# The VLN agent (DUET): tokenizer, pre-training (MLM, MRM, SAP) and fine-tuning (SAP + PID with p%
# environment replacement) per experiment and seed, and its evaluation beside the random walk and the
# shortest-path oracle (the tables that gather them: rules/tables.smk).
import re

PRETRAIN_WITH_GENERATED = config["experiments"]["pretrain_with_generated"]
AGENT_TASKS = {t: ["val_seen", "val_unseen"] for t in ("R2R", "R4R", "CVDN", "REVERIE")}
TASK_FILE = {"R2R": "R2R", "R4R": "R4R", "CVDN": "NDH", "REVERIE": "REVERIE"}  # {data}/annotations/{file}_{split}.json
# REVERIE's agents see objects (BBoxes.json, object features) and are pre-trained on REVERIE with
# object grounding (pretrain_reverie/); the others share the R2R pre-training (pretrain/)
PRETRAIN_DIR = {"REVERIE": "pretrain_reverie"}
SELECT = {"CVDN": "GP"}  # the fine-tuned checkpoint kept: the best val_unseen GP on CVDN, SR otherwise
FINETUNE_VAL = config["agent"]["finetune"]["val_splits"]  # the validation curves' splits


def _alternatives(names):
    return "|".join(re.escape(n) for n in names)


wildcard_constraints:
    exp=_alternatives(EXPERIMENTS),
    pset=_alternatives(["none", *GEN_SETS]),
    task="R2R|R4R|CVDN|REVERIE",
    pretrain="pretrain|pretrain_reverie",
    seed=r"\d+",
    sanity="random|oracle",


def pretrain_set(exp):
    s = EXPERIMENTS[exp]["set"]
    return s if (s is not None and PRETRAIN_WITH_GENERATED) else "none"


def features_for(gen_set, objects=False):
    """The view feature files of the original and one generated set (named by set), and with
    objects their object feature files (named obj_{set}) and the boxes."""
    sets = ["original"] + ([gen_set] if gen_set not in (None, "none") else [])
    files = {s: f"{WORK}/features/{s}.hdf5" for s in sets}
    if objects:
        files |= {f"obj_{s}": f"{WORK}/features/objects/{s}.hdf5" for s in sets}
        files["bboxes"] = f"{DATA}/annotations/BBoxes.json"
    return files


def pretrain_task(pretrain):
    return "REVERIE" if pretrain == "pretrain_reverie" else "R2R"


def get_pretrain_input(w):
    extra = config["agent"]["pretrain"]["extra_instructions"]
    return {"tokenizer": rules.agent_tokenizer.output[0],
            "annotations": f"{DATA}/annotations/{pretrain_task(w.pretrain)}_train.json",
            "connectivity": f"{DATA}/connectivity/scans.txt",
            # R2R's pre-training reads agent.pretrain.extra_instructions too (PREVALENT's)
            **({"extra": extra} if w.pretrain == "pretrain" and extra else {}),
            **features_for(w.pset, w.pretrain == "pretrain_reverie")}


def get_finetune_input(w):
    pretrained = f"{WORK}/agent/{PRETRAIN_DIR.get(w.task, 'pretrain')}/{pretrain_set(w.exp)}/seed{w.seed}/model.pt"
    return {"tokenizer": rules.agent_tokenizer.output[0],
            "pretrained": pretrained,
            "train": f"{DATA}/annotations/{TASK_FILE[w.task]}_train.json",
            "val": [f"{DATA}/annotations/{TASK_FILE[w.task]}_{s}.json" for s in FINETUNE_VAL],
            "connectivity": f"{DATA}/connectivity/scans.txt",
            **features_for(EXPERIMENTS[w.exp]["set"], w.task == "REVERIE")}


rule agent_tokenizer:
    input:
        f"{DATA}/annotations/R2R_train.json",
    output:
        directory(f"{WORK}/agent/tokenizer"),
    params:
        agent=agent_settings("tokenizer"),
    log:
        log_file("agent_tokenizer"),
    benchmark:
        benchmark_file("agent_tokenizer")
    script:
        "../workflow_scripts/agent_tokenizer.py"


rule agent_pretrain:
    input:
        unpack(get_pretrain_input),
    output:
        f"{WORK}/agent/{{pretrain}}/{{pset}}/seed{{seed}}/model.pt",
    params:
        agent=agent_settings("pretrain"),
        connectivity_dir=f"{DATA}/connectivity",
    threads: config["agent"]["threads"]
    resources:
        gpu=gpus("agent"),
    log:
        log_file("agent_{pretrain}/{pset}/seed{seed}"),
    benchmark:
        benchmark_file("agent_{pretrain}/{pset}/seed{seed}")
    script:
        "../workflow_scripts/agent_pretrain.py"


rule agent_finetune:
    input:
        unpack(get_finetune_input),
    output:
        f"{WORK}/agent/{{task}}/{{exp}}/seed{{seed}}/best.pt",
        f"{WORK}/agent/{{task}}/{{exp}}/seed{{seed}}/log.csv",  # the validation curve (the tables' figures)
    params:
        agent=agent_settings("finetune"),
        experiment=lambda w: EXPERIMENTS[w.exp],
        val_splits=FINETUNE_VAL,
        select=lambda w: SELECT.get(w.task, "SR"),
        connectivity_dir=f"{DATA}/connectivity",
    threads: config["agent"]["threads"]
    resources:
        gpu=gpus("agent"),
    log:
        log_file("agent_finetune/{task}/{exp}/seed{seed}"),
    benchmark:
        benchmark_file("agent_finetune/{task}/{exp}/seed{seed}")
    script:
        "../workflow_scripts/agent_finetune.py"


def eval_splits(task):
    return AGENT_TASKS[task] + (["test"] if task in ("R2R", "REVERIE") else [])  # the leaderboards


rule agent_eval:
    input:
        unpack(lambda w: features_for(None, w.task == "REVERIE")),
        checkpoint=rules.agent_finetune.output[0],
        tokenizer=rules.agent_tokenizer.output[0],
        annotations=lambda w: [f"{DATA}/annotations/{TASK_FILE[w.task]}_{s}.json" for s in eval_splits(w.task)],
        connectivity=f"{DATA}/connectivity/scans.txt",
    output:
        scores=f"{RESULTS}/agent/{{task}}/{{exp}}/seed{{seed}}/scores.csv",
        episodes=f"{RESULTS}/agent/{{task}}/{{exp}}/seed{{seed}}/episodes.csv",
        submission=f"{RESULTS}/agent/{{task}}/{{exp}}/seed{{seed}}/submission.json",
    params:
        agent=agent_settings("predict"),
        splits=lambda w: eval_splits(w.task),
        connectivity_dir=f"{DATA}/connectivity",
    threads: config["agent"]["threads"]
    resources:
        gpu=gpus("agent"),
    log:
        log_file("agent_eval/{task}/{exp}/seed{seed}"),
    benchmark:
        benchmark_file("agent_eval/{task}/{exp}/seed{seed}")
    script:
        "../workflow_scripts/agent_eval.py"


rule sanity_eval:  # the random walk and the shortest-path oracle: no agent settings, so they rerun on their inputs only
    input:
        unpack(lambda w: {"bboxes": f"{DATA}/annotations/BBoxes.json"} if w.task == "REVERIE" else {}),
        annotations=lambda w: [f"{DATA}/annotations/{TASK_FILE[w.task]}_{s}.json" for s in eval_splits(w.task)],
        connectivity=f"{DATA}/connectivity/scans.txt",
    output:
        scores=f"{RESULTS}/agent/{{task}}/{{sanity}}/seed{{seed}}/scores.csv",
        episodes=f"{RESULTS}/agent/{{task}}/{{sanity}}/seed{{seed}}/episodes.csv",
        submission=f"{RESULTS}/agent/{{task}}/{{sanity}}/seed{{seed}}/submission.json",
    params:
        splits=lambda w: eval_splits(w.task),
        connectivity_dir=f"{DATA}/connectivity",
    log:
        log_file("sanity_eval/{task}/{sanity}/seed{seed}"),
    benchmark:
        benchmark_file("sanity_eval/{task}/{sanity}/seed{seed}")
    script:
        "../workflow_scripts/sanity_eval.py"
