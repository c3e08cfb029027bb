"""The environments viewer (panogenpp/viewer, rule viewer): the data the page gets, built from a
hand-made folder, and the page itself in headless Chromium."""

import base64
import io
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from panogenpp.captions.jsonl import dumps, make_record
from panogenpp.errors import PanogenError
from panogenpp.mp3d import Viewpoint, write_connectivity, write_r2r
from panogenpp.viewer import build_viewer, panorama_script, viewer_data, views_sheet

from conftest import SNAKEMAKE

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"  # Debian's; tests/run.sh installs it
SCAN = "scanA"
# A -> B is a step north (+y: heading 0), B -> C one east (+x: heading 90); D is not included
POSITIONS = {"A": (0, 0), "B": (0, 2), "C": (3, 2), "D": (5, 5)}
EDGES = {("A", "B"), ("B", "C"), ("C", "D")}
SETS = {"original": "original", "inpaint": "PanoGen++ inpainting"}


def _panorama(seed: int) -> np.ndarray:
    """An RGBA equirect 64 x 32: vertical stripes whose colours depend on `seed`; rows 0-3 not covered."""
    rgba = np.zeros((32, 64, 4), np.uint8)
    cols = np.arange(64)
    rgba[..., 0] = ((cols // 8) % 2 * 200 + seed * 20) % 256
    rgba[..., 1] = (cols * 4 * (seed + 1)) % 256
    rgba[..., 2] = 50 * seed
    rgba[..., 3] = 255
    rgba[:4, :, 3] = 0
    return rgba


def _views(value: int) -> list[np.ndarray]:
    """36 views of 8 x 6: view ix filled with (ix, value, 0), so a sheet shows where each went."""
    return [np.full((6, 8, 3), (ix, value, 0), np.uint8) for ix in range(36)]


@pytest.fixture
def folder(tmp_path):
    """A tiny work/data layout: one scan, viewpoints A, B, C (D not included), the original
    panoramas and views of A-C, the inpaint set at B only, captions of B, and R2R paths."""
    names = list(POSITIONS)
    vps = []
    for name in names:
        x, y = POSITIONS[name]
        pose = (1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, 1.5, 0, 0, 0, 1)
        flags = tuple((name, o) in EDGES or (o, name) in EDGES for o in names)
        vps.append(Viewpoint(name, pose, name != "D", flags, flags, 1.5))
    write_connectivity(tmp_path / "connectivity" / f"{SCAN}_connectivity.json", vps)
    for k, vp in enumerate("ABC"):
        for s, folder in (("original", tmp_path / "views" / SCAN),
                          ("inpaint", tmp_path / "generated" / "inpaint" / SCAN)):
            if s == "inpaint" and vp != "B":
                continue
            pano = tmp_path / "panoramas" / s / SCAN / f"{vp}.png"
            pano.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(_panorama(k + (3 if s == "inpaint" else 0)), "RGBA").save(pano)
            (folder / vp).mkdir(parents=True)
            for ix, view in enumerate(_views(10 * k + (5 if s == "inpaint" else 0))):
                Image.fromarray(view).save(folder / vp / f"{ix}.png")
    captions = tmp_path / "captions" / f"{SCAN}.jsonl"
    captions.parent.mkdir()
    captions.write_text("".join(dumps(make_record(SCAN, "B", ix, f"a room, view {ix}")) + "\n" for ix in range(36)))
    item = {"distance": 5.0, "heading": 0.0, "scan": SCAN, "instructions": ["Walk north, then turn right."]}
    write_r2r(tmp_path / "annotations" / "R2R_train.json",
              [{**item, "path_id": 7, "path": ["A", "B", "C"]}, {**item, "path_id": 8, "path": ["A"]},
               {**item, "scan": "otherScan", "path_id": 9, "path": ["A", "B"]}])
    return tmp_path


def _build(folder, sets=SETS, note=""):
    views = {"original": {SCAN: folder / "views" / SCAN}, "inpaint": {SCAN: folder / "generated" / "inpaint" / SCAN}}
    return build_viewer(folder / "viewer", note, sets, {SCAN: "train"}, folder / "panoramas", views, "png",
                        folder / "connectivity", {SCAN: folder / "captions" / f"{SCAN}.jsonl"},
                        [folder / "annotations" / "R2R_train.json"])


def test_viewer_data_neighbours_sets_captions_and_paths(folder):
    data = viewer_data(SETS, {SCAN: "train"}, folder / "panoramas", folder / "connectivity",
                       {SCAN: folder / "captions" / f"{SCAN}.jsonl"}, [folder / "annotations" / "R2R_train.json"])
    assert data["sets"] == [{"id": "original", "label": "original"}, {"id": "inpaint", "label": "PanoGen++ inpainting"}]
    vps = data["scans"][SCAN]["viewpoints"]
    assert list(vps) == ["A", "B", "C"]  # D: not included, no panorama
    assert vps["A"]["neighbours"] == [{"id": "B", "heading": 0.0}]
    assert vps["B"]["neighbours"] == [{"id": "A", "heading": 180.0}, {"id": "C", "heading": 90.0}]
    assert vps["C"]["neighbours"] == [{"id": "B", "heading": 270.0}]  # C-D is an edge, but D is not included
    assert [vps[v]["sets"] for v in "ABC"] == [["original"], ["original", "inpaint"], ["original"]]
    assert vps["B"]["captions"] == [f"a room, view {ix}" for ix in range(36)] and vps["A"]["captions"] is None
    # path 8 has no step, path 9 is another scan's
    assert data["scans"][SCAN]["paths"] == [{"split": "train", "path_id": 7, "path": ["A", "B", "C"],
                                              "instruction": "Walk north, then turn right."}]


def test_a_scan_without_generated_sets_shows_its_originals(folder):
    """A held-out scan has original panoramas only (sets are generated on the training scans): its
    viewpoints show the original alone, and its own paths stay."""
    import shutil

    other = "otherScan"
    conn = folder / "connectivity"
    shutil.copy(conn / f"{SCAN}_connectivity.json", conn / f"{other}_connectivity.json")
    shutil.copytree(folder / "panoramas" / "original" / SCAN, folder / "panoramas" / "original" / other)
    data = viewer_data(SETS, {SCAN: "train", other: "val_unseen"}, folder / "panoramas", folder / "connectivity",
                       {SCAN: folder / "captions" / f"{SCAN}.jsonl"}, [folder / "annotations" / "R2R_train.json"])
    vps = data["scans"][other]["viewpoints"]
    assert list(vps) == ["A", "B", "C"]
    assert all(v["sets"] == ["original"] and v["captions"] is None for v in vps.values())
    assert [p["path_id"] for p in data["scans"][other]["paths"]] == [9]
    assert data["scans"][SCAN]["viewpoints"]["B"]["sets"] == ["original", "inpaint"]


def test_views_sheet_puts_headings_across_and_the_upward_views_on_top():
    sheet = views_sheet(np.stack(_views(0)))
    assert sheet.shape == (18, 96, 3)
    for row, elevation_row in enumerate([2, 1, 0]):  # +30 degrees (ix 24-35) on top
        for k in range(12):
            assert (sheet[row * 6:(row + 1) * 6, k * 8:(k + 1) * 8, 0] == elevation_row * 12 + k).all()
    big = views_sheet(np.zeros((36, 480, 640, 3), np.uint8))
    assert big.shape == (3 * 120, 12 * 160, 3)  # real-size views become 160 x 120 thumbnails


def test_panorama_script_composites_the_uncovered_band_onto_grey(folder):
    script = panorama_script(folder / "panoramas" / "original" / SCAN / "B.png", "original/scanA/B")
    key, url = re.fullmatch(r'viewerPanorama\((".*?"), (".*")\);\n', script).groups()
    assert json.loads(key) == "original/scanA/B"
    jpeg = base64.b64decode(json.loads(url).removeprefix("data:image/jpeg;base64,"))
    rgb = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB")).astype(int)
    assert rgb.shape == (32, 64, 3)
    # alpha 0 (rows 0-3, whose RGB holds the stripes): grey, JPEG's error aside
    assert np.abs(rgb[:2].mean(axis=(0, 1)) - 128).max() < 4 and rgb[:2].std() < 4
    assert np.abs(rgb[8:, :, 1] - _panorama(1)[8:, :, 1].astype(int)).mean() < 12  # covered: its own colours


def test_build_viewer_writes_the_page_its_data_and_the_images(folder):
    data = _build(folder)
    out = folder / "viewer"
    assert {p.name for p in out.iterdir()} == {"index.html", "viewer.js", "data.js", "panoramas", "views"}
    page = json.loads(re.fullmatch(r"window\.VIEWER_DATA = (.*);\n", (out / "data.js").read_text(), re.S).group(1))
    assert page == data and page["note"] == ""
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*.js") if p.parent != out) == [
        "panoramas/inpaint/scanA/B.js", "panoramas/original/scanA/A.js", "panoramas/original/scanA/B.js",
        "panoramas/original/scanA/C.js"]
    sheet = np.asarray(Image.open(out / "views" / "inpaint" / SCAN / "B.jpg")).astype(int)
    assert sheet.shape == (18, 96, 3) and abs(sheet[..., 1].mean() - 15) < 3  # B's inpainted views: value 10 + 5
    shipped = (out / "index.html").read_text() + (out / "viewer.js").read_text()
    assert '<script src="data.js">' in shipped and not re.search(r"https?://", shipped)  # offline: nothing fetched


def test_build_viewer_with_no_generated_set_shows_the_originals_alone(folder):
    data = _build(folder, {"original": "original"}, note="no generated set built: the originals alone")
    assert data["note"] == "no generated set built: the originals alone"
    assert [data["scans"][SCAN]["viewpoints"][v]["sets"] for v in "ABC"] == [["original"]] * 3
    assert not (folder / "viewer" / "panoramas" / "inpaint").exists()


def test_a_viewpoint_off_the_navigation_graph_is_one_line(folder):
    Image.fromarray(_panorama(0), "RGBA").save(folder / "panoramas" / "original" / SCAN / "D.png")
    with pytest.raises(PanogenError, match=r"D.png: viewpoint D is not an included viewpoint of .*scanA_connectivity"
                                           r".json; stitch the scan again: snakemake --cores 2 -f "):
        _build(folder)
    assert not (folder / "viewer").exists()  # nothing half-written


def _chromium(url: str, tmp_path: Path, *mode: str) -> subprocess.CompletedProcess:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} not found: install Debian's chromium (tests/run.sh does)")
    # no network here: the background-networking flags keep Chromium from waiting on it
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                           "--disable-background-networking", "--disable-component-update", "--disable-sync",
                           "--disable-dev-shm-usage", f"--user-data-dir={tmp_path / 'chromium-profile'}",
                           "--window-size=1300,900", "--hide-scrollbars", "--virtual-time-budget=20000", *mode, url],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.workflow  # three Chromium starts: about 11 s on 2 busy cores
def test_the_viewer_in_chromium_shows_a_panorama_and_steps_to_a_neighbour(folder, tmp_path):
    """Opened from the file system in headless Chromium: no error, the first viewpoint's panorama
    drawn (not blank), a click on a neighbour shows that viewpoint (its id, another picture), and
    the R2R path's next step goes along it."""
    _build(folder)
    out = folder / "viewer"
    page = (out / "index.html").read_text()
    catch = ("<script>window.probeErrors = []; addEventListener('error', (e) => probeErrors.push(String(e.message || "
             "(e.target && e.target.src))), true); const probeConsole = console.error; console.error = (...a) => "
             "{ probeErrors.push(a.join(' ')); probeConsole(...a); };</script>")
    probe = (Path(__file__).parent / "viewer_probe.js").read_text()
    for name in ("viewer_still.html", "viewer_click.html"):
        (out / name).write_text(page.replace("<head>", "<head>" + catch, 1)
                                .replace("</body>", f"<script>{probe}</script></body>", 1))
    run = _chromium((out / "viewer_click.html").as_uri(), tmp_path, "--dump-dom")
    found = re.findall(r'<pre id="probe">(.*?)</pre>', run.stdout, re.S)
    assert found, f"no probe output (exit {run.returncode}): {run.stderr[-3000:]}"
    import html
    shown = json.loads(html.unescape(found[-1]))
    assert shown["done"] and shown["errors"] == [], shown
    before, after, path_start, path_next = shown["states"]
    assert [path_start["viewpoint"], path_next["viewpoint"], shown["step"]] == ["A", "B", "step 2 of 3"]
    assert before["viewpoint"] == "A" and before["neighbours"] == ["B"] and before["variance"] > 100, before
    assert after["viewpoint"] == "B" and after["neighbours"] == ["A", "C"] and after["variance"] > 100, after
    assert abs(after["mean"] - before["mean"]) > 5  # B's panorama, not A's
    # the screenshots: a panorama where the first canvas is, and another one after the click
    shots = []
    for name in ("viewer_still.html", "viewer_click.html"):
        shot = tmp_path / f"{name}.png"
        run = _chromium((out / name).as_uri(), tmp_path, f"--screenshot={shot}")
        assert shot.exists(), run.stderr[-3000:]
        left, top, width, height = (round(v) for v in before["rect"])
        shots.append(np.asarray(Image.open(shot).convert("RGB"))[top:top + height, left:left + width].astype(float))
    assert shots[0].shape == (260, 400, 3) and shots[0].var() > 100
    assert np.abs(shots[0] - shots[1]).mean() > 5


@pytest.mark.workflow
def test_the_viewer_rule_on_a_folder_with_no_generated_set_plans_the_originals_alone(tmp_path):
    """`snakemake -n viewer` on a fresh folder: the viewer job is planned with no generation job, and says why."""
    run = subprocess.run([*SNAKEMAKE, "-n", "viewer", "--config", f"data_dir={tmp_path}/data",
                          f"work_dir={tmp_path}/work", f"results_dir={tmp_path}/results"],
                         cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    text = run.stdout + run.stderr
    assert "viewer: the original panoramas and no generated set built" in text
    jobs = dict(re.findall(r"^(\w+)\s+(\d+)$", text, re.M))
    assert jobs.get("viewer") == "1" and "generate" not in jobs and "adapt" not in jobs, text[-3000:]
