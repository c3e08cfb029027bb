import copy
import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake"]

# The session fixtures of the shared pipeline run: every test that uses one runs in one xdist worker
# (tests/run.sh: -n 2 --dist loadgroup), which builds them once; the other tests spread over the rest.
SHARED_RUN = {"generated_run", "pipeline_run", "run_copy", "pipeline_copy", "rule_runs"}


def pytest_collection_modifyitems(items):
    for item in items:
        if SHARED_RUN & set(item.fixturenames):
            item.add_marker(pytest.mark.xdist_group("shared_run"))


def job_counts(*args) -> dict[str, int]:
    """Snakemake's planned jobs per rule (`snakemake -n ARGS`, its "Job stats" table)."""
    run = subprocess.run([*SNAKEMAKE, "-n", *args], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    table = (run.stdout + run.stderr).split("Job stats:", 1)[1].split("\n\n", 1)[0]
    rows = [line.split() for line in table.splitlines()[3:]]
    return {r[0]: int(r[1]) for r in rows if len(r) == 2 and r[0] != "total"}


@pytest.fixture(scope="session")
def test_config():
    """configs/test.yaml resolved: config.yaml with the test overlay merged on."""
    from panogenpp.config import load_config

    return load_config(ROOT / "configs" / "test.yaml")


@pytest.fixture(scope="session")
def world_dir(tmp_path_factory, test_config):
    """The tiny test world, written once through the library."""
    from panogenpp.world import plan, write_annotations, write_scan

    out = tmp_path_factory.mktemp("world")
    cfg = copy.deepcopy(test_config)
    for entry in plan(cfg["seed"], cfg["world"]):
        write_scan(cfg["seed"], cfg["world"], entry, out, progress=False)
    write_annotations(cfg["seed"], cfg["world"], out)
    return out


# Super-tiny random models of the real classes (diffusers UNet/VAE, CLIP text encoder and
# tokenizer), saved as Stable Diffusion folders: fast stand-ins for the committed base models.
SMALL_DIFFUSION = {
    "vae": {"block_out_channels": [8, 16, 16], "norm_num_groups": 8},
    "unet": {"block_out_channels": [16, 32, 32], "norm_num_groups": 8, "attention_head_dim": 2},
    "text": {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
             "vocab_size": 300},
}


@pytest.fixture(scope="session")
def tiny_bases(tmp_path_factory):
    import torch

    from tools.tiny_sd import build_tiny_components, inpaint_unet_from, save_pipeline

    out = tmp_path_factory.mktemp("bases")
    torch.manual_seed(0)
    words = ["a photo of a kitchen with a stove", "a photo of a bedroom with a bed",
             "a photo of a bathroom with a toilet", "a photo of a living room with a sofa"]
    comps = build_tiny_components(SMALL_DIFFUSION, captions=words * 5)
    save_pipeline(out / "text2img", comps, inpainting=False, dtype=torch.float32)
    save_pipeline(out / "inpaint", {**comps, "unet": inpaint_unet_from(comps["unet"])}, inpainting=True,
                  dtype=torch.float32)
    return out


def output_hashes(base: Path) -> dict[str, str]:
    """sha256 of every workflow output under base/{data,work,results}: logs and benchmarks aside
    (they name paths and times), and the `*.fingerprint` sidecars of resumable outputs (hashes of
    the inputs' paths and mtimes, another value in every run by design)."""
    files = [p for top in ("data", "work", "results") for p in (base / top).rglob("*")
             if p.is_file() and "logs" not in p.relative_to(base).parts and p.suffix != ".fingerprint"]
    # generation.json names the adapters' folder: the run's own path, written as BASE
    return {str(p.relative_to(base)): hashlib.sha256(p.read_bytes().replace(str(base).encode(), b"BASE")).hexdigest()
            for p in files}


def workflow_config(base: Path, test_config, tiny_bases) -> Path:
    """configs/test.yaml with its folders under base and the random tiny base models (fast): the
    config of the shared run below and of every run compared with it (they differ in folders only)."""
    cfg = yaml.safe_load(yaml.safe_dump(test_config, sort_keys=False))
    cfg.update(data_dir=str(base / "data"), results_dir=str(base / "results"), work_dir=str(base / "work"))
    cfg["diffusion"].update(text2img=str(tiny_bases / "text2img"), inpaint=str(tiny_bases / "inpaint"))
    cfg["captions"]["batch_size"] = 1  # many small appends: a kill lands inside the stage (test_resume)
    cfg["generate"]["group_size"] = 1  # one panorama at a time: a kill can fall between them
    base.mkdir(parents=True)
    (base / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))  # sets keep their order
    return base / "config.yaml"


GENERATED_TARGETS = ("all_captions", "all_adapters", "all_generated")  # world to generated panoramas


@pytest.fixture(scope="session")
def generated_run(tmp_path_factory, test_config, tiny_bases):
    """One uninterrupted `snakemake GENERATED_TARGETS` on workflow_config, run once: the reference
    that test_resume's resumed runs and test_slurm's cluster run must match, and where
    test_workflow goes on with the rest of the pipeline. (folder, config, output_hashes taken
    right after the run.)"""
    base = tmp_path_factory.mktemp("generated") / "run"
    config = workflow_config(base, test_config, tiny_bases)
    run = subprocess.run([*SNAKEMAKE, *GENERATED_TARGETS, "--cores", "2", "--configfile", str(config)], cwd=ROOT,
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    # as it is now, for run_copy: the pipeline (pipeline_run) goes on in this folder
    _copy_run(base, base.parent / "generated_only")
    return base, config, output_hashes(base)


def pipeline_targets(base: Path) -> tuple[str, ...]:
    """The rest of the pipeline after GENERATED_TARGETS, to the R2R table."""
    return ("world", "all_views", "all_panoramas", "all_captions", "all_adapters", "all_generated",
            "all_features", "fid_table", str(base / "results" / "r2r_table.csv"))


@pytest.fixture(scope="session")
def pipeline_run(generated_run):
    """The shared run taken on to the R2R table (test_workflow checks it; the catalogue spoils copies
    of it): (folder, config, the snakemake run)."""
    base, config, _ = generated_run
    run = subprocess.run([*SNAKEMAKE, *pipeline_targets(base), "--cores", "2", "--configfile", str(config)], cwd=ROOT,
                         capture_output=True, text=True)
    return base, config, run


def _copy_run(base: Path, copy: Path) -> Path:
    """A copy of a run's folders (modification times kept), with the config of base/config.yaml
    pointed at them; the copy's config."""
    import shutil

    for top in ("data", "work", "results"):
        shutil.copytree(base / top, copy / top, symlinks=True)
    cfg = yaml.safe_load((base / "config.yaml").read_text())
    cfg.update(data_dir=str(copy / "data"), results_dir=str(copy / "results"), work_dir=str(copy / "work"))
    (copy / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    return copy / "config.yaml"


@pytest.fixture
def run_copy(generated_run, tmp_path):
    """(folder, config) of a copy of the shared run as all_generated left it, with its own folders:
    a later target built there runs only its own jobs and leaves the shared run's bytes alone."""
    base, _, _ = generated_run
    return tmp_path / "run", _copy_run(base.parent / "generated_only", tmp_path / "run")


@pytest.fixture
def pipeline_copy(pipeline_run, tmp_path):
    """(folder, config) of a copy of the shared run taken on to the R2R table (pipeline_run)."""
    base, _, run = pipeline_run
    assert run.returncode == 0, run.stderr[-3000:]
    return tmp_path / "run", _copy_run(base, tmp_path / "run")
