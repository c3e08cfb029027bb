"""The Matterport3D-shaped dataset (tools.fullscale) and the real config's DAG on a small one:
job counts per rule of `snakemake -n` against counts worked out by hand."""
import hashlib
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
import yaml
from conftest import job_counts

from tools.fullscale import VIEWPOINTS, viewpoint_counts, write_dataset
from panogenpp.mp3d import load_connectivity, load_graph, load_r2r, split_scans

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"scans": (3, 1, 2), "viewpoints": 150, "paths": {"train": 20, "val_seen": 5, "val_unseen": 8, "test": 8}}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("fullscale")
    return write_dataset(out, 0, SMALL["scans"], SMALL["viewpoints"], SMALL["paths"])


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        h.update(str(p.relative_to(folder)).encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def test_full_scale_counts():
    counts = viewpoint_counts(0, 90, VIEWPOINTS)
    assert len(counts) == 90 and sum(counts) == 10_567 and min(counts) >= 4
    assert max(counts) > 3 * min(counts)  # spread, as Matterport3D's scans are


def test_small_dataset_is_a_valid_matterport3d_layout(small, tmp_path):
    data = small.parent / "data"
    splits = split_scans(data)
    assert sorted(splits.values()) == sorted(["train"] * 3 + ["val_unseen"] + ["test"] * 2)
    scans = (data / "connectivity" / "scans.txt").read_text().split()
    assert scans == list(splits) and all(len(s) == 11 for s in scans)
    total = 0
    for scan in scans:
        vps = load_connectivity(data / "connectivity" / f"{scan}_connectivity.json")
        total += len(vps)
        g = load_graph(data / "connectivity", scan)
        assert nx.is_connected(g.graph) and g.graph.number_of_nodes() == len(vps)
        for i, v in enumerate(vps):
            assert not v.unobstructed[i] and all(v.visible[j] for j, u in enumerate(v.unobstructed) if u)
        assert (data / "v1" / "scans" / scan / "matterport_skybox_images").is_dir()
    assert total == SMALL["viewpoints"]
    for split, n in SMALL["paths"].items():
        items = load_r2r(data / "annotations" / f"R2R_{split}.json", scans)
        assert len(items) == n
        home = "train" if split == "val_seen" else split
        for item in items:
            assert splits[item["scan"]] == home and 5 <= len(item["path"]) <= 7
            g = load_graph(data / "connectivity", item["scan"])
            assert all(g.graph.has_edge(a, b) for a, b in zip(item["path"], item["path"][1:]))
    again = write_dataset(tmp_path, 0, SMALL["scans"], SMALL["viewpoints"], SMALL["paths"])
    assert _digest(again.parent / "data") == _digest(data)
    assert sorted(p.name for p in (data / "annotations").iterdir()) == [
        *(f"R2R_{s}.json" for s in ("test", "train", "val_seen", "val_unseen")),
        *(f"R4R_{s}.json" for s in ("train", "val_seen", "val_unseen"))]
    for split in ("train", "val_seen", "val_unseen"):  # R4R: R2R paths joined, no viewpoint twice
        r4r = load_r2r(data / "annotations" / f"R4R_{split}.json", scans)
        assert len(r4r) >= (split == "train") and all(len(set(i["path"])) == len(i["path"]) >= 10 for i in r4r)
        for item in r4r:
            g = load_graph(data / "connectivity", item["scan"])
            assert all(g.graph.has_edge(a, b) for a, b in zip(item["path"], item["path"][1:]))


# configs/real.yaml: captions and generation of the train scans (3 here), three generated sets
@pytest.mark.workflow  # runs snakemake -n on the full-scale layout: the slow tier
@pytest.mark.parametrize("target, expected", [
    ("all_panoramas", {"views": 6, "panoramas": 6, "all_panoramas": 1}),
    ("all_captions", {"views": 3, "captions": 3, "captions_json": 1, "all_captions": 1}),
    ("all_generated", {"views": 3, "captions": 3, "adapt": 2, "generate": 3 * 3, "panoramas": 4 * 3,
                       "generation_figure": 1, "all_generated": 1}),
])
def test_real_config_dag_job_counts(small, target, expected):
    assert job_counts(target, "--configfile", str(small)) == expected


@pytest.mark.workflow  # runs snakemake -n on the full-scale layout: the slow tier
def test_real_config_one_generate_job_per_set(small, tmp_path):
    """generate.job_per: set: one job per set, whose outputs are the folders of all its scans."""
    cfg = yaml.safe_load(small.read_text())
    cfg["generate"]["job_per"] = "set"
    per_set = tmp_path / "config.yaml"
    per_set.write_text(yaml.safe_dump(cfg))
    counts = job_counts("all_generated", "--configfile", str(per_set))
    assert counts["generate"] == 3 and counts["panoramas"] == 4 * 3 and counts["captions"] == 3
    run = subprocess.run([sys.executable, "-m", "snakemake", "-n", "all_generated", "--configfile", str(per_set)],
                         cwd=ROOT, capture_output=True, text=True)
    outputs = [line.split(":", 1)[1].split(", ") for line in run.stdout.splitlines()
               if line.strip().startswith("output:") and "/generated/" in line]
    assert len(outputs) == 3 and all(len(o) == 3 for o in outputs)  # 3 train scans in each set's job
