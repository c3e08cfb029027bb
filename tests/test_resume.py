"""Resume after a kill: the tiny workflow SIGKILLed during captioning, LoRA training and generation,
then resumed with docs/troubleshooting.md's commands (`snakemake --unlock ...`, then the same command), ends
with the bytes of an uninterrupted run and redoes none of the work finished before the kill."""
import os
import random
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from conftest import SNAKEMAKE, output_hashes

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.workflow  # the slow tier (pyproject.toml markers)


def _command(targets: list[str], config: Path) -> list[str]:
    return [*SNAKEMAKE, *targets, "--cores", "2", "--configfile", str(config)]


def _captions_started(work: Path):
    return [p for p in (work / "captions").glob("*.jsonl.partial") if p.stat().st_size > 0]


def _adapt_checkpointed(work: Path):
    return list((work / "adapters").glob("*/checkpoints/step_*.pt"))


def _generation_started(work: Path):
    return list((work / "generated").glob("*/.*.partial/*/generation.json"))


# stage: (target, the moment to kill: some of the stage's work is saved, the stage not finished)
CASES = {
    "captions": ("all_captions", _captions_started),
    "adapt": ("all_adapters", _adapt_checkpointed),
    "generate": ("all_generated", _generation_started),
}
# The outputs of each stage and of those after it (the generated sets' panoramas and their figure last):
# removed from a copy of the shared run, the run before the kill does that stage's work, not the stages before.
STAGE_OUTPUTS = {"captions": ["work/captions"], "adapt": ["work/adapters"],
                 "generate": ["work/generated", "work/panoramas/*", "results/figures/generation_comparison.png"]}


def _remove_from(base: Path, stage: str) -> None:
    stages = list(STAGE_OUTPUTS)
    for pattern in (p for s in stages[stages.index(stage):] for p in STAGE_OUTPUTS[s]):
        for path in base.glob(pattern):
            if path.name != "original":  # the original panoramas come from the views, before captioning
                shutil.rmtree(path) if path.is_dir() else path.unlink()


def _kill_during(cmd: list[str], moment, work: Path, delay: float) -> None:
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        while not moment(work):
            assert proc.poll() is None, "the run ended before the moment to kill it"
            time.sleep(0.005)
        time.sleep(delay)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _final(path: Path) -> Path:
    """Where a file in a job's staging folder (.{scan}.partial/) ends up when the job finishes."""
    return Path(*[re.sub(r"^\.(.+)\.partial$", r"\1", part) for part in path.parts])


def _rerun_outputs(cmd: list[str]) -> list[Path]:
    """Outputs of the jobs the resumed run will run (Snakemake's dry run)."""
    dry = subprocess.run([*cmd, "-n"], cwd=ROOT, capture_output=True, text=True)
    assert dry.returncode == 0, dry.stderr[-2000:]
    return [Path(f) for line in dry.stdout.splitlines() if line.strip().startswith("output:")
            for f in line.split(":", 1)[1].strip().split(", ")]


def _finished_files(work: Path, rerun: list[Path]) -> dict[Path, int]:
    """mtime of every file finished before the kill (a job's output that will not run again, or
    a panorama in a staging folder .{scan}.partial/), at its path once its job has ended."""
    files = [*(work / "captions").glob("*.jsonl"), *(work / "adapters").glob("*/*"),
             *(work / "generated").glob("*/*/*/*")]
    return {_final(p): p.stat().st_mtime_ns for p in files
            if p.is_file() and not any(p == o or o in p.parents for o in rerun)}


def _first_progress(log: Path, label: str) -> int:
    """Where the restarted job started again, as its log says (the work it kept)."""
    m = re.search(rf"^{label}[^:]*: resuming with (\d+) of (\d+) ", log.read_text(), re.M)
    assert m, log.read_text()[-2000:]
    return int(m[1])


@pytest.mark.parametrize("stage", list(CASES))
def test_killed_run_resumes_to_the_same_bytes(stage, generated_run, run_copy):
    target, moment = CASES[stage]
    reference = generated_run[2]  # an uninterrupted run of every case's target (conftest)
    base, config = run_copy  # the shared run's stages before this one, finished (their times kept)
    _remove_from(base, stage)
    work, logs = base / "work", base / "results" / "logs"
    cmd = _command([target], config)
    _kill_during(cmd, moment, work, delay=random.Random(stage).uniform(0.0, 0.3))

    unlock = subprocess.run([*cmd, "--unlock"], cwd=ROOT, capture_output=True, text=True)
    assert unlock.returncode == 0, unlock.stderr[-2000:]
    kept = _finished_files(work, _rerun_outputs(cmd))
    if stage == "captions":
        (part,) = _captions_started(work)
        lines_kept = part.read_bytes().count(b"\n")  # complete lines; a cut last line is redone
        assert not part.with_suffix("").exists(), "killed after the stage finished"
    elif stage == "adapt":
        running = [c for c in _adapt_checkpointed(work)
                   if not (c.parents[1] / "pytorch_lora_weights.safetensors").exists()]
        assert running, "killed after the stage finished"
        ckpt = max(running)
        kind, step = ckpt.parents[1].name, int(ckpt.stem.split("_")[1])
    else:
        staged = _generation_started(work)
        assert staged and not any(_final(p.parents[1]).exists() for p in staged), "killed after the stage finished"

    rerun = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr[-3000:]

    for path, mtime in kept.items():  # nothing finished before the kill was written again
        assert path.stat().st_mtime_ns == mtime, path
    if stage == "captions":
        assert _first_progress(logs / "captions" / f"{part.name[:-len('.jsonl.partial')]}.log",
                               "captions") == lines_kept
    elif stage == "adapt":
        assert _first_progress(logs / "adapt" / f"{kind}.log", f"adapt {kind}") == step
    else:  # the staged panoramas of the killed job among the kept files
        assert {_final(p) for p in staged} <= set(kept)
    assert not list(work.rglob("*.partial")), "a staging file or folder was left behind"

    resumed = output_hashes(base)
    assert resumed, "nothing written"
    assert set(resumed) <= set(reference)
    assert {f: reference[f] for f in resumed} == resumed
    expected = {"captions": "work/captions/", "adapt": "work/adapters/", "generate": "work/generated/"}[stage]
    assert any(f.startswith(expected) for f in resumed)
