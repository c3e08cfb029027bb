"""End-to-end: the Snakemake world target on the tiny config, and bad configs."""
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from conftest import SNAKEMAKE, pipeline_targets

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.workflow  # every test here runs snakemake or a CLI: the slow tier


def _config(tmp_path, test_config, **changes):
    cfg = yaml.safe_load(yaml.safe_dump(test_config, sort_keys=False))
    cfg["data_dir"] = str(tmp_path / "data")
    cfg["results_dir"] = str(tmp_path / "results")
    cfg["work_dir"] = str(tmp_path / "work")
    for key, value in changes.items():
        node = cfg
        *parents, last = key.split(".")
        for p in parents:
            node = node[p]
        node[last] = value
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))  # the sets keep their order (the tables' rows)
    return path


def _snakemake(*args):
    return subprocess.run([*SNAKEMAKE, *args], cwd=ROOT, capture_output=True, text=True)


def test_the_pipeline_so_far_and_a_second_run_does_nothing(pipeline_run, test_config):
    # the run of all_generated shared with test_resume and test_slurm (conftest; random super-tiny
    # base models stand in for models/tiny-sd there, to keep it fast), then the rest of the pipeline
    tmp_path, cfg, run = pipeline_run
    targets = pipeline_targets(tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    data = tmp_path / "data"
    scans = (data / "connectivity" / "scans.txt").read_text().split()
    assert len(scans) == 3
    for scan in scans:
        assert any((data / "v1" / "scans" / scan / "matterport_skybox_images").glob("*_skybox3_sami.jpg"))
    for split in ("train", "val_seen", "val_unseen", "test"):
        assert (data / "annotations" / f"R2R_{split}.json").stat().st_size > 100
    assert (tmp_path / "results" / "logs" / "world_annotations.log").exists()
    from panogenpp.config import load_config

    # the resolved config of the run, beside its results: config.yaml with the run's overlay merged on
    assert yaml.safe_load((tmp_path / "results" / "config.yaml").read_text()) == load_config(cfg)
    assert list((tmp_path / "results" / "logs" / "benchmarks" / "world_scan").glob("*.tsv"))
    work = tmp_path / "work"
    train = [s for s in scans if (work / "captions" / f"{s}.jsonl").exists()]
    assert len(train) == 1  # only the training scan is captioned (captions.splits: [train])
    for scan in scans:
        vps = [p.name for p in (work / "views" / scan).iterdir() if p.is_dir()]
        assert vps and all(len(list((work / "views" / scan / v).glob("*.png"))) == 36 for v in vps)
        assert sorted(p.stem for p in (work / "panoramas" / "original" / scan).glob("*.png")) == sorted(vps)
    lines = (work / "captions" / f"{train[0]}.jsonl").read_text().splitlines()
    n_vps = len([p for p in (work / "views" / train[0]).iterdir() if p.is_dir()])
    assert len(lines) == 36 * n_vps
    import json
    captions = json.loads((work / "captions" / "captions.json").read_text())
    assert len(captions) == len(lines) and all(v[0].startswith("a photo of") for v in captions.values())
    for kind in ("text2img", "inpaint"):
        assert (work / "adapters" / kind / "pytorch_lora_weights.safetensors").stat().st_size > 0
    for s in test_config["generate"]["sets"]:
        gen = [p for p in (work / "generated" / s / train[0]).iterdir() if p.is_dir()]
        assert len(gen) == test_config["generate"]["max_per_scan"]
        for vp in gen:
            assert len(list(vp.glob("*.png"))) == 36
            assert json.loads((vp / "generation.json").read_text())["set"] == s
        assert len(list((work / "panoramas" / s / train[0]).glob("*.png"))) == len(gen)
    assert (tmp_path / "results" / "figures" / "generation_comparison.png").stat().st_size > 10000
    import h5py
    import pandas as pd

    with h5py.File(work / "features" / "original.hdf5") as f:  # every viewpoint of every scan, DUET's layout
        assert len(f) == sum(len([p for p in (work / "views" / s).iterdir() if p.is_dir()]) for s in scans)
        ds = f[next(iter(f))]
        assert ds.shape == (36, f.attrs["feature_dim"] + f.attrs["logits_dim"]) and ds.dtype == "float32"
    fid = pd.read_csv(tmp_path / "results" / "fid_table.csv")
    assert {"PanoGen", "PanoGen++ inpainting", "PanoGen++ outpainting"} <= set(fid["method"])
    assert fid["extractor"].dropna().str.startswith("clip:").all()
    fid_diffs = pd.read_csv(tmp_path / "results" / "fid_table_differences.csv")  # each set against each earlier one
    assert [(r.set, r.reference_set) for r in fid_diffs.itertuples()] == [
        ("inpaint", "panogen"), ("outpaint", "panogen"), ("outpaint", "inpaint")]
    # the same noise with and without the adapters: views compared position by position
    n_gen = fid.set_index("set").loc["outpaint", "n_views"]
    assert (fid_diffs["views_compared"] == n_gen).all() and (fid_diffs["view_distance"] > 0).all()
    assert (fid_diffs["real_view_distance"] > 0).all()
    table = pd.read_csv(tmp_path / "results" / "r2r_table.csv")
    assert list(table["method"]) == ["DUET", "PanoGen", "PanoGen++ inpainting", "PanoGen++ outpainting",
                                     "random walk", "shortest-path oracle"]
    oracle = table.set_index("method").loc["shortest-path oracle"]
    assert float(oracle["val_seen SR"]) == 100.0 and float(oracle["val_unseen NE"]) == 0.0
    # the paired comparisons: every set against DUET, the adapted sets against PanoGen, on the same episodes
    diffs = pd.read_csv(tmp_path / "results" / "r2r_table_differences.csv")
    assert len(diffs) == (3 + 2) * 2 * 2 and set(diffs["reference"]) == {"DUET", "PanoGen"}
    assert (diffs["low"] <= diffs["difference"]).all() and (diffs["difference"] <= diffs["high"]).all()
    assert table["val_unseen ΔSR vs DUET"].iloc[0] != table["val_unseen ΔSR vs DUET"].iloc[0]  # DUET: blank (NaN)
    assert (tmp_path / "results" / "figures" / "r2r_table_differences.png").stat().st_size > 5000
    # each row's fine-tuning curve: its validation SR before fine-tuning and at every evaluation (4 iterations, every 2)
    curves = pd.read_csv(tmp_path / "results" / "r2r_table_finetune.csv")
    assert list(curves.columns) == ["method", "seed", "iteration", "SR val_seen", "SR val_unseen"]
    assert all(tuple(its) == (0, 2, 4) for _, its in curves.groupby(["method", "seed"])["iteration"])
    assert set(curves["method"]) == set(table["method"]) - {"random walk", "shortest-path oracle"}
    duet = curves[curves["method"] == "DUET"]
    best = duet[duet["iteration"] > 0]["SR val_unseen"].max()  # iteration 0, the pre-trained agent, is not kept
    # one seed: the table scores best.pt, the checkpoint of the curve's best val_unseen SR
    assert (float(str(table.set_index("method").loc["DUET", "val_unseen SR"]).split(" ")[0])
            == pytest.approx(best, abs=0.006))
    assert (tmp_path / "results" / "figures" / "r2r_table_finetune.png").stat().st_size > 5000
    n_val = len(json.loads((data / "annotations" / "R2R_val_seen.json").read_text()))
    scores = pd.read_csv(tmp_path / "results" / "r2r_table_scores.csv")
    assert set(scores["split"]) == {"val_seen", "val_unseen"}
    assert (scores[scores["split"] == "val_seen"]["n"] == 3 * n_val).all()  # one episode per instruction
    sub = json.loads((tmp_path / "results" / "agent" / "R2R" / "none" / "seed0" / "submission.json").read_text())
    assert sub and all(t["trajectory"][0][0] for t in sub)
    again = _snakemake(*targets, "--cores", "2", "--configfile", str(cfg), "-n")
    assert again.returncode == 0
    assert "Nothing to be done" in again.stdout + again.stderr
    # a new agent setting retrains the agents and leaves the random walk and the oracle as they are
    changed = yaml.safe_load(cfg.read_text())
    changed["agent"]["finetune"]["lr"] *= 2
    (tmp_path / "config_lr.yaml").write_text(yaml.safe_dump(changed, sort_keys=False))
    plan = _snakemake(str(tmp_path / "results" / "r2r_table.csv"), "--cores", "2", "-n",
                      "--configfile", str(tmp_path / "config_lr.yaml"))
    assert plan.returncode == 0, plan.stderr[-3000:]
    jobs = plan.stdout + plan.stderr
    assert "rule agent_finetune:" in jobs and "rule sanity_eval:" not in jobs, jobs[-3000:]


def test_the_reverie_table_after_the_pipeline(pipeline_copy):
    """results/reverie_table.csv on a copy of the shared run taken on to the R2R table
    (conftest.pipeline_copy: only REVERIE's jobs run): object features, REVERIE pre-training with
    OG, fine-tuning, evaluation with pred_objid."""
    import h5py
    import pandas as pd

    run_dir, _ = pipeline_copy
    target = str(run_dir / "results" / "reverie_table.csv")
    plan = _snakemake(target, "--cores", "2", "-n", "--configfile", str(run_dir / "config.yaml"))
    assert plan.returncode == 0, plan.stderr[-3000:]
    assert "rule generate:" not in plan.stdout + plan.stderr and "rule agent_pretrain:" in plan.stdout + plan.stderr
    run = _snakemake(target, "--cores", "2", "--configfile", str(run_dir / "config.yaml"))
    assert run.returncode == 0, run.stderr[-3000:]
    table = pd.read_csv(target).set_index("method")
    assert list(table.index) == ["DUET", "PanoGen", "PanoGen++ inpainting", "PanoGen++ outpainting",
                                 "random walk", "shortest-path oracle"]
    for col in ("TL", "OSR", "SR", "SPL[official]", "RGS", "RGSPL"):  # REVERIE's SPL is its official one
        assert f"val_unseen {col}" in table.columns
    oracle = table.loc["shortest-path oracle"]
    assert float(oracle["val_unseen SR"]) == 100.0 and float(oracle["val_unseen RGS"]) == 100.0
    diffs = pd.read_csv(run_dir / "results" / "reverie_table_differences.csv")
    assert {"SR", "SPL", "RGS", "RGSPL"} <= set(diffs["metric"])
    sub = json.loads((run_dir / "results" / "agent" / "REVERIE" / "none" / "seed0" / "submission.json").read_text())
    assert sub and all(isinstance(t["pred_objid"], int) for t in sub)
    with h5py.File(run_dir / "work" / "features" / "objects" / "original.hdf5") as f:
        boxes = json.loads((run_dir / "data" / "annotations" / "BBoxes.json").read_text())
        assert set(f) == set(boxes)  # every viewpoint, empty where nothing is boxed
        k = next(k for k in f if f[k].shape[0])
        assert list(f[k].attrs["obj_ids"]) == [int(o) for o, b in boxes[k].items() if b["visible_pos"]]
    log = (run_dir / "work" / "agent" / "REVERIE" / "none" / "seed0" / "log.csv").read_text().splitlines()[0]
    assert "rgs_val_unseen" in log.split(",")


CHROMIUM = "/usr/bin/chromium"  # Debian's; tests/run.sh installs it


def _rendered_report(report: Path, tmp_path: Path) -> dict:
    """What headless Chromium shows of a `snakemake --report` file: tests/report_probe.js, appended to
    a copy, goes through its menu and results and leaves JSON in a <pre> (id "probe")."""
    import html

    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (tests/run.sh does)")
    page = report.read_text()
    end = page.rindex("</body>")
    probe = (Path(__file__).parent / "report_probe.js").read_text()
    probed = tmp_path / "probed.html"
    probed.write_text(f"{page[:end]}<script>{probe}</script>{page[end:]}")
    # no network here: the background-networking flags keep Chromium from waiting on it
    run = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                          "--disable-background-networking", "--disable-component-update", "--disable-sync",
                          "--disable-dev-shm-usage", f"--user-data-dir={tmp_path / 'chromium-profile'}",
                          "--virtual-time-budget=60000", "--dump-dom", probed.as_uri()],
                         capture_output=True, text=True, timeout=600)
    found = re.findall(r'<pre id="probe">(.*?)</pre>', run.stdout, re.S)
    assert found, f"no probe output (exit {run.returncode}): {run.stderr[-3000:]}"
    return json.loads(html.unescape(found[-1]))


def test_the_report_shows_every_table_and_figure_built(pipeline_run, tmp_path):
    """docs/pipeline.md, The report: `snakemake --report results/report.html`, no target named, on the
    folder of the shared run (the tables of the test above), opened in headless Chromium: it shows every
    result table and figure that was built (and no other), and a plain `snakemake` has nothing to
    do there."""
    from PIL import Image

    base, cfg, built = pipeline_run
    assert built.returncode == 0, built.stderr[-3000:]
    report = tmp_path / "report.html"  # not in the shared run's folder: its results are compared elsewhere
    run = _snakemake("--report", str(report), "--configfile", str(cfg))
    assert run.returncode == 0, run.stderr[-3000:]
    shown = _rendered_report(report, tmp_path)
    assert not shown["errors"] and shown["done"], shown
    for category in ("Tables", "Generated environments", "Domain adaptation"):
        assert category in shown["menu"], shown["menu"]
    products = {"results/r2r_table.csv": "Tables", "results/figures/r2r_table_differences.png": "Tables",
                "results/figures/r2r_table_finetune.png": "Tables",
                "results/fid_table.csv": "Tables", "results/figures/fid_table_differences.png": "Tables",
                "results/figures/generation_comparison.png": "Generated environments",
                "work/adapters/text2img/loss.png": "Domain adaptation",
                "work/adapters/inpaint/loss.png": "Domain adaptation"}
    for rel, category in products.items():
        rows = [r for r in shown["rows"] if r["label"].endswith(rel)]
        assert len(rows) == 1, (rel, [r["label"] for r in shown["rows"]])
        row, path = rows[0], base / rel
        assert row["category"] == category, row
        if path.suffix == ".png":  # the figure itself, shown at its own size
            assert row.get("image") == list(Image.open(path).size), row
        else:  # the table's own text behind its download button
            assert row.get("download") == path.name and row.get("text") == path.read_text(), row
    adapters = {r["subcategory"] for r in shown["rows"] if r["category"] == "Domain adaptation"}
    assert adapters == {"text2img", "inpaint"}
    assert len(shown["rows"]) == len(products), [r["label"] for r in shown["rows"]]  # nothing that was not built
    # the default target: what was built is up to date
    plain = _snakemake("--cores", "2", "-n", "--configfile", str(cfg))
    assert plain.returncode == 0 and "Nothing to be done" in plain.stdout + plain.stderr, plain.stdout[-3000:]


@pytest.mark.parametrize("change, words", [
    ({"world.houses.train": "eight"}, ["world.houses.train", "integer"]),
    ({"world.skybox.size": None}, ["world.skybox.size", "None is not of type 'integer'"]),
    ({"world.colour": 3}, ["unknown key", "world.colour"]),
    ({"world.two_floor_prob": 2}, ["world.two_floor_prob", "[0, 1]"]),
    ({"views.vfov": float("nan")}, ["views.vfov", "nan is not a finite number"]),  # passes every `minimum`
    ({"adapt.lr": float("inf")}, ["adapt.lr", "inf is not a finite number"]),
])
def test_bad_config_stops_with_the_key_named(tmp_path, test_config, change, words):
    cfg = _config(tmp_path, test_config, **change)
    run = _snakemake("world", "-n", "--configfile", str(cfg))
    out = run.stdout + run.stderr
    assert run.returncode != 0
    for w in words:
        assert w in out, out
    cli = subprocess.run([sys.executable, "-m", "panogenpp.world", "--config", str(cfg)],
                         capture_output=True, text=True, cwd=ROOT)
    assert cli.returncode == 1 and "Traceback" not in cli.stderr
    lines = [ln for ln in cli.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and all(w in lines[0] for w in words), cli.stderr


def test_a_key_written_twice_stops_the_workflow_and_the_tools(tmp_path):
    """YAML keeps the last of a key written twice; the workflow and the command-line tools stop on it,
    naming the file, the key and both lines, before any job."""
    overlay = tmp_path / "twice.yaml"
    overlay.write_text("views: {vfov: 50}\nseed: 1\nviews: {width: 64}\n")
    run = _snakemake("world", "-n", "--configfile", str(overlay))
    out = run.stdout + run.stderr
    assert run.returncode != 0 and f"{overlay}: key 'views' is written twice in one mapping (lines 1 and 3)" in out, out
    cli = subprocess.run([sys.executable, "-m", "panogenpp.world", "--config", str(overlay)], capture_output=True,
                         text=True, cwd=ROOT)
    lines = [ln for ln in cli.stderr.splitlines() if ln.strip()]
    assert cli.returncode == 1 and len(lines) == 1 and "'views' is written twice" in lines[0], cli.stderr


def test_every_number_of_the_config_is_checked_finite(test_config):
    """NaN and infinities in every numeric key of the schema (as config.yaml has them), one at a time:
    one line naming that key, though a NaN passes every `minimum` and `maximum` of the schema."""
    import copy
    import math

    from panogenpp.config import check_config
    from panogenpp.errors import PanogenError

    def numbers(node, path=()):
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                yield (*path, key)
            else:
                yield from numbers(value, (*path, key))

    keys = list(numbers(test_config))
    assert len(keys) > 100 and ("views", "vfov") in keys and ("agent", "finetune", "lr") in keys
    for n, key in enumerate(keys):
        cfg = copy.deepcopy(test_config)
        node = cfg
        for k in key[:-1]:
            node = node[k]
        node[key[-1]] = (math.nan, math.inf, -math.inf)[n % 3]
        with pytest.raises(PanogenError) as err:
            check_config(cfg)
        assert (str(err.value).startswith(f"config: {'.'.join(map(str, key))}: ")
                and "not a finite number" in str(err.value))


def test_a_key_missing_from_the_merge_is_named(test_config):
    """config.yaml holds every key, so only a base without one can miss it: the schema names it."""
    import copy

    from panogenpp.config import check_config
    from panogenpp.errors import PanogenError

    cfg = copy.deepcopy(test_config)
    del cfg["world"]["skybox"]["size"]
    with pytest.raises(PanogenError, match=r"missing key world\.skybox\.size \(face size in pixels"):
        check_config(cfg)


def test_an_overlay_changes_only_what_it_names(tmp_path):
    """configs/test.yaml onto config.yaml: the overlay's keys replaced (lists whole), mappings merged
    key by key, and every other key config.yaml's; the resolved config is written beside the results."""
    from panogenpp.config import load_config

    base, test = load_config(), load_config(ROOT / "configs" / "test.yaml")
    assert test["world"]["houses"] == {"train": 1, "val_unseen": 1, "test": 1}
    assert test["world"]["families"]["all"] == ["warm", "modern"]
    assert test["world"]["families"]["train"] == base["world"]["families"]["train"]  # the mapping merged
    assert test["world"]["viewpoints"] == base["world"]["viewpoints"]
    assert (test["world"]["skybox"]["size"] == 64
            and test["world"]["skybox"]["small"] == base["world"]["skybox"]["small"])
    assert test["generate"]["sets"] == base["generate"]["sets"] and test["agent"]["model"] == base["agent"]["model"]
    overlay = tmp_path / "seeds.yaml"
    overlay.write_text("experiments: {seeds: [3, 4, 5]}\nresults_dir: " + str(tmp_path / "results") + "\n")
    both = load_config(ROOT / "configs" / "test.yaml", overlay)
    assert (both["experiments"]["seeds"] == [3, 4, 5]
            and both["experiments"]["ablations"] == test["experiments"]["ablations"])
    assert {k: v for k, v in both.items() if k not in ("experiments", "results_dir")} == \
        {k: v for k, v in test.items() if k not in ("experiments", "results_dir")}
    run = _snakemake("world_annotations", "--cores", "1", "-n", "--configfile", str(ROOT / "configs" / "test.yaml"),
                     str(overlay))
    assert run.returncode == 0, run.stderr[-2000:]


def test_unknown_scan_on_the_command_line(tmp_path, test_config):
    cfg = _config(tmp_path, test_config)
    cli = subprocess.run([sys.executable, "-m", "panogenpp.world", "--config", str(cfg), "--scan", "nosuchscan"],
                         capture_output=True, text=True, cwd=ROOT)
    assert cli.returncode == 1 and "Traceback" not in cli.stderr
    assert "nosuchscan" in cli.stderr and len(cli.stderr.strip().splitlines()) == 1


def test_real_data_layout_without_world_section(tmp_path, test_config, world_dir):
    """A config without `world` reads scans.txt and the R2R files, as for Matterport3D."""
    import shutil

    from panogenpp.mp3d import split_scans

    data = tmp_path / "mp3d"
    shutil.copytree(world_dir, data)
    splits = json.loads((data / "annotations" / "splits.json").read_text())
    expect = {s: split for split in ("train", "val_unseen", "test") for s in splits[split]}
    assert split_scans(data) == {s: expect[s] for s in (data / "connectivity" / "scans.txt").read_text().split()}
    (data / "annotations" / "splits.json").unlink()  # as in a real download: splits from R2R files
    assert split_scans(data) == {s: expect[s] for s in (data / "connectivity" / "scans.txt").read_text().split()}
    cfg = _config(tmp_path, test_config, world=None)
    text = yaml.safe_load(cfg.read_text())
    text["data_dir"] = str(data)
    cfg.write_text(yaml.safe_dump(text))
    run = _snakemake("all_panoramas", "all_captions", "-n", "--configfile", str(cfg))
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    out = run.stdout + run.stderr
    assert "world_scan" not in out
    for scan in expect:
        assert f"views/{scan}" in out


def test_real_data_without_annotations_is_one_clear_error(tmp_path, test_config, world_dir):
    import shutil

    data = tmp_path / "mp3d"
    shutil.copytree(world_dir / "connectivity", data / "connectivity")
    cfg = _config(tmp_path, test_config, world=None)
    text = yaml.safe_load(cfg.read_text())
    text["data_dir"] = str(data)
    cfg.write_text(yaml.safe_dump(text))
    run = _snakemake("all_views", "-n", "--configfile", str(cfg))
    assert run.returncode != 0 and "annotations" in run.stdout + run.stderr and "R2R" in run.stdout + run.stderr


def test_a_missing_caption_is_mended_by_the_command_its_message_gives(tmp_path, test_config):
    from panogenpp.captions import recaption_hint

    cfg = _config(tmp_path, test_config)
    built = _snakemake("all_captions", "--cores", "2", "--configfile", str(cfg))
    assert built.returncode == 0, built.stderr[-3000:]
    [captions] = (tmp_path / "work" / "captions").glob("*.jsonl")
    whole = captions.read_bytes()
    lines = whole.decode().splitlines(keepends=True)
    captions.write_text("".join(lines[:7] + lines[8:]))  # one view's caption lost
    # a plain rerun does nothing: the file exists and is newer than its inputs
    plain = _snakemake(str(captions), "--cores", "2", "--configfile", str(cfg))
    assert plain.returncode == 0 and "Nothing to be done" in plain.stdout + plain.stderr
    assert captions.read_bytes() != whole
    command = re.search(r"snakemake --cores 2 -f \S+", recaption_hint(captions)).group(0).split()[1:]
    forced = _snakemake(*command, "--configfile", str(cfg))  # the configfile after it, as the message says
    assert forced.returncode == 0, forced.stderr[-3000:]
    assert captions.read_bytes() == whole
