"""Do the adapters move what is drawn toward the training views? Base against adapted FID.

For N sampled training viewpoints, each generated set of the run that uses the adapters (the
inpainting and outpainting settings) is generated twice here from the same noise, with and
without the run's LoRA adapters (everything else the set's own settings), and Table 6's
`fid_table` compares them with the training houses' views: FID of each, and the paired-bootstrap
interval of their difference over the panoramas, plus how far apart the two views drawn from the
same noise are (the mean feature distance, beside that of a view to the original view there). A
difference below 0 whose interval leaves out 0: the adapted models draw closer to the training
views than the base models do.

Needs the run's views, captions and adapters: snakemake --cores 2 all_adapters [--configfile OVERLAY].

Run in the run's folder (its paths are the config's, relative to it):
python benchmarks/bench_adapter_fid.py [--config configs/study.yaml] [--panoramas 48] --out DIR
"""
import argparse
import platform
import sys
import time
from pathlib import Path

import pandas as pd
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from panogenpp.captions import read_captions, view_captions  # noqa: E402
from panogenpp.config import add_config_argument, load_config  # noqa: E402
from panogenpp.experiments import generated_sets, set_settings  # noqa: E402
from panogenpp.features.extract import encoder_from_config  # noqa: E402
from panogenpp.generation import EnvironmentGenerator, generate_scan  # noqa: E402
from panogenpp.mp3d import load_connectivity  # noqa: E402
from panogenpp.quality import fid_table  # noqa: E402
from panogenpp.seeding import rng  # noqa: E402
from panogenpp.world import plan, scan_paths  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    add_config_argument(ap)
    ap.add_argument("--panoramas", type=int, default=48)
    ap.add_argument("--out", required=True, help="folder for the generated views and the tables")
    args = ap.parse_args()
    cfg = load_config(*args.config)
    torch.set_num_threads(cfg["diffusion"]["threads"])
    work, data, out = Path(cfg["work_dir"]), Path(cfg["data_dir"]), Path(args.out)
    scans = [e["scan"] for e in plan(cfg["seed"], cfg["world"]) if e["split"] in cfg["generate"]["splits"]]
    pool = [(s, v.image_id) for s in scans for v in load_connectivity(scan_paths(data, s)["connectivity"])
            if v.included]
    pick = sorted(pool[i] for i in rng(cfg["seed"], "bench", "adapter_fid").choice(len(pool), args.panoramas,
                                                                                       replace=False))
    adapters = {k: str(work / "adapters" / k) for k in ("text2img", "inpaint")}
    t0 = time.perf_counter()
    folders, labels = {}, {}
    sets = generated_sets(cfg)
    for name in cfg["generate"]["sets"]:
        spec = sets[name]
        if not spec.adapters:
            continue
        gcfg, dcfg = set_settings(cfg, spec)
        for adapted in (False, True):
            gen_name = f"{name}-{'adapted' if adapted else 'base'}"
            gen = EnvironmentGenerator(gen_name, spec.setting, dcfg, adapters if adapted else None, gcfg,
                                       cfg["views"], cfg["seed"])
            folders[gen_name], labels[gen_name] = {}, f"{spec.label}, {'adapted' if adapted else 'base models'}"
            for scan in scans:
                vps = [v for s, v in pick if s == scan]
                if not vps:
                    continue
                captions = {(r["viewpoint"], r["view"]): r["caption"]
                            for r in read_captions(work / "captions" / f"{scan}.jsonl")}
                folders[gen_name][scan] = out / gen_name / scan
                generate_scan(gen, scan, vps, captions, work / "views", cfg["views"]["format"],
                              folders[gen_name][scan], progress=False)
    generated_s = time.perf_counter() - t0
    used = sorted({s for s, _ in pick})
    # the real side: every view of those training houses, as Table 6's
    real = {s: str(work / "views" / s) for s in used}
    captions = {(it.scan, it.viewpoint, it.view): c
                for it, c in view_captions(work / "views", [work / "captions" / f"{s}.jsonl" for s in used])}
    for pair in [list(folders)[i:i + 2] for i in range(0, len(folders), 2)]:  # base, adapted of one set
        sub = {n: folders[n] for n in pair}
        stem = pair[0].rsplit("-", 1)[0]
        fid_table(real, sub, captions, encoder_from_config(cfg["features"]), cfg["quality"], cfg["views"],
                  cfg["seed"], out / f"{stem}_fid.csv", cfg["features"]["device"], labels, out / f"{stem}_diff.csv")
    print(f"machine: {platform.machine()}, {torch.get_num_threads()} torch thread(s); {len(pick)} panoramas "
          f"of {len(used)} training houses, generated in {generated_s:.0f} s")
    for f in sorted(out.glob("*_diff.csv")):
        d = pd.read_csv(f).iloc[0]
        t = pd.read_csv(f.with_name(f.name.replace("_diff", "_fid"))).set_index("set")
        print(f"{d['method']} - {d['reference']}: FID {t.loc[d['set'], 'FID']:.1f}"
              f" - {t.loc[d['reference_set'], 'FID']:.1f}"
              f" = {d['difference']:+.1f} [{d['low']:+.1f}, {d['high']:+.1f}] over {d['panoramas']} panoramas"
              f"; same-noise view distance {d['view_distance']:.3f}"
              f" (to the original view: {d['real_view_distance']:.3f})")


if __name__ == "__main__":
    main()
