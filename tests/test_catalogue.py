"""The catalogue of bad input (issue 32): every stage's command line and every rule family, each with
an unreadable, a malformed and an inconsistent input of its own. Each ends in one line on stderr
naming the file (or key), a non-zero exit status, no traceback, the rule's log holding the line, and
no finished output changed.

    unreadable    the file cannot be read as what it should be (binary bytes, not an image, not HDF5)
    malformed     the right kind of file with wrong content (bad JSON, a missing key, a wrong size or shape)
    inconsistent  well-formed, but disagreeing with another input (an id the other input does not have)
"""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GARBAGE = bytes(range(128, 256)) * 4  # not UTF-8, not JSON, not an image, not HDF5
FINISHED = b"a finished output of an earlier run\n"


# --------------------------------------------------------------------------- shared inputs


@pytest.fixture(scope="session")
def sliced(world_dir, tmp_path_factory, test_config):
    """The training scan's views ({views}/{scan}/{viewpoint}/{0..35}.png) at the test config's size."""
    from panogenpp.mp3d import load_connectivity, load_scans
    from panogenpp.views import slice_scan

    scan = load_scans(world_dir / "connectivity" / "scans.txt")[0]
    views = tmp_path_factory.mktemp("catalogue") / "views"
    v = test_config["views"]
    slice_scan(load_connectivity(world_dir / "connectivity" / f"{scan}_connectivity.json"),
               world_dir / "v1" / "scans" / scan / "matterport_skybox_images", views / scan, v["source"], v["width"],
               v["height"], v["vfov"], v["format"], progress=False)
    return views, scan


class Inputs:
    """What one case builds its input from: the tiny world and one scan's views, copied into tmp_path
    before they are spoilt (the session's copies are shared)."""

    def __init__(self, tmp_path: Path, world_dir: Path, sliced):
        self.tmp, self.world_dir = tmp_path, world_dir
        self.views_dir, self.scan = sliced

    def world(self) -> Path:
        out = self.tmp / "data"
        if not out.exists():
            shutil.copytree(self.world_dir, out)
        return out

    def views(self, n: int = 2) -> Path:
        """A views folder holding the scan's first n viewpoints."""
        out = self.tmp / "views"
        if not out.exists():
            for vp in self.viewpoints()[:n]:
                shutil.copytree(self.views_dir / self.scan / vp, out / self.scan / vp)
        return out

    def viewpoints(self) -> list[str]:
        return sorted(p.name for p in (self.views_dir / self.scan).iterdir() if p.is_dir())

    def view(self, ix: int = 5) -> Path:
        return self.views() / self.scan / self.viewpoints()[0] / f"{ix}.png"

    def connectivity(self, scan: str | None = None) -> Path:
        return self.world() / "connectivity" / f"{scan or self.scan}_connectivity.json"

    def skybox(self, scan: str | None = None) -> Path:
        return self.world() / "v1" / "scans" / (scan or self.scan) / "matterport_skybox_images"

    def first_included(self, scan: str | None = None) -> str:
        return next(e["image_id"] for e in json.loads(self.connectivity(scan).read_text()) if e["included"])

    def other_scan(self) -> str:
        return next(s for s in (self.world() / "connectivity" / "scans.txt").read_text().split() if s != self.scan)

    def captions(self) -> Path:
        """The complete caption file of the views() folder."""
        f = self.tmp / "captions" / f"{self.scan}.jsonl"
        if not f.exists():
            f.parent.mkdir(parents=True)
            f.write_text("".join(json.dumps({"scan": self.scan, "viewpoint": vp, "view": ix, "caption": "a room"}) + "\n"
                                 for vp in self.viewpoints()[:2] for ix in range(36)))
        return f

    def finished(self, path: Path) -> Path:
        """A finished output of an earlier run at path, which the failed run must leave as it is."""
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(FINISHED)
        return path


def resize(path: Path, size: tuple[int, int]) -> None:
    from PIL import Image

    with Image.open(path) as im:
        im.convert("RGB").resize(size).save(path)


def shard(path: Path, scan: str, viewpoint: str, shape=(36, 8), encoder: str = "models/tiny-clip") -> Path:
    """A small feature shard as write_shard writes it (file attributes: the encoder's)."""
    import h5py
    import numpy as np

    with h5py.File(path, "w") as f:
        f.attrs.update({"encoder": encoder, "feature_dim": 8, "logits_dim": 0})
        ds = f.create_dataset(f"{scan}_{viewpoint}", data=np.zeros(shape, np.float32))
        ds.attrs.update({"scanId": scan, "viewpointId": viewpoint, "image_w": 64, "image_h": 48, "vfov": 60.0})
    return path


def edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


# --------------------------------------------------------------------------- the stage command lines
# Each case returns (arguments after `python -m`, the finished output to keep, words the line names).


def world_unreadable(i):
    (i.tmp / "overlay.yaml").write_bytes(GARBAGE)
    keep = i.finished(i.tmp / "w" / "annotations" / "R2R_train.json")
    return ["panogenpp.world", "--out", str(i.tmp / "w"), "--config", str(i.tmp / "overlay.yaml")], keep, \
        [str(i.tmp / "overlay.yaml"), "not a text file"]


def world_malformed(i):
    (i.tmp / "overlay.yaml").write_text("world:\n  houses: {train: one}\n")
    keep = i.finished(i.tmp / "w" / "annotations" / "R2R_train.json")
    return ["panogenpp.world", "--out", str(i.tmp / "w"), "--config", str(i.tmp / "overlay.yaml")], keep, \
        ["world.houses.train"]


def world_inconsistent(i):  # a scan the config's world does not have
    keep = i.finished(i.tmp / "w" / "annotations" / "R2R_train.json")
    return ["panogenpp.world", "--out", str(i.tmp / "w"), "--config", "configs/test.yaml", "--scan", "NoSuchScan1"], \
        keep, ["--scan NoSuchScan1", "not a scan of this world"]


def mp3d_unreadable(i):
    (i.world() / "connectivity" / "scans.txt").write_bytes(GARBAGE)
    return ["panogenpp.mp3d", str(i.world())], None, [str(i.world() / "connectivity" / "scans.txt"), "cannot be read"]


def mp3d_malformed(i):  # an annotation item without its path
    f = i.world() / "annotations" / "R2R_train.json"
    edit_json(f, lambda d: d[1].pop("path"))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 1", "path"]


def mp3d_inconsistent(i):  # a path through a viewpoint the scan's connectivity does not have
    f = i.world() / "annotations" / "R2R_val_unseen.json"
    edit_json(f, lambda d: d[0]["path"].__setitem__(1, "f" * 32))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 0", "f" * 32]


def _views(i, connectivity, images):
    keep = i.finished(i.tmp / "out" / i.first_included() / "0.png")
    return ["panogenpp.views", "--connectivity", str(connectivity), "--images", str(images), "--out",
            str(i.tmp / "out"), "--config", "configs/test.yaml"], keep


def views_unreadable(i):
    face = i.skybox() / f"{i.first_included()}_skybox0_sami.jpg"
    face.write_bytes(GARBAGE)
    return (*_views(i, i.connectivity(), i.skybox()), [str(face), "not a readable image"])


def views_malformed(i):  # one face smaller than the others
    face = i.skybox() / f"{i.first_included()}_skybox2_sami.jpg"
    resize(face, (32, 32))
    return (*_views(i, i.connectivity(), i.skybox()), [str(face), "face is 32x32", "expected 64x64"])


def views_inconsistent(i):  # the connectivity of one scan, the skyboxes of another
    other = i.other_scan()
    face = i.skybox(other) / f"{i.first_included()}_skybox0_sami.jpg"
    return (*_views(i, i.connectivity(), i.skybox(other)), [str(face), "missing"])


def _panoramas(i):
    keep = i.finished(i.tmp / "out" / f"{i.viewpoints()[0]}.png")
    return ["panogenpp.panoramas", "--views", str(i.views() / i.scan), "--out", str(i.tmp / "out"), "--config",
            "configs/test.yaml"], keep


def panoramas_unreadable(i):
    i.view().write_bytes(GARBAGE)
    return (*_panoramas(i), [str(i.view()), "not a readable image"])


def panoramas_malformed(i):  # one view of another size than its 35 siblings
    resize(i.view(), (32, 24))
    return (*_panoramas(i), [str(i.view()), "32x24"])


def panoramas_inconsistent(i):  # a viewpoint folder with 35 of the 36 views
    i.view(35).unlink()
    return (*_panoramas(i), [str(i.view(35)), "missing"])


def _captions(i):
    keep = i.finished(i.tmp / "captions" / f"{i.other_scan()}.jsonl")
    return ["panogenpp.captions", "--views", str(i.views()), "--scan", i.scan, "--out", str(i.tmp / "captions"),
            "--backend", "world", "--data-dir", str(i.world()), "--config", "configs/test.yaml", "--no-progress"], keep


def captions_unreadable(i):
    i.view().write_bytes(GARBAGE)
    return (*_captions(i), [str(i.view()), "corrupt view image"])


def captions_malformed(i):  # the world's metadata of the scan cut short
    meta = i.world() / "v1" / "scans" / i.scan / "world_metadata.json"
    meta.write_text(meta.read_text()[:-100])
    return (*_captions(i), [str(meta), "corrupt world metadata"])


def captions_inconsistent(i):  # views of a viewpoint the world's metadata does not know
    vp = i.viewpoints()[0]
    (i.views() / i.scan / vp).rename(i.views() / i.scan / ("f" * 32))
    return (*_captions(i), ["f" * 32, "no metadata for viewpoint"])


def _adapt(i, captions):
    keep = i.finished(i.tmp / "adapter" / "pytorch_lora_weights.safetensors")
    return ["panogenpp.adapt", "--base", "models/tiny-sd/inpaint", "--kind", "inpaint", "--views", str(i.views()),
            "--captions", str(captions), "--out", str(i.tmp / "adapter"), "--config", "configs/test.yaml"], keep


def adapt_unreadable(i):
    i.captions().write_bytes(GARBAGE)
    return (*_adapt(i, i.captions()), [str(i.captions()), "the file is corrupt"])


def adapt_malformed(i):  # a caption line without its caption
    f = i.captions()
    lines = f.read_text().splitlines()
    lines[3] = json.dumps({k: v for k, v in json.loads(lines[3]).items() if k != "caption"})
    f.write_text("\n".join(lines) + "\n")
    return (*_adapt(i, f), [f"{f}: line 4"])


def adapt_inconsistent(i):  # captions of a scan whose views are not in the views folder
    f = i.captions()
    other = i.other_scan()
    f.write_text(f.read_text().replace(i.scan, other))
    return (*_adapt(i, f), [other, "not found"])


def _eval(i, predictions, *extra):
    f = i.world() / "annotations" / "R2R_val_unseen.json"
    keep = i.finished(i.tmp / "metrics.csv")
    return ["panogenpp.eval", "--predictions", str(predictions), "--annotations", str(f), "--connectivity",
            str(i.world() / "connectivity"), "--out", str(keep), *extra], keep


def _predictions(i) -> tuple[Path, list]:
    from panogenpp.mp3d import expand_episodes

    eps = expand_episodes(json.loads((i.world() / "annotations" / "R2R_val_unseen.json").read_text()))
    return i.tmp / "preds.json", [{"instr_id": e["instr_id"], "trajectory": [[v, 0.0, 0.0] for v in e["path"]]}
                                  for e in eps]


def eval_unreadable(i):
    f, _ = _predictions(i)
    f.write_bytes(GARBAGE)
    return (*_eval(i, f), [str(f), "cannot be read"])


def eval_malformed(i):  # a prediction without its trajectory
    f, preds = _predictions(i)
    del preds[1]["trajectory"]
    f.write_text(json.dumps(preds))
    return (*_eval(i, f), [str(f), "trajectory"])


def eval_inconsistent(i):  # a prediction for an episode the annotations do not have
    f, preds = _predictions(i)
    preds[0]["instr_id"] = "999999_0"
    f.write_text(json.dumps(preds))
    return (*_eval(i, f, "--allow-missing"), [str(f), "999999_0"])


def features_unreadable(i):
    bad = i.tmp / "a.hdf5"
    bad.write_bytes(GARBAGE)
    good = shard(i.tmp / "b.hdf5", i.scan, i.viewpoints()[0])
    keep = i.finished(i.tmp / "original.hdf5")
    return ["panogenpp.features", "--merge", str(good), str(bad), "--out", str(keep)], keep, \
        [str(bad), "not a readable HDF5 feature file"]


def features_malformed_view(i):  # a view of another size than the config's
    resize(i.view(), (32, 24))
    keep = i.finished(i.tmp / "shard.hdf5")
    return ["panogenpp.features", "--views", str(i.views() / i.scan), "--out", str(keep), "--config",
            "configs/test.yaml"], keep, [str(i.view()), "32x24", "64x48"]


def features_malformed_shard(i):  # a shard whose features do not have 36 rows
    a = shard(i.tmp / "a.hdf5", i.scan, i.viewpoints()[0])
    b = shard(i.tmp / "b.hdf5", i.scan, i.viewpoints()[1], shape=(35, 8))
    keep = i.finished(i.tmp / "original.hdf5")
    return ["panogenpp.features", "--merge", str(a), str(b), "--out", str(keep)], keep, \
        [str(b), f"{i.scan}_{i.viewpoints()[1]}", "(35, 8)"]


def features_inconsistent(i):  # shards of two encoders
    a = shard(i.tmp / "a.hdf5", i.scan, i.viewpoints()[0])
    b = shard(i.tmp / "b.hdf5", i.scan, i.viewpoints()[1], encoder="openai/clip-vit-base-patch16")
    keep = i.finished(i.tmp / "original.hdf5")
    return ["panogenpp.features", "--merge", str(a), str(b), "--out", str(keep)], keep, \
        [str(b), "written by another encoder"]


STAGE_CASES = [world_unreadable, world_malformed, world_inconsistent,
               mp3d_unreadable, mp3d_malformed, mp3d_inconsistent,
               views_unreadable, views_malformed, views_inconsistent,
               panoramas_unreadable, panoramas_malformed, panoramas_inconsistent,
               captions_unreadable, captions_malformed, captions_inconsistent,
               adapt_unreadable, adapt_malformed, adapt_inconsistent,
               eval_unreadable, eval_malformed, eval_inconsistent,
               features_unreadable, features_malformed_view, features_malformed_shard, features_inconsistent]


def one_line(run, *words) -> str:
    """The run's one error line: exit status 1, no traceback, and it names every word (no progress
    bar either: bars are drawn on a terminal only)."""
    assert "Traceback" not in run.stderr, run.stderr
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, run.stderr
    assert run.returncode == 1, (run.returncode, run.stderr)
    assert lines[0].startswith("panogenpp: error: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.mark.parametrize("case", STAGE_CASES, ids=lambda c: c.__name__.replace("_", "-", 1))
def test_stage_cli(case, tmp_path, world_dir, sliced):
    argv, keep, words = case(Inputs(tmp_path, world_dir, sliced))
    run = subprocess.run([sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True)
    one_line(run, *words)
    if keep is not None:
        assert keep.read_bytes() == FINISHED


# --------------------------------------------------------------------------- the rules
# One family a case, where its script reads an input the command lines above do not: each on a copy
# of the shared finished run (conftest.generated_run, whose bytes other tests compare), its target a
# job not built there, so what the run finished is all there before and must be all there after. A
# spoilt file keeps its modification time: Snakemake sees no changed input and reruns nothing
# finished; only the rule's own reading stands between the bad input and a result.


def spoil(path: Path, change) -> None:
    """change(path) rewrites the file; its times are put back (see above)."""
    times = path.stat()
    change(path)
    import os

    os.utime(path, ns=(times.st_atime_ns, times.st_mtime_ns))


def train_scan(base: Path) -> str:
    [captions] = (base / "work" / "captions").glob("*.jsonl")
    return captions.stem


def rule_fails(base: Path, config: Path, target: str, log: str, *words) -> str:
    """snakemake TARGET fails, its job's log ends with the one error line (no traceback in it), the
    line names every word, and every file the run had finished is as it was; returns the line."""
    from conftest import SNAKEMAKE, output_hashes

    def hashes():  # results/config.yaml aside: every run rewrites it, the resolved config of the latest run
        return {k: v for k, v in output_hashes(base).items() if k != "results/config.yaml"}

    before = hashes()
    run = subprocess.run([*SNAKEMAKE, target, "--cores", "1", "--configfile", str(config)], cwd=ROOT,
                         capture_output=True, text=True)
    assert run.returncode != 0, run.stdout[-2000:] + run.stderr[-2000:]
    log_file = base / "results" / "logs" / f"{log}.log"
    text = log_file.read_text()
    assert "Traceback" not in text, text
    lines = [line for line in text.splitlines() if line.strip()]
    line = lines[-1]
    assert line.startswith("panogenpp: error: ") and [l for l in lines if l.startswith("panogenpp: ")] == [line], text
    for w in words:
        assert w in line, (w, line)
    assert line in run.stderr  # on the terminal too, beside Snakemake's pointer to the log
    after = hashes()
    assert {k: after.get(k) for k in before} == before  # nothing finished is changed or lost
    # and nothing new but staging folders (".name.partial", kept for a resumed run)
    assert all(any(part.startswith(".") for part in Path(k).parts) for k in set(after) - set(before)), \
        sorted(set(after) - set(before))
    return line


@pytest.mark.workflow
def test_rule_adapt_with_a_malformed_caption_file(run_copy):
    base, config = run_copy
    captions = base / "work" / "captions" / f"{train_scan(base)}.jsonl"

    def drop_a_key(path):
        lines = path.read_text().splitlines()
        lines[3] = json.dumps({k: v for k, v in json.loads(lines[3]).items() if k != "caption"})
        path.write_text("\n".join(lines) + "\n")

    spoil(captions, drop_a_key)
    # the adapter of the one-panorama ablation (experiments.ablations.max_panoramas: [1]): not built yet
    rule_fails(base, config, str(base / "work" / "adapters" / "n1" / "inpaint" / "adapter.json"), "adapt/n1/inpaint",
               f"{captions}: line 4", "expected an object with keys")


@pytest.mark.workflow
def test_rule_generate_with_captions_that_miss_a_view(run_copy):
    import yaml

    from panogenpp.generation import select_viewpoints
    from panogenpp.mp3d import load_connectivity

    base, config = run_copy
    cfg = yaml.safe_load(config.read_text())
    scan = train_scan(base)
    included = [v.image_id for v in load_connectivity(base / "data" / "connectivity" / f"{scan}_connectivity.json")
                if v.included]
    vp = select_viewpoints(included, cfg["generate"]["max_per_scan"], cfg["seed"], scan)[0]  # one it generates
    captions = base / "work" / "captions" / f"{scan}.jsonl"
    keep = [line for line in captions.read_text().splitlines(keepends=True)
            if (json.loads(line)["viewpoint"], json.loads(line)["view"]) != (vp, 4)]
    spoil(captions, lambda p: p.write_text("".join(keep)))
    # an ablation's set (the SRM mask strategy): not generated yet; its inputs are checked before any model loads
    rule_fails(base, config, str(base / "work" / "generated" / "inpaint-SRM" / scan), f"generate/inpaint-SRM/{scan}",
               str(captions), f"viewpoint {vp} view 4", "snakemake --cores 2 -f")


def generated_view(base: Path, gen_set: str, ix: int) -> Path:
    """View ix of the first generated viewpoint of the training scan in a set of the run."""
    folder = base / "work" / "generated" / gen_set / train_scan(base)
    return folder / sorted(p.name for p in folder.iterdir() if p.is_dir())[0] / f"{ix}.png"


@pytest.mark.workflow
def test_rule_features_with_an_unreadable_generated_view(run_copy):
    base, config = run_copy
    view = generated_view(base, "inpaint", 7)
    spoil(view, lambda p: p.write_bytes(GARBAGE))
    rule_fails(base, config, str(base / "work" / "features" / "inpaint.hdf5"), "features/inpaint",
               str(view), "not a readable image")


@pytest.mark.workflow
def test_rule_sanity_eval_with_an_annotation_that_disagrees_with_the_connectivity(run_copy):
    from conftest import SNAKEMAKE

    base, config = run_copy
    # the shared run wrote the training scan's world only: the rest of it, which the evaluation reads
    world = subprocess.run([*SNAKEMAKE, "world", "--cores", "2", "--configfile", str(config)], cwd=ROOT,
                           capture_output=True, text=True)
    assert world.returncode == 0, world.stderr[-3000:]
    ann = base / "data" / "annotations" / "R2R_val_unseen.json"
    spoil(ann, lambda p: edit_json(p, lambda d: d[0]["path"].__setitem__(1, "f" * 32)))
    rule_fails(base, config, str(base / "results" / "agent" / "R2R" / "random" / "seed0" / "scores.csv"),
               "sanity_eval/R2R/random/seed0", str(ann), "item 0", "f" * 32)


@pytest.mark.workflow
def test_rule_fid_table_with_a_generated_view_of_another_size(run_copy):
    base, config = run_copy
    view = generated_view(base, "outpaint", 20)
    folder = view.parent.parent
    spoil(view, lambda p: resize(p, (32, 24)))
    rule_fails(base, config, str(base / "results" / "fid_table.csv"), "fid_table", str(view), "32x24", "64x48",
               f"; regenerate {folder}")


# The agent, table and figure rules read what the pipeline's later stages wrote: copies of the shared
# run taken on to the R2R table (conftest.pipeline_copy), each case's target a job not built there or
# one whose outputs are removed first (as if never run: what rule_fails compares is what is left).


def remove_outputs(*paths: Path) -> None:
    for path in paths:
        path.unlink()


@pytest.mark.workflow
def test_rule_agent_pretrain_with_an_unreadable_feature_file(pipeline_copy):
    import yaml

    base, config = pipeline_copy
    features = base / "work" / "features" / "panogen.hdf5"
    spoil(features, lambda p: p.write_bytes(GARBAGE))
    cfg = yaml.safe_load(config.read_text())
    cfg["experiments"]["seeds"] = [0, 1]  # a second seed: its pre-training is not built yet
    config.write_text(yaml.safe_dump(cfg, sort_keys=False))
    rule_fails(base, config, str(base / "work" / "agent" / "pretrain" / "panogen" / "seed1" / "model.pt"),
               "agent_pretrain/panogen/seed1", str(features), "not a readable HDF5 feature file")


@pytest.mark.workflow
def test_rule_agent_finetune_with_an_unreadable_pretrained_checkpoint(pipeline_copy):
    base, config = pipeline_copy
    pretrained = base / "work" / "agent" / "pretrain" / "outpaint" / "seed0" / "model.pt"
    spoil(pretrained, lambda p: p.write_bytes(GARBAGE))
    # an ablation's agent (replacement 10 %), fine-tuned from that pre-training: not built yet
    rule_fails(base, config, str(base / "work" / "agent" / "R2R" / "outpaint-p10" / "seed0" / "best.pt"),
               "agent_finetune/R2R/outpaint-p10/seed0", str(pretrained), "not a torch file of agent weights",
               f"snakemake --cores 2 -f {pretrained}")


@pytest.mark.workflow
def test_rule_agent_eval_with_a_checkpoint_of_another_model_size(pipeline_copy):
    import torch

    base, config = pipeline_copy
    best = base / "work" / "agent" / "R2R" / "none" / "seed0" / "best.pt"

    def narrower(path):  # as a checkpoint of an agent with another width would be
        state = torch.load(path, weights_only=True)
        key = next(k for k, v in state.items() if v.ndim == 2)
        state[key] = state[key][:, :-1].clone()
        torch.save(state, path)

    spoil(best, narrower)
    out = base / "results" / "agent" / "R2R" / "none" / "seed0"
    remove_outputs(out / "scores.csv", out / "episodes.csv", out / "submission.json")
    rule_fails(base, config, str(out / "scores.csv"), "agent_eval/R2R/none/seed0", str(best),
               "weights of another model size", "agent.model")


@pytest.mark.workflow
def test_rule_table_with_a_score_file_without_a_column(pipeline_copy):
    import pandas as pd

    base, config = pipeline_copy
    scores = base / "results" / "agent" / "R2R" / "panogen-p30" / "seed0" / "scores.csv"
    spoil(scores, lambda p: pd.read_csv(p).drop(columns=["SR"]).to_csv(p, index=False))
    results = base / "results"
    remove_outputs(*(results / f"r2r_table{end}.csv" for end in ("", "_scores", "_differences", "_finetune")),
                   results / "figures" / "r2r_table_differences.png", results / "figures" / "r2r_table_finetune.png")
    rule_fails(base, config, str(results / "r2r_table.csv"), "tables/r2r_table", str(scores), "['SR'] are missing",
               f"snakemake --cores 2 -f {scores}")


@pytest.mark.workflow
def test_rule_generation_figure_with_an_unreadable_panorama(pipeline_copy):
    base, config = pipeline_copy
    figure = base / "results" / "figures" / "generation_comparison.png"
    if figure.exists():
        figure.unlink()
    folder = base / "work" / "panoramas" / "inpaint" / train_scan(base)
    pano = sorted(folder.glob("*.png"))[0]  # the figure's first row
    spoil(pano, lambda p: p.write_bytes(GARBAGE))
    rule_fails(base, config, str(figure), "generation_figure", str(pano), "not a readable image",
               f"snakemake --cores 2 -f {folder}")
