"""The catalogue of bad input (issue 32): every stage's command line and every rule, each with an
unreadable, a malformed and an inconsistent input of its own. Each ends in one line on stderr
naming the file (or key), a non-zero exit status, no traceback, the rule's log holding the line, and
no finished output changed.

    unreadable    the file cannot be read as what it should be (binary bytes, not an image, not HDF5)
    malformed     the right kind of file with wrong content (bad JSON, a missing key, a wrong size or shape)
    inconsistent  well-formed, but disagreeing with another input, the config or itself (an id the other
                  input does not have, more characters than the configured vocabulary, a view captioned twice)
"""
import json
import os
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
            f.write_text("".join(json.dumps({"scan": self.scan, "viewpoint": vp,
                                             "view": ix, "caption": "a room"}) + "\n"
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


# Files that pass a structural check but are not valid (issue 46): each names the file, the item and the field.
def _skip_a_step(i, name: str, item: int) -> tuple[Path, int]:
    """Drop the first viewpoint of the item's path whose neighbours on the path have no edge between them:
    a path that jumps at the returned index."""
    from panogenpp.mp3d import load_graph

    f = i.world() / "annotations" / name
    data = json.loads(f.read_text())
    path = data[item]["path"]
    graph = load_graph(i.world() / "connectivity", data[item]["scan"]).graph
    k = next(k for k in range(1, len(path) - 1) if not graph.has_edge(path[k - 1], path[k + 1]))
    data[item]["path"] = path[:k] + path[k + 1:]
    f.write_text(json.dumps(data))
    return f, k


def mp3d_inconsistent_jump(i):  # a step between two viewpoints with no edge: a viewpoint of the path left out
    f, k = _skip_a_step(i, "R2R_train.json", 2)
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 2", f"'path'[{k}]",
                                                      f"not a neighbour of 'path'[{k - 1}]"]


def mp3d_inconsistent_r4r_jump(i):  # an R4R path with a viewpoint left out: joined paths are walks too
    f, k = _skip_a_step(i, "R4R_train.json", 0)
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 0", f"'path'[{k}]", "not a neighbour"]


def mp3d_malformed_duplicate_id(i):
    f = i.world() / "annotations" / "R2R_val_seen.json"
    edit_json(f, lambda d: d[1].__setitem__("path_id", d[0]["path_id"]))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 1", "'path_id'", "repeats item 0"]


def mp3d_malformed_duplicate_inst_idx(i):
    f = i.world() / "annotations" / "NDH_train.json"
    edit_json(f, lambda d: d[1].__setitem__("inst_idx", d[0]["inst_idx"]))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 1", "'inst_idx'", "repeats item 0"]


def mp3d_malformed_negative_distance(i):
    f = i.world() / "annotations" / "R2R_test.json"
    edit_json(f, lambda d: d[0].__setitem__("distance", -d[0]["distance"]))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 0", "'distance'", "not negative"]


def mp3d_malformed_blank_instruction(i):
    f = i.world() / "annotations" / "REVERIE_train.json"
    edit_json(f, lambda d: d[1]["instructions"].__setitem__(0, " "))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "item 1", "'instructions[0]'", "non-blank"]


def mp3d_inconsistent_self_edge(i):  # a viewpoint flagged as unobstructed from itself
    f = i.connectivity()
    edit_json(f, lambda d: d[3]["unobstructed"].__setitem__(3, True))
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "entry 3", "'unobstructed'[3]", "own index"]


def mp3d_malformed_none_included(i):  # a connectivity whose viewpoints are all excluded: nothing to navigate
    f = i.connectivity()
    edit_json(f, lambda d: [e.__setitem__("included", False) for e in d])
    return ["panogenpp.mp3d", str(i.world())], None, [str(f), "no included viewpoint"]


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


def views_malformed_face0(i):  # face 0 larger than the five others: face 0 is named, not blamed on them
    face = i.skybox() / f"{i.first_included()}_skybox0_sami.jpg"
    resize(face, (80, 80))
    return (*_views(i, i.connectivity(), i.skybox()), [str(face), "face is 80x80", "expected 64x64 like 5 of the 6"])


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


def adapt_malformed_blank(i):  # every caption blank: an adapter trained on no text
    f = i.captions()
    f.write_text("".join(json.dumps({**json.loads(line), "caption": ""}) + "\n" for line in f.read_text().splitlines()))
    return (*_adapt(i, f), [f"{f}: line 1", "has a blank caption"])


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


def eval_malformed_heading(i):  # one element of one point wrong: the line names that element
    f, preds = _predictions(i)
    preds[1]["trajectory"][1][1] = "north"
    f.write_text(json.dumps(preds))
    return (*_eval(i, f), [str(f), "item 1", "'trajectory'[1][1] (heading)", "string 'north'"])


def eval_malformed_empty_annotations(i):  # the annotations file, not the predictions, is at fault
    f, preds = _predictions(i)
    f.write_text(json.dumps(preds))
    ann = i.world() / "annotations" / "R2R_val_unseen.json"
    ann.write_text("[]")
    return (*_eval(i, f), [f"{ann}: no episodes"])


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
               mp3d_inconsistent_jump, mp3d_inconsistent_r4r_jump, mp3d_malformed_duplicate_id,
               mp3d_malformed_duplicate_inst_idx, mp3d_malformed_negative_distance, mp3d_malformed_blank_instruction,
               mp3d_inconsistent_self_edge, mp3d_malformed_none_included,
               views_unreadable, views_malformed, views_malformed_face0, views_inconsistent,
               panoramas_unreadable, panoramas_malformed, panoramas_inconsistent,
               captions_unreadable, captions_malformed, captions_inconsistent,
               adapt_unreadable, adapt_malformed, adapt_malformed_blank, adapt_inconsistent,
               eval_unreadable, eval_malformed, eval_malformed_heading, eval_malformed_empty_annotations,
               eval_inconsistent,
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
# Every rule with an unreadable, a malformed and an inconsistent input of its own, through Snakemake
# on copies of the shared run taken on to the R2R table (conftest.pipeline_run): one copy per kind,
# its cases in five Snakemake runs (`-k`: the cases' jobs fail side by side, each on its own input).
# A case spoils files of the copy and names a target: a job not built there, or one whose outputs it
# removes first (as if never run). A spoilt file keeps its modification time: Snakemake sees no
# changed input and reruns nothing finished; only the rule's own reading stands between the bad
# input and a result. A run's cases are independent (no target waits for another case's, none reads
# another's spoilt file) and the copy is put back as it was after each run; the runs go from the
# last rules to the first, so no later run's jobs need an output an earlier run's failed job touched.
# world_scan reads no file (its input is the config, checked before any job: test_bad_input).


class Run:
    """A copy of the shared run: its folders, its three scans, and what the cases changed."""

    def __init__(self, base: Path, config: Path):
        self.base, self.config = base, config
        splits = json.loads((base / "data" / "annotations" / "splits.json").read_text())
        self.train, self.unseen, self.test = splits["train"][0], splits["val_unseen"][0], splits["test"][0]
        self._saved: list[tuple[Path, Path]] = []  # (path, its saved copy), put back in reverse order

    def data(self, *parts) -> Path:
        return self.base.joinpath("data", *parts)

    def work(self, *parts) -> Path:
        return self.base.joinpath("work", *parts)

    def results(self, *parts) -> Path:
        return self.base.joinpath("results", *parts)

    def _save(self, path: Path, move: bool) -> None:
        saved = self.base.parent / "saved" / str(len(self._saved))
        saved.parent.mkdir(exist_ok=True)
        if move:
            path.rename(saved)
        elif path.is_dir():
            shutil.copytree(path, saved, symlinks=True)
        else:
            shutil.copy2(path, saved)
        self._saved.append((path, saved))

    def spoil(self, path: Path, change) -> Path:
        """change(path) rewrites the file (or folder); its times are put back (see above)."""
        self._save(path, move=False)
        times = path.stat()
        change(path)
        os.utime(path, ns=(times.st_atime_ns, times.st_mtime_ns))
        return path

    def remove(self, *paths: Path) -> None:
        for path in paths:
            self._save(path, move=True)

    def put_back(self) -> None:
        for path, saved in reversed(self._saved):
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
            path.parent.mkdir(parents=True, exist_ok=True)  # a failed job's empty folders may be gone
            saved.rename(path)
        self._saved.clear()

    def view(self, folder: Path, ix: int, k: int = 0) -> Path:
        """View ix of the k-th viewpoint folder (sorted) of a views or generated folder."""
        return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))[k] / f"{ix}.png"

    def eval_outputs(self, task: str, name: str) -> list[Path]:
        out = self.results("agent", task, name, "seed0")
        return [out / "scores.csv", out / "episodes.csv", out / "submission.json"]


def garbage(path: Path) -> None:
    path.write_bytes(GARBAGE)


def jsonl_edit(path: Path, change) -> None:
    """change(records) edits the caption file's records in place (a list of dicts)."""
    records = [json.loads(line) for line in path.read_text().splitlines()]
    change(records)
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def torch_edit(path: Path, change) -> None:
    import torch

    state = torch.load(path, weights_only=True)
    torch.save(change(state), path)


def hdf5_edit(path: Path, change) -> None:
    import h5py

    with h5py.File(path, "r+") as f:
        change(f)


def narrower(state: dict) -> dict:  # as a checkpoint of an agent of another width would be
    key = next(k for k, v in state.items() if v.ndim == 2)
    return {**state, key: state[key][:, :-1].clone()}


def viewpoint_folders(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))


RULE_CASES: dict[str, list] = {"unreadable": [], "malformed": [], "inconsistent": []}


def rule_case(kind: str, stage: int):
    """A rule case: a function of the Run that spoils its input and returns (target, the job's log
    name under results/logs, words its one line names); `stage`: which of the copy's runs it joins."""
    def register(make):
        make.kind, make.stage = kind, stage
        RULE_CASES[kind].append(make)
        return make
    return register


# -- run 0: the viewer, which nothing waits for (first: its failed job touches no other rule's output)

def _viewer_job(r: Run):
    return str(r.results("viewer")), "viewer"


@rule_case("unreadable", 0)
def rule_viewer_unreadable(r):
    pano = r.spoil(sorted(r.work("panoramas", "original", r.unseen).glob("*.png"))[0], garbage)
    return (*_viewer_job(r), [str(pano), "not a readable image", f"snakemake --cores 2 -f {pano.parent}"])


@rule_case("malformed", 0)
def rule_viewer_malformed(r):  # a caption line without its caption
    captions = r.spoil(r.work("captions", f"{r.train}.jsonl"),
                       lambda p: jsonl_edit(p, lambda rs: rs[0].pop("caption")))
    return (*_viewer_job(r), [f"{captions}: line 1"])


@rule_case("inconsistent", 0)
def rule_viewer_inconsistent(r):  # a panorama of a viewpoint the scan's connectivity does not have
    folder = r.work("panoramas", "original", r.unseen)
    first = sorted(folder.glob("*.png"))[0]
    r.spoil(folder, lambda d: first.rename(d / ("f" * 32 + ".png")))
    return (*_viewer_job(r), ["f" * 32, "not an included viewpoint", f"snakemake --cores 2 -f {folder}"])


# -- run 1: the result table and generation of a set not generated yet (the SRM mask ablation)

def _table_job(r: Run):
    r.remove(*(r.results(f"r2r_table{end}.csv") for end in ("", "_scores", "_differences", "_finetune")),
             r.results("figures", "r2r_table_differences.png"), r.results("figures", "r2r_table_finetune.png"))
    return str(r.results("r2r_table.csv")), "tables/r2r_table"


@rule_case("unreadable", 1)
def rule_table_unreadable(r):
    scores = r.spoil(r.eval_outputs("R2R", "panogen-p30")[0], garbage)
    return (*_table_job(r), [str(scores), "cannot be read", f"snakemake --cores 2 -f {scores}"])


@rule_case("malformed", 1)
def rule_table_malformed(r):  # a score file without a column
    import pandas as pd

    scores = r.spoil(r.eval_outputs("R2R", "panogen-p30")[0],
                     lambda p: pd.read_csv(p).drop(columns=["SR"]).to_csv(p, index=False))
    return (*_table_job(r), [str(scores), "['SR'] are missing", f"snakemake --cores 2 -f {scores}"])


@rule_case("inconsistent", 1)
def rule_table_inconsistent(r):  # a row scored on other episodes than the baseline
    import pandas as pd

    def other_episodes(p):
        frame = pd.read_csv(p)
        frame["instr_id"] = frame["instr_id"].astype(str) + "9"
        frame.to_csv(p, index=False)

    episodes = r.spoil(r.eval_outputs("R2R", "panogen-p30")[1], other_episodes)
    return (*_table_job(r), ["panogen-p30", "other episodes"])


def _generate_job(r: Run):
    return str(r.work("generated", "inpaint-SRM", r.train)), f"generate/inpaint-SRM/{r.train}"


@rule_case("unreadable", 1)
def rule_generate_unreadable(r):  # the inpainting adapter's weights
    weights = r.spoil(r.work("adapters", "inpaint", "pytorch_lora_weights.safetensors"), garbage)
    return (*_generate_job(r), [str(weights)])


@rule_case("malformed", 1)
def rule_generate_malformed(r):  # the adapter's record without its kind
    record = r.spoil(r.work("adapters", "inpaint", "adapter.json"), lambda p: edit_json(p, lambda d: d.pop("kind")))
    return (*_generate_job(r), [str(record)])


@rule_case("inconsistent", 1)
def rule_generate_inconsistent(r):  # captions that miss a view of a viewpoint it generates
    import yaml

    from panogenpp.generation import select_viewpoints
    from panogenpp.mp3d import load_connectivity

    cfg = yaml.safe_load(r.config.read_text())
    included = [v.image_id for v in load_connectivity(r.data("connectivity", f"{r.train}_connectivity.json"))
                if v.included]
    vp = select_viewpoints(included, cfg["generate"]["max_per_scan"], cfg["seed"], r.train)[0]
    captions = r.spoil(r.work("captions", f"{r.train}.jsonl"),
                       lambda p: jsonl_edit(p, lambda rs: rs.remove(next(x for x in rs
                                                                         if (x["viewpoint"], x["view"]) == (vp, 4)))))
    return (*_generate_job(r), [str(captions), f"viewpoint {vp} view 4", "snakemake --cores 2 -f"])


# -- run 2: an agent's evaluation and Table 6

def _agent_eval_job(r: Run):
    r.remove(*r.eval_outputs("R2R", "none"))
    return str(r.eval_outputs("R2R", "none")[0]), "agent_eval/R2R/none/seed0"


@rule_case("unreadable", 2)
def rule_agent_eval_unreadable(r):
    best = r.spoil(r.work("agent", "R2R", "none", "seed0", "best.pt"), garbage)
    return (*_agent_eval_job(r), [str(best), "not a torch file of agent weights", f"snakemake --cores 2 -f {best}"])


@rule_case("malformed", 2)
def rule_agent_eval_malformed(r):  # a checkpoint without one of its tensors
    best = r.spoil(r.work("agent", "R2R", "none", "seed0", "best.pt"),
                   lambda p: torch_edit(p, lambda s: dict(list(s.items())[1:])))
    return (*_agent_eval_job(r), [str(best), "1 missing"])


@rule_case("inconsistent", 2)
def rule_agent_eval_inconsistent(r):  # a checkpoint of an agent of another width than the config's
    best = r.spoil(r.work("agent", "R2R", "none", "seed0", "best.pt"), lambda p: torch_edit(p, narrower))
    return (*_agent_eval_job(r), [str(best), "weights of another model size", "agent.model"])


def _fid_table_job(r: Run):
    r.remove(r.results("fid_table.csv"), r.results("fid_table_differences.csv"),
             r.results("figures", "fid_table_differences.png"))
    return str(r.results("fid_table.csv")), "fid_table"


@rule_case("unreadable", 2)
def rule_fid_table_unreadable(r):
    view = r.spoil(r.view(r.work("generated", "outpaint", r.train), 20), garbage)
    return (*_fid_table_job(r), [str(view), "not a readable image"])


@rule_case("malformed", 2)
def rule_fid_table_malformed(r):  # a generated view of another size
    folder = r.work("generated", "outpaint", r.train)
    view = r.spoil(r.view(folder, 20), lambda p: resize(p, (32, 24)))
    return (*_fid_table_job(r), [str(view), "32x24", "64x48", f"snakemake --cores 2 -f {folder} "])


@rule_case("inconsistent", 2)
def rule_fid_table_inconsistent(r):  # a generated viewpoint the original views do not have
    folder = r.work("generated", "outpaint", r.train)
    first = viewpoint_folders(folder)[0]
    r.spoil(folder, lambda p: first.rename(p / ("f" * 32)))
    return (*_fid_table_job(r), [str(folder / ("f" * 32)), "set outpaint", f"snakemake --cores 2 -f {folder} "])


# -- run 3: the rules nothing later in the pipeline waits for here, side by side

def _adapt_job(r: Run):  # the one-panorama ablation's adapter (experiments.ablations.max_panoramas: [1])
    return str(r.work("adapters", "n1", "inpaint", "adapter.json")), "adapt/n1/inpaint"


@rule_case("unreadable", 3)
def rule_adapt_unreadable(r):
    captions = r.spoil(r.work("captions", f"{r.train}.jsonl"), garbage)
    return (*_adapt_job(r), [str(captions), "the file is corrupt"])


@rule_case("malformed", 3)
def rule_adapt_malformed(r):  # a caption line without its caption
    captions = r.spoil(r.work("captions", f"{r.train}.jsonl"), lambda p: jsonl_edit(p, lambda rs: rs[3].pop("caption")))
    return (*_adapt_job(r), [f"{captions}: line 4", "expected an object with keys"])


@rule_case("inconsistent", 3)
def rule_adapt_inconsistent(r):  # a caption of a viewpoint the views folder does not have, in place of one it has
    captions = r.work("captions", f"{r.train}.jsonl")
    first = json.loads(captions.read_text().splitlines()[0])
    r.spoil(captions, lambda p: jsonl_edit(p, lambda rs: rs[0].update(viewpoint="f" * 32)))
    return (*_adapt_job(r), [str(captions), f"viewpoint {first['viewpoint']} view {first['view']}"])


def _features_job(r: Run):
    r.remove(r.work("features", "inpaint.hdf5"))
    return str(r.work("features", "inpaint.hdf5")), "features/inpaint"


@rule_case("unreadable", 3)
def rule_features_unreadable(r):
    view = r.spoil(r.view(r.work("generated", "inpaint", r.train), 7), garbage)
    return (*_features_job(r), [str(view), "not a readable image"])


@rule_case("malformed", 3)
def rule_features_malformed(r):  # a generated view of another size than the config's
    view = r.spoil(r.view(r.work("generated", "inpaint", r.train), 7), lambda p: resize(p, (32, 24)))
    return (*_features_job(r), [str(view), "32x24", "64x48"])


@rule_case("inconsistent", 3)
def rule_features_inconsistent(r):  # a viewpoint folder with 35 of the 36 views its siblings have
    view = r.view(r.work("generated", "inpaint", r.train), 35)
    r.remove(view)
    return (*_features_job(r), [str(view)])


def _generation_figure_job(r: Run):
    r.remove(r.results("figures", "generation_comparison.png"))
    return str(r.results("figures", "generation_comparison.png")), "generation_figure"


def _first_panorama(r: Run, gen_set: str) -> Path:
    return sorted(r.work("panoramas", gen_set, r.train).glob("*.png"))[0]  # the figure's first row


@rule_case("unreadable", 3)
def rule_generation_figure_unreadable(r):
    pano = r.spoil(_first_panorama(r, "inpaint"), garbage)
    return (*_generation_figure_job(r), [str(pano), "not a readable image",
                                     f"snakemake --cores 2 -f {pano.parent}"])


@rule_case("malformed", 3)
def rule_generation_figure_malformed(r):  # a panorama of another size than the original's
    pano = r.spoil(_first_panorama(r, "outpaint"), lambda p: resize(p, (64, 64)))
    return (*_generation_figure_job(r), [str(pano), "64x64", "128x64", f"snakemake --cores 2 -f {pano.parent}"])


@rule_case("inconsistent", 3)
def rule_generation_figure_inconsistent(r):  # one set's panoramas of other viewpoints than the others'
    folder = r.work("panoramas", "outpaint", r.train)
    r.spoil(folder, lambda d: [p.rename(p.with_name(p.name.replace(p.stem, p.stem[::-1]))) for p in d.glob("*.png")])
    return (*_generation_figure_job(r), [str(r.work("panoramas")), "outpaint", "snakemake --cores 2 -f"])


def _panoramas_job(r: Run):
    r.remove(r.work("panoramas", "original", r.test))
    return str(r.work("panoramas", "original", r.test)), f"panoramas/original/{r.test}"


@rule_case("unreadable", 3)
def rule_panoramas_unreadable(r):
    view = r.spoil(r.view(r.work("views", r.test), 5), garbage)
    return (*_panoramas_job(r), [str(view), "not a readable image", f"snakemake --cores 2 -f {view.parents[1]}"])


@rule_case("malformed", 3)
def rule_panoramas_malformed(r):  # one view of another size than its 35 siblings
    view = r.spoil(r.view(r.work("views", r.test), 5), lambda p: resize(p, (32, 24)))
    return (*_panoramas_job(r), [str(view), "32x24"])


@rule_case("inconsistent", 3)
def rule_panoramas_inconsistent(r):  # a viewpoint folder with 35 of the 36 views
    view = r.view(r.work("views", r.test), 35)
    r.remove(view)
    return (*_panoramas_job(r), [str(view), "missing"])


def _captions_job(r: Run):  # the captions of a scan outside the captioned splits: a job not built
    return str(r.work("captions", f"{r.unseen}.jsonl")), f"captions/{r.unseen}"


@rule_case("unreadable", 3)
def rule_captions_unreadable(r):
    view = r.spoil(r.view(r.work("views", r.unseen), 5), garbage)
    return (*_captions_job(r), [str(view), "corrupt view image", f"snakemake --cores 2 -f {view.parents[1]}"])


@rule_case("malformed", 3)
def rule_captions_malformed(r):  # the world's metadata of the scan cut short
    meta = r.spoil(r.data("v1", "scans", r.unseen, "world_metadata.json"), lambda p: p.write_text(p.read_text()[:-100]))
    return (*_captions_job(r), [str(meta), "corrupt world metadata", f"snakemake --cores 2 -f {meta}"])


@rule_case("inconsistent", 3)
def rule_captions_inconsistent(r):  # the metadata of another scan in the scan's place
    meta = r.data("v1", "scans", r.unseen, "world_metadata.json")
    other = r.data("v1", "scans", r.test, "world_metadata.json")
    r.spoil(meta, lambda p: p.write_bytes(other.read_bytes()))
    return (*_captions_job(r), [str(meta), f"metadata of scan {r.test}, not of {r.unseen}"])


def _object_features_job(r: Run):  # REVERIE's object features of a set: not built for the R2R table
    return str(r.work("features", "objects", "panogen.hdf5")), "object_features/panogen"


@rule_case("unreadable", 3)
def rule_object_features_unreadable(r):
    boxes = r.spoil(r.data("annotations", "BBoxes.json"), garbage)
    return (*_object_features_job(r), [str(boxes), "cannot be read"])


@rule_case("malformed", 3)
def rule_object_features_malformed(r):  # an object without its visible views
    boxes = r.data("annotations", "BBoxes.json")
    key = next(k for k, objs in json.loads(boxes.read_text()).items() if objs)
    r.spoil(boxes, lambda p: edit_json(p, lambda d: next(iter(d[key].values())).pop("visible_pos")))
    return (*_object_features_job(r), [str(boxes), key, "visible_pos"])


@rule_case("inconsistent", 3)
def rule_object_features_inconsistent(r):  # boxes of a view index the views do not have
    boxes = r.data("annotations", "BBoxes.json")
    key = next(k for k, objs in json.loads(boxes.read_text()).items()
               if k.startswith(r.train) and any(o["visible_pos"] for o in objs.values()))

    def view_36(d):
        box = next(o for o in d[key].values() if o["visible_pos"])
        box["visible_pos"][0] = 36

    r.spoil(boxes, lambda p: edit_json(p, view_36))
    return (*_object_features_job(r), [str(boxes), key, "36"])


def _sanity_eval_job(r: Run):
    r.remove(*r.eval_outputs("R2R", "random"))
    return str(r.eval_outputs("R2R", "random")[0]), "sanity_eval/R2R/random/seed0"


@rule_case("unreadable", 3)
def rule_sanity_eval_unreadable(r):
    ann = r.spoil(r.data("annotations", "R2R_test.json"), garbage)
    return (*_sanity_eval_job(r), [str(ann), "cannot be read"])


@rule_case("malformed", 3)
def rule_sanity_eval_malformed(r):  # an episode without its path
    ann = r.spoil(r.data("annotations", "R2R_test.json"), lambda p: edit_json(p, lambda d: d[0].pop("path")))
    return (*_sanity_eval_job(r), [str(ann), "item 0", "path"])


@rule_case("inconsistent", 3)
def rule_sanity_eval_inconsistent(r):  # a path through a viewpoint the scan's connectivity does not have
    ann = r.spoil(r.data("annotations", "R2R_test.json"),
                  lambda p: edit_json(p, lambda d: d[0]["path"].__setitem__(1, "f" * 32)))
    return (*_sanity_eval_job(r), [str(ann), "item 0", "f" * 32])


def _agent_pretrain_job(r: Run):
    r.remove(r.work("agent", "pretrain", "panogen", "seed0", "model.pt"))
    return str(r.work("agent", "pretrain", "panogen", "seed0", "model.pt")), "agent_pretrain/panogen/seed0"


@rule_case("unreadable", 3)
def rule_agent_pretrain_unreadable(r):
    features = r.spoil(r.work("features", "panogen.hdf5"), garbage)
    return (*_agent_pretrain_job(r), [str(features), "not a readable HDF5 feature file"])


@rule_case("malformed", 3)
def rule_agent_pretrain_malformed(r):  # a viewpoint's features without their 36 rows
    features = r.work("features", "panogen.hdf5")

    def cut(f):
        key = sorted(f.keys())[0]
        data = f[key][:35]
        attrs = dict(f[key].attrs)
        del f[key]
        f.create_dataset(key, data=data).attrs.update(attrs)

    r.spoil(features, lambda p: hdf5_edit(p, cut))
    return (*_agent_pretrain_job(r), [str(features), "(35,"])


@rule_case("inconsistent", 3)
def rule_agent_pretrain_inconsistent(r):  # a set's features of another width than the original features
    features = r.work("features", "panogen.hdf5")

    def wider(f):
        for key in list(f.keys()):
            data, attrs = f[key][:], dict(f[key].attrs)
            del f[key]
            f.create_dataset(key, data=__import__("numpy").pad(data, ((0, 0), (0, 1)))).attrs.update(attrs)

    r.spoil(features, lambda p: hdf5_edit(p, wider))
    return (*_agent_pretrain_job(r), [str(features), "columns", "the same encoder"])


def _agent_finetune_job(r: Run):  # an ablation's agent (replacement 10 %): not built for the R2R table
    return str(r.work("agent", "R2R", "outpaint-p10", "seed0", "best.pt")), "agent_finetune/R2R/outpaint-p10/seed0"


@rule_case("unreadable", 3)
def rule_agent_finetune_unreadable(r):
    pretrained = r.spoil(r.work("agent", "pretrain", "outpaint", "seed0", "model.pt"), garbage)
    return (*_agent_finetune_job(r), [str(pretrained), "not a torch file of agent weights",
                                  f"snakemake --cores 2 -f {pretrained}"])


@rule_case("malformed", 3)
def rule_agent_finetune_malformed(r):  # a torch file that is not a state dict
    pretrained = r.spoil(r.work("agent", "pretrain", "outpaint", "seed0", "model.pt"),
                         lambda p: torch_edit(p, lambda s: list(s.values())))
    return (*_agent_finetune_job(r), [str(pretrained), "not a state dict"])


@rule_case("inconsistent", 3)
def rule_agent_finetune_inconsistent(r):  # pre-trained weights of another model width
    pretrained = r.spoil(r.work("agent", "pretrain", "outpaint", "seed0", "model.pt"),
                         lambda p: torch_edit(p, narrower))
    return (*_agent_finetune_job(r), [str(pretrained), "weights of another model size"])


# -- run 4: captions.json, the views of a scan, the agent's tokenizer

def _captions_json_job(r: Run):
    r.remove(r.work("captions", "captions.json"))
    return str(r.work("captions", "captions.json")), "captions/captions_json"


@rule_case("unreadable", 4)
def rule_captions_json_unreadable(r):
    captions = r.spoil(r.work("captions", f"{r.train}.jsonl"), garbage)
    return (*_captions_json_job(r), [str(captions), "the file is corrupt"])


@rule_case("malformed", 4)
def rule_captions_json_malformed(r):  # a caption that is not a string
    captions = r.spoil(r.work("captions", f"{r.train}.jsonl"),
                       lambda p: jsonl_edit(p, lambda rs: rs[5].update(caption=5)))
    return (*_captions_json_job(r), [f"{captions}: line 6", "bad field types"])


@rule_case("inconsistent", 4)
def rule_captions_json_inconsistent(r):  # one view captioned twice, differently
    captions = r.work("captions", f"{r.train}.jsonl")
    r.spoil(captions, lambda p: jsonl_edit(p, lambda rs: rs.append({**rs[2], "caption": "another caption"})))
    first = json.loads(captions.read_text().splitlines()[2])
    return (*_captions_json_job(r), [str(captions), f"{first['scan']}_{first['viewpoint']}_{first['view']}",
                                 "captioned twice, differently", f"line 3 of {captions}"])


def _views_job(r: Run):
    r.remove(r.work("views", r.test))
    return str(r.work("views", r.test)), f"views/{r.test}"


def _face(r: Run, scan: str, face: int) -> Path:
    from panogenpp.mp3d import load_connectivity

    vp = next(v.image_id for v in load_connectivity(r.data("connectivity", f"{scan}_connectivity.json")) if v.included)
    return r.data("v1", "scans", scan, "matterport_skybox_images", f"{vp}_skybox{face}_sami.jpg")


@rule_case("unreadable", 4)
def rule_views_unreadable(r):
    face = r.spoil(_face(r, r.test, 0), garbage)
    return (*_views_job(r), [str(face), "not a readable image"])


@rule_case("malformed", 4)
def rule_views_malformed(r):  # one face smaller than the others
    face = r.spoil(_face(r, r.test, 2), lambda p: resize(p, (32, 32)))
    return (*_views_job(r), [str(face), "face is 32x32", "expected 64x64"])


@rule_case("inconsistent", 4)
def rule_views_inconsistent(r):  # the connectivity of another scan in the scan's place
    face = _face(r, r.unseen, 0).name
    other = r.data("connectivity", f"{r.unseen}_connectivity.json")
    r.spoil(r.data("connectivity", f"{r.test}_connectivity.json"), lambda p: p.write_bytes(other.read_bytes()))
    return (*_views_job(r), [face, "missing"])


def _agent_tokenizer_job(r: Run):
    r.remove(r.work("agent", "tokenizer"))
    return str(r.work("agent", "tokenizer")), "agent_tokenizer"


@rule_case("unreadable", 4)
def rule_agent_tokenizer_unreadable(r):
    ann = r.spoil(r.data("annotations", "R2R_train.json"), garbage)
    return (*_agent_tokenizer_job(r), [str(ann), "cannot be read"])


@rule_case("malformed", 4)
def rule_agent_tokenizer_malformed(r):  # an episode without its instructions
    ann = r.spoil(r.data("annotations", "R2R_train.json"), lambda p: edit_json(p, lambda d: d[1].pop("instructions")))
    return (*_agent_tokenizer_job(r), [str(ann), "item 1", "instructions"])


@rule_case("inconsistent", 4)
def rule_agent_tokenizer_inconsistent(r):  # instructions with more distinct characters than the vocabulary's size
    ann = r.spoil(r.data("annotations", "R2R_train.json"),
                  lambda p: edit_json(p, lambda d: d[0]["instructions"].__setitem__(
                      0, "".join(map(chr, range(0x4E00, 0x5300))))))
    return (*_agent_tokenizer_job(r), ["agent.tokenizer.vocab_size 1000", f"instructions of {ann}", "distinct"])


# -- run 5: the world's annotations (every agent job waits for them)

def _world_annotations_job(r: Run):
    ann = r.data("annotations")
    r.remove(*sorted(ann.glob("*.json")), r.data("connectivity", "scans.txt"))
    return str(r.data("annotations", "splits.json")), "world_annotations"


@rule_case("unreadable", 5)
def rule_world_annotations_unreadable(r):
    conn = r.data("connectivity", f"{r.unseen}_connectivity.json")
    r.spoil(conn, garbage)
    return (*_world_annotations_job(r), [str(conn), "cannot be read"])


@rule_case("malformed", 5)
def rule_world_annotations_malformed(r):  # the metadata without its per-view part
    meta = r.spoil(r.data("v1", "scans", r.unseen, "world_metadata.json"),
                   lambda p: edit_json(p, lambda d: d.pop("views")))
    return (*_world_annotations_job(r),
            [str(meta), "corrupt world metadata", "views", f"snakemake --cores 2 -f {meta}"])


@rule_case("inconsistent", 5)
def rule_world_annotations_inconsistent(r):  # the metadata of another scan in the scan's place
    meta = r.data("v1", "scans", r.unseen, "world_metadata.json")
    other = r.data("v1", "scans", r.test, "world_metadata.json")
    r.spoil(meta, lambda p: p.write_bytes(other.read_bytes()))
    return (*_world_annotations_job(r), [str(meta), f"metadata of scan {r.test}, not of {r.unseen}"])


def _controls_job(r: Run):  # the shuffled control, not built by the shared run: its covered viewpoints' views
    import yaml

    from panogenpp.generation import select_viewpoints
    from panogenpp.mp3d import load_connectivity

    cfg = yaml.safe_load(r.config.read_text())
    included = [v.image_id for v in load_connectivity(r.data("connectivity", f"{r.train}_connectivity.json"))
                if v.included]
    covered = select_viewpoints(included, cfg["generate"]["max_per_scan"], cfg["seed"], r.train)
    return (str(r.work("generated", "shuffled", r.train)), "controls/shuffled"), r.work("views", r.train), covered


@rule_case("unreadable", 5)
def rule_controls_unreadable(r):
    job, views, covered = _controls_job(r)
    view = r.spoil(views / covered[0] / "3.png", garbage)
    return (*job, [str(view), "not a readable image", f"snakemake --cores 2 -f {views}"])


@rule_case("malformed", 5)
def rule_controls_malformed(r):  # one view of another size than its 35 siblings
    job, views, covered = _controls_job(r)
    view = r.spoil(views / covered[0] / "5.png", lambda p: resize(p, (32, 24)))
    return (*job, [str(view), "view is 32x24", "view 0 of the viewpoint is 64x48"])


@rule_case("inconsistent", 5)
def rule_controls_inconsistent(r):  # a covered viewpoint of the connectivity without its views
    job, views, covered = _controls_job(r)
    r.spoil(views, lambda d: shutil.rmtree(d / covered[1]))
    return (*job, [str(views / covered[1] / "0.png"), "missing"])


def _hashes(base: Path) -> dict[str, str]:
    """The run's outputs (conftest.output_hashes) but results/config.yaml, the resolved config of
    the latest run, which every run rewrites."""
    from conftest import output_hashes

    return {k: v for k, v in output_hashes(base).items() if k != "results/config.yaml"}


@pytest.fixture(scope="session")
def rule_runs(pipeline_run, tmp_path_factory):
    """Each kind's cases run on its own copy of the shared run, run by run; the three kinds' copies
    run side by side (separate folders: one Snakemake each). {kind: {case name: (the snakemake run,
    the job's log, its words, what the run changed or added)}}."""
    from conftest import SNAKEMAKE, _copy_run

    base, _, run = pipeline_run
    assert run.returncode == 0, run.stderr[-3000:]
    runs = {}
    for kind in RULE_CASES:
        folder = tmp_path_factory.mktemp(kind)
        runs[kind] = Run(folder / "run", _copy_run(base, folder / "run"))
    results: dict[str, dict] = {kind: {} for kind in RULE_CASES}
    for stage in sorted({c.stage for cases in RULE_CASES.values() for c in cases}):
        started = {}
        for kind, r in runs.items():
            made = {c.__name__: c(r) for c in RULE_CASES[kind] if c.stage == stage}
            if made:
                before = _hashes(r.base)
                # files, not pipes: a full pipe would hold its Snakemake up until we read it
                out, err = (open(r.base.parent / f"stage{stage}.{end}", "w+") for end in ("out", "err"))
                snake = subprocess.Popen([*SNAKEMAKE, *(t for t, _, _ in made.values()), "-k", "--cores", "2",
                                          "--configfile", str(r.config)], cwd=ROOT, text=True, stdout=out, stderr=err)
                started[kind] = (made, before, snake, out, err)
        for kind, (made, before, snake, out, err) in started.items():
            r = runs[kind]
            snake.wait()
            with out, err:
                texts = [f.seek(0) or f.read() for f in (out, err)]
            done = subprocess.CompletedProcess(snake.args, snake.returncode, *texts)
            after = _hashes(r.base)
            changed = sorted(k for k in before if after.get(k) != before[k])
            # nothing new but staging files (".name.partial" folders, "name.partial" files: kept for a resumed run)
            added = sorted(k for k in set(after) - set(before)
                           if not (k.endswith(".partial") or any(p.startswith(".") for p in Path(k).parts)))
            for name, (target, log, words) in made.items():
                log_file = r.results("logs", f"{log}.log")
                results[kind][name] = (done, log_file.read_text() if log_file.exists() else None, words,
                                       changed + added)
            r.put_back()
    return results


ALL_RULE_CASES = [c for kind in RULE_CASES.values() for c in kind]


@pytest.mark.workflow
@pytest.mark.parametrize("case", ALL_RULE_CASES, ids=lambda c: c.__name__.removeprefix("rule_").replace("_", "-"))
def test_rule(case, rule_runs):
    """The job fails, its log ends with the one error line (no traceback in it), the line names
    every word and is on the terminal too, and every file the run had finished is as it was."""
    snake, text, words, changed = rule_runs[case.kind][case.__name__]
    assert snake.returncode != 0, snake.stdout[-2000:] + snake.stderr[-2000:]
    assert text is not None, snake.stderr[-3000:]  # the job ran: no other case's job held it back
    assert "Traceback" not in text, text
    lines = [line for line in text.splitlines() if line.strip()]
    line = lines[-1]
    assert line.startswith("panogenpp: error: ") and [x for x in lines if x.startswith("panogenpp: ")] == [line], text
    for w in words:
        assert w in line, (w, line)
    assert line in snake.stderr  # on the terminal too, beside Snakemake's pointer to the log
    assert not changed, changed  # nothing finished is changed or lost, by any job of the run


def test_every_rule_has_a_case_of_each_kind():
    import re

    rules = set(re.findall(r"^rule (\w+):", "".join(p.read_text() for p in (ROOT / "rules").glob("*.smk")), re.M))
    scripted = {r for r in rules if r not in ("world", "world_scan")}  # world: a target; world_scan reads no file
    for kind, cases in RULE_CASES.items():
        covered = {c.__name__.removeprefix("rule_").rsplit(f"_{kind}", 1)[0] for c in cases}
        assert covered == scripted, (kind, sorted(scripted - covered), sorted(covered - scripted))
