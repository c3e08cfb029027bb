"""Partial reruns: a changed config key reruns the rules whose params hold it (exactly the keys their
scripts read) and what follows them, nothing else; and the shape of the rule files."""
import re
import subprocess
from pathlib import Path

import pytest
import yaml

from conftest import ROOT, SNAKEMAKE, job_counts


def _snakemake(*args):
    run = subprocess.run([*SNAKEMAKE, *args], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    return run.stdout + run.stderr


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, test_config):
    """(config, target) of the test config's R2R table marked finished with `snakemake --touch`:
    every output of its DAG stands in as an empty file or folder, and Snakemake records each job's
    params, code and inputs as a real run does. A copy of a real run would not do: Snakemake keys
    those records by output path, so a copy's outputs have none and no key change would show."""
    base = tmp_path_factory.mktemp("reruns")
    cfg = yaml.safe_load(yaml.safe_dump(test_config, sort_keys=False))
    cfg.update(data_dir=str(base / "data"), results_dir=str(base / "results"), work_dir=str(base / "work"))
    config = base / "config.yaml"
    config.write_text(yaml.safe_dump(cfg, sort_keys=False))  # the sets keep their order
    target = str(base / "results" / "r2r_table.csv")
    plan = _snakemake(target, "-n", "--forceall", "--configfile", str(config))
    for line in plan.splitlines():
        if line.strip().startswith("output:"):
            for path in map(Path, line.split(":", 1)[1].strip().split(", ")):
                if path.suffix:  # the folders (directory() outputs) are the paths without an extension
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.touch()
                else:
                    path.mkdir(parents=True, exist_ok=True)
    _snakemake(target, "--touch", "--forceall", "--cores", "1", "--configfile", str(config))  # every job "runs"
    assert "Nothing to be done" in _snakemake(target, "-n", "--configfile", str(config))
    return config, target


# The test config's R2R table: 3 generated sets of its 1 training scan, 1 seed; 4 pre-trainings (none
# and each set), 4 fine-tunings (DUET and each set at its p) and their evaluations.
AGENT = {"agent_pretrain": 4, "agent_finetune": 4, "agent_eval": 4, "table": 1}
ONE_SET = {"features": 1, "agent_pretrain": 1, "agent_finetune": 1, "agent_eval": 1, "table": 1}

RERUNS = [  # (the key changed, its new value; the jobs then planned)
    # the world's episodes: its annotations (not its houses) and every agent, the sanity rows too
    ("world.episodes.train", 8, {"world_annotations": 1, "agent_tokenizer": 1, **AGENT, "sanity_eval": 2}),
    # captions: the training scan's captions, the adapters, every set generated from them and what follows
    ("captions.prompt", "a picture of", {"captions": 1, "adapt": 2, "generate": 3, "features": 3,
                                         "agent_pretrain": 3, "agent_finetune": 3, "agent_eval": 3, "table": 1}),
    # adapt: the two adapters and the two adapted sets (PanoGen's is not adapted)
    ("adapt.lr", 2e-4, {"adapt": 2, "generate": 2, "features": 2, "agent_pretrain": 2, "agent_finetune": 2,
                        "agent_eval": 2, "table": 1}),
    ("generate.steps", 3, {"generate": 3, "features": 3, "agent_pretrain": 3, "agent_finetune": 3,
                           "agent_eval": 3, "table": 1}),
    # one set's own setting: that set's chain only
    ("generate.sets.panogen.paste_back", True, {"generate": 1, **ONE_SET}),
    ("generate.sets.outpaint.loop_closure", True, {"generate": 1, **ONE_SET}),
    ("generate.sets.inpaint.label", "inpainting", {"table": 1}),  # a row's label: the table alone
    ("features.batch_size", 12, {"features": 4, **AGENT}),
    ("agent.tokenizer.vocab_size", 500, {"agent_tokenizer": 1, **AGENT}),
    ("agent.model.hidden", 32, AGENT),  # the fine-tunings and evaluations build the model too
    ("agent.pretrain.lr", 2e-3, AGENT),
    # the fine-tunings, their evaluations and the table: no tokenizer, no pre-training
    ("agent.finetune.lr", 1e-4, {"agent_finetune": 4, "agent_eval": 4, "table": 1}),
    # the evaluations' batch size (the fine-tunings validate with it too)
    ("agent.finetune.eval_batch_size", 8, {"agent_finetune": 4, "agent_eval": 4, "table": 1}),
    ("experiments.bootstrap.resamples", 100, {"table": 1}),
]


@pytest.mark.workflow
@pytest.mark.parametrize("key,value,expected", RERUNS, ids=[r[0] for r in RERUNS])
def test_a_changed_key_reruns_only_what_reads_it(finished_run, tmp_path, key, value, expected):
    config, target = finished_run
    overlay = value
    for part in reversed(key.split(".")):
        overlay = {part: overlay}
    path = tmp_path / "overlay.yaml"
    path.write_text(yaml.safe_dump(overlay))
    assert job_counts(target, "--configfile", str(config), str(path)) == expected


def _code(path: Path) -> str:
    return "\n".join(line.split("#", 1)[0] for line in path.read_text().splitlines())


def _defined(path: Path) -> set[str]:
    """The names a rule file defines at its top level: assignments, functions and imports."""
    code = _code(path)
    names = set(re.findall(r"^([A-Za-z_]\w*)\s*=(?!=)", code, re.M))
    names |= set(re.findall(r"^def (\w+)", code, re.M))
    for imported in re.findall(r"^(?:from \S+ )?import (.+)$", code, re.M):
        names |= {n.split(" as ")[-1].strip() for n in imported.split(",")}
    return names


RULE_FILES = sorted((ROOT / "rules").glob("*.smk"))


def test_no_rule_file_reads_a_name_another_rule_file_defines():
    """Names shared by rule files are defined once, in rules/common.smk (the Snakefile's own aside),
    so no rule file depends on the order they are included in."""
    common = ROOT / "rules" / "common.smk"
    defined = {f: _defined(f) for f in RULE_FILES}
    assert {"GEN_SETS", "GEN_SCANS", "SEEDS", "EXPERIMENTS", "RESULT_TABLES"} <= defined[common]
    for user in RULE_FILES:
        used = set(re.findall(r"\b[A-Za-z_]\w*\b", _code(user))) - defined[user]
        for owner in RULE_FILES:
            if owner not in (user, common):
                assert not used & defined[owner], f"{user.name} reads {used & defined[owner]} of {owner.name}"


def test_no_rule_has_a_multi_line_lambda():
    for f in RULE_FILES:
        for n, line in enumerate(_code(f).splitlines(), 1):
            if "lambda" in line:
                opened = sum(line.count(c) for c in "([{") - sum(line.count(c) for c in ")]}")
                assert opened <= 0, f"{f.name}:{n}: a lambda that goes on past its line; name it (get_<x>_input)"


def test_input_functions_are_named_get_x_input():
    """A function given as a rule's input (not called: Snakemake calls it with the wildcards) is named
    get_<x>_input, so a reader sees at the rule which names are input functions."""
    functions = {n for f in RULE_FILES for n in re.findall(r"^def (\w+)", _code(f), re.M)}
    for f in RULE_FILES:
        for block in re.findall(r"^    input:\n((?:        .*\n|\n)*)", _code(f) + "\n", re.M):
            given = set(re.findall(r"\b(\w+)\b(?!\s*\()", block)) & functions
            assert all(re.fullmatch(r"get_\w+_input", n) for n in given), (f.name, given)
