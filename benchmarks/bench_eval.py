"""Evaluation throughput: episodes scored per second (all metrics of panogenpp.eval) for oracle and
random-walk predictions on synthetic random geometric scans of Matterport3D size.

Run: OMP_NUM_THREADS=1 python benchmarks/bench_eval.py [--scans 5 --nodes 150 --episodes 600]
(figures go to benchmarks/RESULTS.md by hand)
"""
import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from panogenpp import eval as ev
from panogenpp.mp3d import Viewpoint, expand_episodes, load_graph, write_connectivity


def make_scan(rng, n_nodes, size=30.0, radius=3.2):
    """Viewpoints uniform in a size x size floor, edges between those closer than `radius`
    (Matterport3D scans: ~100-300 viewpoints, edges ~2-3 m)."""
    pos = np.c_[rng.uniform(0, size, (n_nodes, 2)), np.zeros(n_nodes)]
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    adj = (dist < radius) & ~np.eye(n_nodes, dtype=bool)
    ids = [f"{k:032x}" for k in rng.integers(0, 2**62, n_nodes)]
    return [Viewpoint(image_id=ids[i], pose=(1.0, 0.0, 0.0, float(pos[i, 0]), 0.0, 1.0, 0.0, float(pos[i, 1]),
                                             0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
                      included=True, visible=tuple(map(bool, adj[i])), unobstructed=tuple(map(bool, adj[i])),
                      height=1.5) for i in range(n_nodes)]


def make_items(rng, graph, n_paths, scan, first_id):
    """R2R-like items: shortest paths of 4-7 edges between random viewpoints of the largest component."""
    import networkx as nx

    nodes = sorted(max(nx.connected_components(graph.graph), key=len))
    items = []
    while len(items) < n_paths:
        s, t = rng.choice(len(nodes), 2, replace=False)
        path = graph.path(nodes[s], nodes[t])
        if 4 <= len(path) - 1 <= 7:
            items.append({"distance": graph.path_length(path), "scan": scan, "path_id": first_id + len(items),
                          "path": path, "heading": float(rng.uniform(0, 2 * np.pi)), "instructions": ["i", "j", "k"]})
    return items


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scans", type=int, default=5)
    ap.add_argument("--nodes", type=int, default=150)
    ap.add_argument("--paths", type=int, default=200, help="paths per scan (3 instructions each)")
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        conn = Path(tmp)
        items = []
        t = time.perf_counter()
        for k in range(args.scans):
            scan = f"bench{k}"
            write_connectivity(conn / f"{scan}_connectivity.json", make_scan(rng, args.nodes))
            items += make_items(rng, load_graph(conn, scan), args.paths, scan, len(items))
        episodes = expand_episodes(items)
        setup = time.perf_counter() - t
        n_edges = sum(load_graph(conn, f"bench{k}").graph.number_of_edges() for k in range(args.scans))
        print(f"{args.scans} scans x {args.nodes} viewpoints ({n_edges} edges), {len(episodes)} episodes; "
              f"setup incl. all-pairs shortest paths {setup:.2f} s")
        for agent in ("oracle", "random"):
            preds = ev.agent_predictions(episodes, conn, agent, seed=1)
            best = []
            for _ in range(3):
                t = time.perf_counter()
                rows = ev.score_predictions(preds, episodes, conn)
                best.append(time.perf_counter() - t)
            s = ev.aggregate(rows)
            print(f"{agent:>6}: {len(episodes) / min(best):8.0f} episodes/s "
                  f"({min(best) * 1e3 / len(episodes):.3f} ms each; SR {s['SR']:.1f}, SPL {s['SPL']:.1f}, "
                  f"nDTW {s['nDTW']:.1f}, mean steps {s['steps']:.1f})")
        # End to end through the CLI path (file reading, validation, scoring, table).
        ann = conn / "R2R_bench.json"
        from panogenpp.mp3d import write_r2r

        write_r2r(ann, items)
        ev.write_submission(conn / "preds.json", ev.agent_predictions(episodes, conn, "random", seed=1))
        t = time.perf_counter()
        ev.evaluate_files(conn / "preds.json", [ann], conn)
        s = time.perf_counter() - t
        print(f"evaluate_files (load + validate + score), random walk: {len(episodes) / s:.0f} episodes/s")


if __name__ == "__main__":
    sys.exit(main())
