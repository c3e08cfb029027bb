"""Bad input in a whole data folder: one line naming the file and the field, nothing lost."""
import json
import shutil
import subprocess
import sys

import pytest

from panogenpp.errors import PanogenError
from panogenpp.mp3d import check_dataset
from conftest import ROOT


def _check(folder):
    return subprocess.run([sys.executable, "-m", "panogenpp.mp3d", str(folder)], capture_output=True, text=True)


@pytest.fixture
def world_copy(world_dir, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(world_dir / "connectivity", out / "connectivity")
    shutil.copytree(world_dir / "annotations", out / "annotations")
    return out


def test_the_generated_world_passes_the_check(world_copy):
    run = _check(world_copy)
    assert run.returncode == 0, run.stderr
    assert "3 scans" in run.stdout


def _one_line_error(run, *words):
    assert run.returncode == 1
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_malformed_connectivity(world_copy):
    f = sorted((world_copy / "connectivity").glob("*_connectivity.json"))[0]
    f.write_text(f.read_text()[:-20])
    _one_line_error(_check(world_copy), f.name)


def test_connectivity_field_of_wrong_type(world_copy):
    f = sorted((world_copy / "connectivity").glob("*_connectivity.json"))[0]
    data = json.loads(f.read_text())
    data[2]["pose"] = data[2]["pose"][:12]
    f.write_text(json.dumps(data))
    _one_line_error(_check(world_copy), f.name, "entry 2", "pose")


def test_annotation_with_unknown_scan(world_copy):
    f = world_copy / "annotations" / "R2R_train.json"
    data = json.loads(f.read_text())
    data[1]["scan"] = "NoSuchScan1"
    f.write_text(json.dumps(data))
    before = f.read_bytes()
    _one_line_error(_check(world_copy), "R2R_train.json", "item 1", "scan", "NoSuchScan1")
    assert f.read_bytes() == before  # the check never rewrites input


def test_annotation_path_with_viewpoint_of_another_scan(world_copy):
    f = world_copy / "annotations" / "R2R_val_unseen.json"
    data = json.loads(f.read_text())
    data[0]["path"][1] = "0" * 32
    f.write_text(json.dumps(data))
    _one_line_error(_check(world_copy), "R2R_val_unseen.json", "item 0", "path", "0" * 32)


def _ndh_item(world_copy):
    """A val item in NDH's layout (CVDN's tasks/NDH/data/README.md) on an R2R path of the world."""
    r2r = json.loads((world_copy / "annotations" / "R2R_val_unseen.json").read_text())[0]
    return {"inst_idx": 0, "game_idx": 0, "scan": r2r["scan"], "target": "plant", "dialog_history": [],
            "nav_camera": [], "start_pano": {"pano": r2r["path"][0], "heading": 0.0, "elevation": 0.0},
            "nav_history": r2r["path"][:1], "end_panos": r2r["path"][-1:], "planner_path": r2r["path"],
            "player_path": r2r["path"]}


def test_ndh_file_in_the_folder_is_checked_too(world_copy):
    """A CVDN download's NDH_{split}.json beside the R2R files: checked like them."""
    item = _ndh_item(world_copy)
    f = world_copy / "annotations" / "NDH_val_unseen.json"
    f.write_text(json.dumps([item]))
    run = _check(world_copy)
    assert run.returncode == 0, run.stderr
    f.write_text(json.dumps([{**item, "end_panos": [item["end_panos"][0], "0" * 32]}]))
    _one_line_error(_check(world_copy), "NDH_val_unseen.json", "item 0", "end_panos'[1]", "0" * 32)


@pytest.mark.parametrize("split, field", [("val_unseen", "player_path"), ("train", "planner_path"),
                                          ("val_seen", "end_panos"), ("train", "game_idx"), ("test", "nav_history"),
                                          ("test", "dialog_history")])
def test_ndh_item_without_a_field_its_split_needs(world_copy, split, field):
    """Train and val items need NDH's training-time fields, test items only the always-present ones
    (CVDN's data README); one line names the file, the item and the field."""
    item = _ndh_item(world_copy)
    f = world_copy / "annotations" / f"NDH_{split}.json"
    f.write_text(json.dumps([item, {k: v for k, v in item.items() if k != field}]))
    _one_line_error(_check(world_copy), f"NDH_{split}.json", "item 1", f"missing field '{field}'")


def test_reverie_test_item_without_its_id_or_start(world_copy):
    f = world_copy / "annotations" / "REVERIE_test.json"
    items = json.loads(f.read_text())
    assert "objId" not in items[0]  # the world writes REVERIE's test layout
    f.write_text(json.dumps([items[0], {**items[1], "path": []}]))
    _one_line_error(_check(world_copy), "REVERIE_test.json", "item 1", "field 'path'")
    f.write_text(json.dumps([items[0], {k: v for k, v in items[1].items() if k != "id"}]))
    _one_line_error(_check(world_copy), "REVERIE_test.json", "item 1", "missing field")


@pytest.mark.parametrize("bad", ["17DRP5sb8fy_x", "scan/../../etc", "ünïcode", ""])
def test_ids_with_other_characters(world_copy, bad):
    f = world_copy / "annotations" / "R2R_test.json"
    data = json.loads(f.read_text())
    data[0]["scan"] = bad
    f.write_text(json.dumps(data))
    _one_line_error(_check(world_copy), "R2R_test.json", "scan")


def test_bad_viewpoint_id_in_connectivity(world_copy):
    f = sorted((world_copy / "connectivity").glob("*_connectivity.json"))[0]
    data = json.loads(f.read_text())
    data[0]["image_id"] = "abc_def"
    f.write_text(json.dumps(data))
    with pytest.raises(PanogenError, match="image_id"):
        check_dataset(world_copy)


def test_scans_txt_with_bad_id(world_copy):
    f = world_copy / "connectivity" / "scans.txt"
    f.write_text(f.read_text() + "bad id\n")
    _one_line_error(_check(world_copy), "scans.txt", "line 4")


# --------------------------------------------------------------------------- captions into adaptation


@pytest.fixture
def captioned(tmp_path):
    """One scan's views ({views}/scanA/vp1/{0..35}.png) and its complete caption file."""
    from PIL import Image

    views, captions = tmp_path / "views", tmp_path / "captions" / "scanA.jsonl"
    (views / "scanA" / "vp1").mkdir(parents=True)
    for ix in range(36):
        Image.new("RGB", (8, 8), (ix, 0, 0)).save(views / "scanA" / "vp1" / f"{ix}.png")
    captions.parent.mkdir()
    captions.write_text("".join(json.dumps({"scan": "scanA", "viewpoint": "vp1",
                                            "view": ix, "caption": "a room"}) + "\n"
                                for ix in range(36)))
    return views, captions


def test_caption_viewpoint_outside_the_views_folder(captioned, tmp_path):
    views, captions = captioned
    outside = tmp_path / "outside"
    (outside / "vp1").mkdir(parents=True)
    lines = captions.read_text().splitlines()
    # an image that exists, so only the id check stands between it and the training set
    (outside / "vp1" / "0.png").write_bytes((views / "scanA" / "vp1" / "0.png").read_bytes())
    lines[3] = json.dumps({"scan": "scanA", "viewpoint": "../../outside/vp1", "view": 0, "caption": "x"})
    captions.write_text("\n".join(lines) + "\n")
    run = subprocess.run([sys.executable, "-m", "panogenpp.adapt", "--base", str(tmp_path / "no-model"),
                          "--kind", "text2img", "--views", str(views), "--captions", str(captions),
                          "--out", str(tmp_path / "adapter")], capture_output=True, text=True)
    _one_line_error(run, f"{captions}: line 4", "viewpoint '../../outside/vp1' is not a valid id")
    assert not (tmp_path / "adapter").exists()


def test_one_missing_caption_stops_adaptation(captioned):
    from panogenpp.adapt import training_pairs

    views, captions = captioned
    lines = captions.read_text().splitlines()
    del lines[7]
    captions.write_text("\n".join(lines) + "\n")
    with pytest.raises(PanogenError) as err:
        training_pairs(views, [captions], None, 0)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"{captions}: no caption for scan scanA viewpoint vp1 view 7; ")
    # a plain rerun would not caption again (the file exists): the fix forces the file's job
    assert f"snakemake --cores 2 -f {captions} " in msg


def test_a_viewpoint_without_captions_stops_adaptation(captioned):
    from panogenpp.adapt import training_pairs

    views, captions = captioned
    shutil.copytree(views / "scanA" / "vp1", views / "scanA" / "vp2")  # views of a viewpoint never captioned
    with pytest.raises(PanogenError, match="viewpoint vp2 view 0; caption the scan again"):
        training_pairs(views, [captions], 1, 0)  # also when a sample of one panorama might miss it


# --------------------------------------------------------------------------- poses


@pytest.mark.parametrize("rotation, what", [
    ([1, 0.5, 0, 0, 1, 0, 0, 0, 1], "not orthonormal"),
    ([0] * 9, "not orthonormal"),
    ([-1, 0, 0, 0, 1, 0, 0, 0, 1], "a reflection"),
])
def test_pose_that_is_not_a_rotation(world_copy, rotation, what):
    f = sorted((world_copy / "connectivity").glob("*_connectivity.json"))[0]
    data = json.loads(f.read_text())
    k = next(i for i, e in enumerate(data) if e["included"])
    pose = data[k]["pose"]
    for row in range(3):
        pose[4 * row:4 * row + 3] = rotation[3 * row:3 * row + 3]
    f.write_text(json.dumps(data))
    _one_line_error(_check(world_copy), f.name, f"entry {k} (viewpoint {data[k]['image_id']})", what, "regenerate")


def test_sheared_pose_writes_no_views(world_dir, tmp_path):
    conn = tmp_path / "x_connectivity.json"
    scan = sorted((world_dir / "connectivity").glob("*_connectivity.json"))[0]
    data = json.loads(scan.read_text())
    k = next(i for i, e in enumerate(data) if e["included"])
    data[k]["pose"][1] += 0.5
    conn.write_text(json.dumps(data))
    out = tmp_path / "views"
    run = subprocess.run([sys.executable, "-m", "panogenpp.views", "--connectivity", str(conn), "--images",
                          str(tmp_path / "no-images"), "--out", str(out)], capture_output=True, text=True)
    _one_line_error(run, f"{conn}: entry {k} (viewpoint {data[k]['image_id']}): field 'pose'", "not orthonormal")
    assert not out.exists()


def test_empty_annotation_list_is_reported(world_copy):
    f = world_copy / "annotations" / "R2R_val_unseen.json"
    f.write_text("[]\n")
    run = _check(world_copy)
    # a warning, not an error: the tiny world's own R4R_val_unseen.json is empty too
    assert run.returncode == 0 and "Traceback" not in run.stderr
    warned = [line for line in run.stderr.splitlines() if line.startswith(f"panogenpp: warning: {f}: ")]
    assert warned == [f"panogenpp: warning: {f}: an empty list: this split has no episodes, so nothing is "
                      "trained or scored on it"]


# --------------------------------------------------------------------------- errors.read_json


@pytest.mark.parametrize("content, says", [
    (None, "file not found; check the path or rerun X"),
    (b'{"a": 1}\xff', "cannot be read ('utf-8' codec can't decode byte 0xff in position 8: invalid start byte); "
                      "rerun X"),
    (b'{"a": 1,\n "b": }', "not valid JSON (Expecting value at line 2, column 7); rerun X"),
    (b"", "not valid JSON (Expecting value at line 1, column 1); rerun X"),
])
def test_read_json_says_what_is_wrong_with_the_file_and_the_fix(tmp_path, content, says):
    from panogenpp.errors import read_json

    path = tmp_path / "x.json"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(PanogenError) as err:
        read_json(path, "rerun X")
    assert str(err.value) == f"{path}: {says}"


def test_read_json_returns_the_files_value(tmp_path):
    from panogenpp.errors import read_json

    (tmp_path / "x.json").write_text('{"a": [1, 2.5, null], "é": "ü"}', encoding="utf-8")
    assert read_json(tmp_path / "x.json", "unused") == {"a": [1, 2.5, None], "é": "ü"}
    assert read_json(str(tmp_path / "x.json"), "unused") == {"a": [1, 2.5, None], "é": "ü"}  # a str path too


def test_a_model_folders_spoilt_json_names_the_file_and_the_key(tmp_path):
    from panogenpp.model_folders import check_folder

    (tmp_path / "config.json").write_text('{"model_type": "clip",')
    with pytest.raises(PanogenError) as err:
        check_folder("features.encoder", tmp_path, {}, where="my.yaml")
    assert str(err.value) == (f"my.yaml: {tmp_path / 'config.json'}: not valid JSON (Expecting property name "
                              "enclosed in double quotes at line 1, column 23); download or save the model of "
                              "features.encoder again")


# --------------------------------------------------------------------------- config overlays


@pytest.mark.parametrize("content, says", [
    (bytes(range(128, 256)), "not a text file; give a YAML config"),
    (b"\x00\x01seed: 1\n", "not valid YAML"),
    (None, "config file not found"),
])
def test_binary_or_missing_config_overlay(tmp_path, content, says):
    overlay = tmp_path / "overlay.yaml"
    if content is not None:
        overlay.write_bytes(content)
    run = subprocess.run([sys.executable, "-m", "panogenpp.world", "--out", str(tmp_path / "w"), "--config",
                          str(overlay)], capture_output=True, text=True)
    _one_line_error(run, f"{overlay}: {says}")
    assert not (tmp_path / "w").exists()


def test_unreadable_config_overlay(tmp_path, monkeypatch):
    from pathlib import Path

    from panogenpp.config import load_config

    overlay = tmp_path / "overlay.yaml"
    overlay.write_text("seed: 1\n")
    real_read = Path.read_text

    def read_text(self, *args, **kwargs):  # chmod 000 does not stop root, who runs some of the tests
        if self == overlay:
            raise PermissionError(13, "Permission denied", str(self))
        return real_read(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", read_text)
    with pytest.raises(PanogenError, match=f"^{overlay}: config file cannot be read \\(Permission denied\\); "
                                           "check its permissions$"):
        load_config(overlay)


# --------------------------------------------------------------------------- devices


def _adapt_models():
    from panogenpp.adapt import load_models

    load_models("no-such-model", "float32", "cuda")


def _pipeline():
    from panogenpp.diffusion.pipelines import load_pipeline

    load_pipeline("no-such-model", True, "cuda:0", "float32", "sdpa", False)


def _inception():
    from panogenpp.quality import InceptionExtractor

    InceptionExtractor("no-such-file.pth", "cuda")


def _agent():
    from panogenpp.agent.training import build_agent

    build_agent({"device": "cuda", "threads": 1}, None, {}, "no-such-tokenizer")


@pytest.mark.parametrize("load, key", [(_adapt_models, "diffusion.device"), (_pipeline, "diffusion.device"),
                                       (_inception, "features.device"), (_agent, "agent.device")])
def test_cuda_device_with_a_cpu_only_torch(monkeypatch, load, key):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    # the device is checked before the model (which does not exist here) is looked for
    with pytest.raises(PanogenError, match=f"^{key}: 'cuda(:0)?' but this torch sees no CUDA device .*; "
                                           "set it to cpu, or install the CUDA build of torch$"):
        load()


# --------------------------------------------------------------------------- rule scripts and stage CLIs


def _rule_run(tmp_path, capsys, error):
    """panogenpp.workflow.run of a rule script whose main() raises `error`: (exit status, log lines,
    terminal lines)."""
    from types import SimpleNamespace

    from panogenpp.workflow import run

    log = tmp_path / "rule.log"

    def main():
        print("started")
        raise error

    with pytest.raises(SystemExit) as ended:
        run(SimpleNamespace(log=[str(log)]), main)
    return ended.value.code, log.read_text().splitlines(), capsys.readouterr().err.splitlines()


@pytest.mark.parametrize("error, line, status", [
    (PanogenError("data/x.json: bad; fix it"), "panogenpp: error: data/x.json: bad; fix it", 1),
    (PermissionError(13, "Permission denied", "work/views/scanA"),
     "panogenpp: error: work/views/scanA: Permission denied; check the path, its permissions and the free disk "
     "space, or give another path", 1),
    (KeyboardInterrupt(), "panogenpp: interrupted; run the same command again to resume (finished work is kept)",
     130),
])
def test_rule_error_is_one_line_in_its_log_and_on_the_terminal(tmp_path, capsys, error, line, status):
    code, log, terminal = _rule_run(tmp_path, capsys, error)
    assert code == status
    assert log == ["started", line]  # written before the log is closed: on Slurm the log is what one reads
    assert terminal == [line]


def test_rule_bug_leaves_its_traceback_in_the_log(tmp_path, capsys):
    code, log, terminal = _rule_run(tmp_path, capsys, ZeroDivisionError("division by zero"))
    assert code == 1
    summary = f"panogenpp: error: unexpected ZeroDivisionError: division by zero (traceback in {tmp_path / 'rule.log'})"
    assert log[0] == "started" and log[1].startswith("Traceback") and log[-1] == summary
    assert terminal == [summary]


def test_rerun_after_a_kill_removes_only_its_own_stale_temporaries(tmp_path):
    """A SIGKILL mid-write leaves atomic_path's/atomic_dir's temporary beside an output; the
    job's rerun deletes it before main() runs, and leaves every other file alone (another job's
    temporary in the same folder may be in flight)."""
    from types import SimpleNamespace

    from panogenpp.io import atomic_dir, atomic_path
    from panogenpp.workflow import run

    out = tmp_path / "adapters" / "inpaint"
    out.mkdir(parents=True)
    stale = []
    for name, writer in (("loss.png", atomic_path), ("views[1]", atomic_dir)):  # [ ] matched literally
        with pytest.raises(RuntimeError), writer(out / name) as tmp:
            stale.append(tmp)
            raise RuntimeError
    stale[0].write_bytes(b"half")  # as SIGKILL leaves them: atomic_*'s own clean-up never ran
    (stale[1] / "v.png").parent.mkdir()
    (stale[1] / "v.png").write_bytes(b"half")
    kept = [out / "loss.csv", out / ".loss.csv.abc123.tmp", out / ".loss.pngx", out / "views1", out / "views[1]"]
    for p in kept[:3]:
        p.write_bytes(b"keep")
    (out / "views1").mkdir()
    (out / "views[1]").mkdir()
    seen = []
    run(SimpleNamespace(log=[], output=[str(out / "loss.png"), str(out / "views[1]")]),
        lambda: seen.append(sorted(p.name for p in out.iterdir())))
    assert seen == [sorted(p.name for p in kept)]  # gone before main() started


@pytest.mark.parametrize("error, line, status", [
    (PermissionError(13, "Permission denied", "out/table.csv"),
     "panogenpp: error: out/table.csv: Permission denied; ", 1),
    (KeyboardInterrupt(), "panogenpp: interrupted; run the same command again to resume", 130),
])
def test_stage_cli_error_is_one_line(capsys, error, line, status):
    from panogenpp.errors import exit_on_error

    def main():
        raise error

    with pytest.raises(SystemExit) as ended:
        exit_on_error(main)
    assert ended.value.code == status
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(line), err


def test_progress_bars_are_drawn_on_a_terminal_only():
    """In a rule's log or a pipe no bar: its redraws would stand before an error's one line."""
    import io

    from panogenpp.io import progress_bar

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    for out, drawn in ((io.StringIO(), False), (Terminal(), True)):
        assert list(progress_bar(range(3), desc="views scanA", progress=True, file=out)) == [0, 1, 2]
        assert ("views scanA: 100%" in out.getvalue()) == drawn, out.getvalue()
    off = Terminal()
    assert list(progress_bar(range(3), desc="views scanA", progress=False, file=off)) == [0, 1, 2]
    assert off.getvalue() == ""


# A process that stands for a job inside one long native call (a real-size UNet step on a CPU): SIGINT is
# blocked in its main thread, so the kernel hands Ctrl-C to another thread (one stands for torch's
# workers) and the main thread never sees it; without the watcher of errors.prompt_interrupt it would
# sleep its 120 s out. "python" ends it in Python code instead, where KeyboardInterrupt comes at once.
INTERRUPTED_JOB = """
import ctypes, pathlib, signal, sys, threading, time
from types import SimpleNamespace
from panogenpp.errors import exit_on_error
from panogenpp.workflow import run

entry, where, log, ready = sys.argv[1:]
signal.signal(signal.SIGINT, signal.default_int_handler)  # as at a terminal: a background shell may ignore SIGINT

def main():
    print("started", flush=True)
    if where == "native":
        threading.Thread(target=time.sleep, args=(300,), daemon=True).start()
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    pathlib.Path(ready).touch()
    ctypes.CDLL(None).sleep(120) if where == "native" else time.sleep(120)
    print("finished")

exit_on_error(main) if entry == "cli" else run(SimpleNamespace(log=[log]), main)
"""


@pytest.mark.parametrize("where", ["native", "python"])
@pytest.mark.parametrize("entry", ["cli", "rule"])
def test_ctrl_c_ends_a_job_promptly_with_one_line(tmp_path, entry, where):
    import signal
    import time

    from panogenpp.errors import INTERRUPT_GRACE_S

    script, log, ready = tmp_path / "job.py", tmp_path / "job.log", tmp_path / "ready"
    script.write_text(INTERRUPTED_JOB)
    job = subprocess.Popen([sys.executable, str(script), entry, where, str(log), str(ready)], cwd=ROOT,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    give_up = time.monotonic() + 60
    while not ready.exists():
        assert time.monotonic() < give_up and job.poll() is None, job.communicate()
        time.sleep(0.05)
    sent = time.monotonic()
    job.send_signal(signal.SIGINT)
    out, err = job.communicate(timeout=60)
    took = time.monotonic() - sent
    line = "panogenpp: interrupted; run the same command again to resume (finished work is kept)"
    assert job.returncode == 130
    assert err.splitlines() == [line]
    printed = log.read_text() if entry == "rule" else out
    assert printed.splitlines() == (["started", line] if entry == "rule" else ["started"])
    # the watcher gives the usual way out its grace time, then ends the process; Python code needs no wait
    assert (INTERRUPT_GRACE_S - 0.5 < took < INTERRUPT_GRACE_S + 10) if where == "native" else took < INTERRUPT_GRACE_S


def test_stage_cli_with_an_output_folder_it_cannot_create(world_dir, tmp_path):
    # a file where the output's parent folder should be (chmod would not stop root, who runs some tests)
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    conn = sorted((world_dir / "connectivity").glob("*_connectivity.json"))[0]
    run = subprocess.run([sys.executable, "-m", "panogenpp.views", "--connectivity", str(conn), "--images",
                          str(tmp_path), "--out", str(blocker / "views")], capture_output=True, text=True)
    _one_line_error(run, f"{blocker}", "Not a directory; check the path, its permissions")


def test_a_model_reference_that_can_be_neither_folder_nor_hub_id_is_named(tmp_path, test_config):
    import copy

    from panogenpp.config import check_models

    shutil.copytree(ROOT / "models/tiny-sd/text2img", tmp_path / "models/tiny-sd/text2img",  # its JSON files
                    ignore=lambda d, names: [n for n in names if n.endswith(".safetensors")])
    (tmp_path / "weights.pth").write_bytes(b"x")
    cfg = copy.deepcopy(test_config)
    cfg["diffusion"].update(text2img="models/tiny-sd/text2img", inpaint="stabilityai/stable-diffusion-2-inpainting")
    cfg["features"]["encoder"] = "openai/clip-vit-base-patch16"  # no openai/ here: a hub id, loading checks it
    check_models(cfg, "c.yaml", tmp_path)
    bad = {("diffusion", "text2img"): "models/tiny-sd/text2imgg",  # models/ is a folder here: a local path
           ("diffusion", "inpaint"): str(tmp_path / "nowhere"),    # absolute
           ("features", "encoder"): "./clip",
           ("agent", "model", "bert_init"): "a/b/c",               # three parts: no hub id
           ("agent", "model", "lxmert_init"): "./lxmert"}
    for keys, value in bad.items():
        broken = copy.deepcopy(cfg)
        node = broken
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
        with pytest.raises(PanogenError, match=rf"c.yaml: {'.'.join(keys)}: '{value}' does not exist; give the folder"):
            check_models(broken, "c.yaml", tmp_path)
    as_file = copy.deepcopy(cfg)
    as_file["diffusion"]["text2img"] = "weights.pth"
    with pytest.raises(PanogenError, match="diffusion.text2img: 'weights.pth' is a file, not a model folder"):
        check_models(as_file, "c.yaml", tmp_path)
    unused = copy.deepcopy(cfg)  # the world backend loads no caption model: its key is not checked
    unused["captions"].update(backend="world", model="models/none")
    check_models(unused, "c.yaml", tmp_path)
    for weights, ok in (("weights.pth", True), ("missing.pth", False)):
        w = copy.deepcopy(cfg)
        w["quality"]["inception_weights"] = weights
        if ok:
            check_models(w, "c.yaml", tmp_path)
        else:
            with pytest.raises(PanogenError, match="quality.inception_weights: 'missing.pth' is not a file"):
                check_models(w, "c.yaml", tmp_path)


@pytest.mark.workflow  # snakemake on the shared generated run
def test_a_mistyped_model_folder_stops_before_a_finished_adapter_is_touched(generated_run, tmp_path):
    import yaml
    from conftest import SNAKEMAKE, output_hashes

    base, config, _ = generated_run
    before = output_hashes(base)
    adapter = base / "work" / "adapters" / "text2img" / "pytorch_lora_weights.safetensors"
    cfg = yaml.safe_load(config.read_text())
    # a changed param: without the check Snakemake reruns adapt, deleting its outputs first
    cfg["diffusion"]["text2img"] += "x"
    typo = tmp_path / "typo.yaml"
    typo.write_text(yaml.safe_dump(cfg, sort_keys=False))
    run = subprocess.run([*SNAKEMAKE, "all_adapters", "--cores", "1", "--configfile", str(typo)], cwd=ROOT,
                         capture_output=True, text=True)
    out = run.stdout + run.stderr
    assert run.returncode != 0 and "Traceback" not in out
    assert f"diffusion.text2img: '{cfg['diffusion']['text2img']}' does not exist" in out, out
    assert adapter.is_file() and output_hashes(base) == before


def test_agent_weights_that_do_not_load_are_one_line(tmp_path):
    """load_weights: a file that is not torch's, a pickle of something else, another model's size, a
    missing file; each names the file, and the unreadable ones the command that trains it again."""
    import torch

    from panogenpp.agent.training import load_weights

    model = torch.nn.Linear(3, 2)
    cases = {"garbage.pt": (bytes(range(128, 256)) * 4, "not a torch file of agent weights (", True),
             "list.pt": ([1, 2], "not a state dict of agent weights", True),
             "wider.pt": ({"weight": torch.zeros(2, 4), "bias": torch.zeros(2)},
                          "weights of another model size (1 tensors differ,"
                          " e.g. weight (2, 4) against the configured (2, 3))",
                          False),
             "fewer.pt": ({"weight": torch.zeros(2, 3)}, "(1 missing, 0 unexpected, e.g. bias)", False),
             "missing.pt": (None, "agent weights missing", True)}
    for name, (content, says, command) in cases.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            torch.save(content, path)
        with pytest.raises(PanogenError) as err:
            load_weights(model, path)
        assert str(err.value).startswith(f"{path}: ") and says in str(err.value), str(err.value)
        assert (f"snakemake --cores 2 -f {path}" in str(err.value)) == command, str(err.value)
    before = model.weight.detach().clone()
    torch.save(torch.nn.Linear(3, 2).state_dict(), tmp_path / "ok.pt")
    load_weights(model, tmp_path / "ok.pt")
    assert not torch.equal(model.weight, before)
