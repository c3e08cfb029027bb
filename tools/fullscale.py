"""A Matterport3D-shaped dataset without images, to build the workflow's full-scale DAG.

`python -m tools.fullscale OUT_DIR` writes, under OUT_DIR/data, what a real run reads before
any job starts: connectivity/{scan}_connectivity.json for 90 scans and 10,567 viewpoints (the
Matterport3D simulator's counts), scans.txt, R2R_{train,val_seen,val_unseen,test}.json over 61
train / 11 val_unseen / 18 test scans with R2R's path counts, R4R_{train,val_seen,val_unseen}.json
joined from them, and an empty
v1/scans/{scan}/matterport_skybox_images/ per scan (the views rule's input). OUT_DIR/config.yaml
is configs/real.yaml (resolved onto config.yaml) pointed at it, so
`snakemake -n --configfile OUT_DIR/config.yaml TARGET`
plans the whole real run. `--scans 61,11,18` and `--viewpoints` give smaller shaped datasets.

Viewpoints lie on a jittered 1.5-2.5 m grid per floor; edges join neighbours closer than 2.6 m
(some dropped, as walls do), and every scan's graph is connected. Seeded: same arguments, same bytes.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import networkx as nx
import numpy as np

from panogenpp.config import dump_config, load_config
from panogenpp.errors import PanogenError, exit_on_error
from panogenpp.io import write_text
from panogenpp.mp3d import Viewpoint, write_connectivity, write_r2r, write_scans
from panogenpp.seeding import rng

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("train", "val_unseen", "test")
SCANS = (61, 11, 18)          # R2R's train / val_unseen / test environments
VIEWPOINTS = 10_567           # Matterport3D simulator's viewpoints over the 90 scans
PATHS = {"train": 4675, "val_seen": 340, "val_unseen": 783, "test": 1391}  # R2R's path counts
ALPHABET = np.array(list("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"))


def _scan_ids(seed: int, n: int) -> list[str]:
    r = rng(seed, "fullscale", "scans")
    ids: list[str] = []
    while len(ids) < n:  # 11 characters, as Matterport3D's ids
        s = "".join(r.choice(ALPHABET, 11))
        if s not in ids:
            ids.append(s)
    return ids


def viewpoint_counts(seed: int, n_scans: int, total: int) -> list[int]:
    """Viewpoints per scan: spread like Matterport3D's (tens to a few hundred), summing to `total`."""
    w = rng(seed, "fullscale", "counts").lognormal(0.0, 0.6, n_scans)
    counts = np.maximum(4, np.floor(w / w.sum() * total)).astype(int)
    order = np.argsort(-w)
    k = 0
    while counts.sum() != total:  # exact total: add to / take from the largest scans in turn
        i = order[k % n_scans]
        step = 1 if counts.sum() < total else -1
        if counts[i] + step >= 4:
            counts[i] += step
        k += 1
    return [int(c) for c in counts]


def scan_graph(seed: int, scan: str, n: int) -> tuple[list[Viewpoint], nx.Graph]:
    """n viewpoints of one scan with a connected navigation graph."""
    r = rng(seed, "fullscale", scan)
    floors = 1 if n < 60 else 2
    per_floor = [n // floors + (f < n % floors) for f in range(floors)]
    pos = []
    for f, m in enumerate(per_floor):
        cols = int(np.ceil(np.sqrt(m * 1.5)))
        cells = r.permutation(cols * int(np.ceil(m / cols)))[:m]
        xy = np.stack([cells % cols, cells // cols], 1) * 2.0 + r.uniform(-0.5, 0.5, (m, 2))
        pos.append(np.column_stack([xy, np.full(m, 1.5 + 3.0 * f)]))
    pos = np.concatenate(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    g = nx.Graph()
    g.add_nodes_from(range(n))
    close = np.argwhere(np.triu((d < 2.6) & (np.abs(pos[:, None, 2] - pos[None, :, 2]) < 0.1), 1))
    keep = r.random(len(close)) > 0.2
    g.add_edges_from(map(tuple, close[keep]))
    comps = [sorted(c) for c in nx.connected_components(g)]
    for a, b in zip(comps, comps[1:]):  # join the pieces (stairs between floors among them)
        i, j = min(((i, j) for i in a for j in b), key=lambda ij: d[ij])
        g.add_edge(i, j)
    ids = ["".join(r.choice(list("0123456789abcdef"), 32)) for _ in range(n)]
    yaw = r.uniform(-np.pi, np.pi, n)
    vps = []
    for i in range(n):
        c, s = np.cos(yaw[i]), np.sin(yaw[i])
        pose = (c, -s, 0.0, pos[i, 0], s, c, 0.0, pos[i, 1], 0.0, 0.0, 1.0, pos[i, 2], 0.0, 0.0, 0.0, 1.0)
        nb = set(g[i])
        vps.append(Viewpoint(ids[i], tuple(float(x) for x in pose), True,
                             tuple(bool(j in nb or (j != i and d[i, j] < 5.0)) for j in range(n)),
                             tuple(j in nb for j in range(n)), 1.5))
    return vps, g


def _paths(seed: int, split: str, scans: list[str], graphs: dict, count: int, start_id: int) -> list[dict]:
    r = rng(seed, "fullscale", "r2r", split)
    items, misses = [], 0
    while len(items) < count:
        scan = scans[int(r.integers(len(scans)))]
        ids, g = graphs[scan]
        a = int(r.integers(len(ids)))
        reach = nx.single_source_shortest_path(g, a, cutoff=6)
        far = sorted(v for v, p in reach.items() if len(p) >= 5)  # R2R's paths: 5-7 viewpoints
        if not far:
            misses += 1
            if misses > 100 * count:
                raise PanogenError(f"{split}: the scans are too small for 5-viewpoint paths; give more --viewpoints")
            continue
        path = [ids[v] for v in reach[far[int(r.integers(len(far)))]]]
        items.append({"distance": 2.0 * (len(path) - 1), "scan": scan, "path_id": start_id + len(items),
                      "path": path, "heading": float(r.uniform(0, 2 * np.pi)),
                      "instructions": [f"Walk {len(path) - 1} steps ahead and stop by the door."] * 3})
    return items


def _joined(items: list[dict], graphs: dict) -> list[dict]:
    """R4R-style paths: each R2R path, then on along the shortest path to the start of the next
    path of the same scan, then that path (one per R2R path; the real R4R has more)."""
    by_scan: dict[str, list[dict]] = {}
    for item in items:
        by_scan.setdefault(item["scan"], []).append(item)
    out = []
    for scan, group in by_scan.items():
        ids, g = graphs[scan]
        index = {v: i for i, v in enumerate(ids)}
        for a, b in zip(group, group[1:] + group[:1]):
            if a is b:
                continue
            link = nx.shortest_path(g, index[a["path"][-1]], index[b["path"][0]])
            path = a["path"] + [ids[v] for v in link[1:-1]] + b["path"]
            if len(set(path)) == len(path):  # R4R paths do not revisit a viewpoint
                out.append({**a, "path_id": len(out), "path": path, "distance": 2.0 * (len(path) - 1),
                            "instructions": a["instructions"]})
    return out


def write_dataset(out: str | Path, seed: int = 0, scans: tuple[int, int, int] = SCANS,
                  viewpoints: int = VIEWPOINTS, paths: dict | None = None) -> Path:
    """Write the dataset under out/data and out/config.yaml (configs/real.yaml on it); returns the config."""
    out = Path(out)
    data = out / "data"
    ids = _scan_ids(seed, sum(scans))
    split_of = {s: split for split, chunk in zip(SPLITS, np.split(ids, np.cumsum(scans)[:-1]))
                for s in chunk}
    graphs = {}
    for scan, n in zip(ids, viewpoint_counts(seed, len(ids), viewpoints)):
        vps, g = scan_graph(seed, scan, n)
        write_connectivity(data / "connectivity" / f"{scan}_connectivity.json", vps)
        (data / "v1" / "scans" / scan / "matterport_skybox_images").mkdir(parents=True, exist_ok=True)
        graphs[scan] = ([v.image_id for v in vps], g)
    write_scans(data / "connectivity" / "scans.txt", ids)
    start = 0
    for split, count in {**PATHS, **(paths or {})}.items():
        pool = [s for s in ids if split_of[s] == ("train" if split == "val_seen" else split)]
        items = _paths(seed, split, pool, graphs, count, start)
        write_r2r(data / "annotations" / f"R2R_{split}.json", items)
        if split != "test":
            write_r2r(data / "annotations" / f"R4R_{split}.json", _joined(items, graphs))
        start += count
    cfg = load_config(ROOT / "configs" / "real.yaml")
    cfg.update(data_dir=str(data), results_dir=str(out / "results"), work_dir=str(out / "work"))
    write_text(out / "config.yaml", dump_config(cfg))
    return out / "config.yaml"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tools.fullscale", description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="folder for data/ and config.yaml")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scans", default=",".join(map(str, SCANS)), help="train,val_unseen,test scan counts")
    ap.add_argument("--viewpoints", type=int, default=VIEWPOINTS, help="viewpoints over all scans")
    a = ap.parse_args(argv)
    counts = tuple(int(x) for x in a.scans.split(",") if x.strip().isdigit())
    if len(counts) != 3 or min(counts) < 1 or a.viewpoints < 4 * sum(counts):
        raise PanogenError(f"--scans {a.scans} --viewpoints {a.viewpoints}: give three positive scan counts "
                           "(train,val_unseen,test) and at least 4 viewpoints per scan")
    print(write_dataset(a.out, a.seed, counts, a.viewpoints))


if __name__ == "__main__":
    exit_on_error(main)
