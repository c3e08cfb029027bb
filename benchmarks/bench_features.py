"""Features of the embedded default's encoder (models/tiny-clip): a linear probe of room type, and
encoding speed and memory.

Probe: multinomial logistic regression (L2, full-batch L-BFGS, features standardised on the
training set) trained on the views of the train scans of data/world and tested on the views of
the val_unseen scans (other houses, other style families). L2 is 1e-3 throughout (the figures of
earlier sessions); for the encoder's features also the L2 chosen by cross-validation over the
train houses alone (`cv_l2`: 4 folds of whole scans, grid 1e-4 ... 1e-1), as CLIP's linear probes
choose it on a validation split, never on the test views. The label of a view is the room it
shows (`panogenpp.captions.world.view_room` of the world's per-view metadata). Compared side by
side with: the majority class; random vectors of the same dimension; the same CLIP architecture
with random weights; `panogenpp.quality.thumbnail_features` (8x6 RGB thumbnails); the encoder's
zero-shot room logits (no training at all); and what the objects alone tell: the true presence
of each object class in the view (a ceiling for an encoder that sees only objects; with
world.room_finishes the walls and floors tell the room too, so a good encoder can pass it); and
what a colour-blind view shows: the fractions of the view in each wall and floor finish of the
room it shows (wall_accent counted as wall: dining rooms differ from living rooms by the accent's
colour only) and in each object class, the probe's rough ceiling for an encoder trained to ignore
colour (the same with the accent kept apart beside it), and each half of those contents beside the
encoder's features (what the features miss). For a centre-cropping processor also two
read-outs of the whole 4:3 view by the same weights: the mean embedding of its left, centre and
right crops, and the view squashed to the square input. The same probe per viewpoint: the mean of its 36 view
rows, labelled with the room the viewpoint is in; and the per-view probe's class probabilities averaged
over the viewpoint's 36 views (a soft vote).

The probe's training set can come from a larger draw of the same world (`--probe-world`,
`--probe-views`: config.yaml with more train houses, e.g. `world.houses.train: 40`; houses are
drawn from (seed, split, index), so its first 8 train houses and its val_unseen houses are the
default world's): with 8 train houses some rooms have a handful of training viewpoints (3 dining
rooms), which limits the probe rather than the features. The test set stays the default world's
val_unseen views.

Speed: views encoded per second (batch 64, the features section's settings) against the
thumbnail baseline; peak memory as the process's peak RSS (resource.getrusage) after the model
load and after encoding, above the RSS before the model was loaded.

Run: OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_features.py
     [--encoder models/tiny-clip --world data/world --views work/views]
     [--probe-world DIR --probe-views DIR]   (a larger world, e.g. made by
     snakemake --cores 2 world all_views --configfile config.yaml OVERLAY.yaml, where the overlay
     sets data_dir, work_dir, results_dir and world.houses.train)
(figures go to benchmarks/RESULTS.md by hand)
"""
import argparse
import json
import platform
import resource
import time
from pathlib import Path

import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root: tools/

import numpy as np
import torch

from panogenpp.captions.world import view_room
from panogenpp.features.encoders import ClipEncoder, image_embeds
from panogenpp.features.extract import read_panorama, viewpoint_folders
from panogenpp.quality import fit_probe as quality_fit_probe, thumbnail_features
from panogenpp.world.layout import CLASSES, ROOM_TYPES, STRUCTURE
from panogenpp.world.styles import ROOM_FINISHES

FINISHES = sorted({m for pair in ROOM_FINISHES.values() for m in pair})
OBJECTS = [c for c in CLASSES if c not in STRUCTURE]


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def contents(view: dict, accent: bool) -> list[float]:
    """The fractions of a view in each finish (walls, floors) of the room it shows and in each object
    class; without accent, wall_accent counts as wall (colour-blind)."""
    frac = view["objects"]
    wall, floor = ROOM_FINISHES[view_room(view)]
    row = dict.fromkeys(FINISHES, 0.0)
    row["wall" if wall == "wall_accent" and not accent else wall] += frac.get("wall", 0.0)
    row[floor] += frac.get("floor", 0.0)
    return list(row.values()) + [frac.get(c, 0.0) for c in OBJECTS]


def load_split(world: Path, views: Path, scans: list[str]):
    """All 36 views of every viewpoint; per view: the room it shows, the object classes in it and
    its contents (colour-blind, with the accent apart; world metadata); per viewpoint: the room the
    viewpoint is in; and each view's scan."""
    images, labels, present, pano_rooms, blind, seen, scan_of = [], [], [], [], [], [], []
    for scan in scans:
        meta = json.loads((world / "v1" / "scans" / scan / "world_metadata.json").read_text())["views"]
        for vp in viewpoint_folders(views / scan):
            images.extend(read_panorama(views / scan, vp, "png", 128, 96, "rerun the views rule"))
            labels.extend(ROOM_TYPES.index(view_room(v)) for v in meta[vp])
            present.extend([v["objects"].get(c, 0) > 0.002 for c in CLASSES] for v in meta[vp])
            blind.extend(contents(v, False) for v in meta[vp])
            seen.extend(contents(v, True) for v in meta[vp])
            pano_rooms.append(ROOM_TYPES.index(meta[vp][0]["room"]))
            scan_of.extend([scan] * len(meta[vp]))
    return (np.stack(images), np.array(labels), np.array(present, float), np.array(pano_rooms),
            (np.array(blind), np.array(seen)), np.array(scan_of))


def whole_view_readouts(enc: ClipEncoder, images: np.ndarray) -> dict:
    """Embeddings of the whole view by a centre-cropping encoder: the mean over its left, centre and
    right crops (`crops: 3`), and the view squashed to the square input (bicubic, as the processor resizes)."""
    proc = enc.processor
    s = proc.crop_size["height"]
    squashed = []
    with torch.no_grad():
        for i in range(0, len(images), 256):
            sq = proc(images=list(images[i:i + 256]), size={"height": s, "width": s}, do_center_crop=False,
                      return_tensors="pt")["pixel_values"].float()
            squashed.append(image_embeds(enc.model, sq).numpy())
    return {"mean of 3 crops": ClipEncoder(enc.name, crops=3).embed_images(images),
            "squashed": np.concatenate(squashed)}


def panorama_mean(f: np.ndarray) -> np.ndarray:
    """One vector per viewpoint: the mean of its 36 view rows."""
    return f.reshape(-1, 36, f.shape[1]).mean(1)


def fit_probe(xtr, ytr, l2=1e-3, steps=200):
    """The library's room probe (`panogenpp.quality.fit_probe`) over the world's room types."""
    return quality_fit_probe(xtr, ytr, len(ROOM_TYPES), l2, steps)


def probe(xtr, ytr, xte, yte, l2=1e-3, steps=200) -> float:
    """Test accuracy of an L2-regularised softmax regression fitted on (xtr, ytr)."""
    return float((fit_probe(xtr, ytr, l2, steps)(xte).argmax(1) == yte).mean())


L2_GRID = (1e-4, 1e-3, 1e-2, 1e-1)


def cv_l2(xtr, ytr, groups, folds=4) -> float:
    """The probe's L2 chosen on the training houses alone: folds of whole scans (a house is never on
    both sides), the grid value with the best mean held-out accuracy (ties: the stronger L2)."""
    scans = np.unique(groups)
    parts = [scans[i::folds] for i in range(folds)]
    acc = {l2: np.mean([probe(xtr[~np.isin(groups, p)], ytr[~np.isin(groups, p)], xtr[np.isin(groups, p)],
                              ytr[np.isin(groups, p)], l2) for p in parts]) for l2 in L2_GRID}
    return max(L2_GRID, key=lambda l2: (round(acc[l2], 6), l2))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--encoder", default="models/tiny-clip")
    ap.add_argument("--world", default="data/world")
    ap.add_argument("--views", default="work/views")
    ap.add_argument("--probe-world", help="train the probes on this world's train split (default: --world)")
    ap.add_argument("--probe-views", help="its views folder (with --probe-world)")
    args = ap.parse_args()
    if bool(args.probe_world) != bool(args.probe_views):
        ap.error("--probe-world and --probe-views go together")
    torch.set_num_threads(1)
    world, views = Path(args.world), Path(args.views)
    pworld, pviews = Path(args.probe_world or world), Path(args.probe_views or views)
    splits = json.loads((world / "annotations" / "splits.json").read_text())
    ptrain = json.loads((pworld / "annotations" / "splits.json").read_text())["train"]
    assert not set(ptrain) & set(splits["val_unseen"]), "the probe's training houses include val_unseen ones"
    xtr, ytr, otr, ptr, ctr, gtr = load_split(pworld, pviews, ptrain)
    xte, yte, ote, pte, cte, _ = load_split(world, views, splits["val_unseen"])
    print(f"machine: {platform.processor() or platform.machine()}, torch threads 1, {platform.python_version()}")
    print(f"views: train {len(xtr)} ({len(ptrain)} scans of {pworld}), val_unseen {len(xte)} "
          f"({len(splits['val_unseen'])} scans); classes {np.bincount(yte, minlength=9).tolist()} (val_unseen), "
          f"{np.bincount(ytr, minlength=9).tolist()} (train; {', '.join(ROOM_TYPES)})")

    rss0 = rss_mb()
    enc = ClipEncoder(args.encoder, logits="zero_shot", batch_size=64)
    rss_load = rss_mb()
    t = time.perf_counter()
    ftr = enc.encode(xtr)
    fte = enc.encode(xte)
    dt = time.perf_counter() - t
    rss_enc = rss_mb()
    n = len(xtr) + len(xte)
    t = time.perf_counter()
    ttr, tte = thumbnail_features(xtr), thumbnail_features(xte)
    dt_thumb = time.perf_counter() - t
    d = enc.feature_dim
    print(f"encoder {args.encoder}: feature_dim {d}, logits_dim {enc.logits_dim}, "
          f"{sum(p.numel() for p in enc.model.parameters())} params")
    print(f"speed: {n / dt:.0f} views/s (batch 64, 1 thread; {dt:.1f} s for {n}); thumbnail baseline "
          f"{n / dt_thumb:.0f} views/s; ratio encoder/thumbnail {dt_thumb / dt:.3f}")
    print(f"peak RSS: {rss0:.0f} MB before the model, {rss_load:.0f} MB after loading (+{rss_load - rss0:.0f}), "
          f"{rss_enc:.0f} MB after encoding {n} views (+{rss_enc - rss0:.0f}, images held in RAM)")

    results = {"majority class": float((yte == np.bincount(ytr).argmax()).mean())}
    r = np.random.default_rng(0)
    results[f"random vectors ({d}-d)"] = probe(r.normal(size=(len(xtr), d)), ytr, r.normal(size=(len(xte), d)), yte)
    rand_dir = Path("work/bench_features/random_clip")
    if not (rand_dir / "model.safetensors").is_file():  # same architecture, random weights
        from transformers import CLIPModel

        torch.manual_seed(0)
        m = CLIPModel(enc.model.config)
        from tools.pretrain_clip import save_folder

        save_folder(rand_dir, m, enc.processor, enc._tokenizer())
    rnd = ClipEncoder(str(rand_dir), batch_size=64)
    results[f"random-weight CLIP ({d}-d)"] = probe(rnd.encode(xtr), ytr, rnd.encode(xte), yte)
    results[f"thumbnails ({ttr.shape[1]}-d)"] = probe(ttr, ytr, tte, yte)
    results[f"tiny-clip features ({d}-d)"] = probe(ftr[:, :d], ytr, fte[:, :d], yte)
    l2 = cv_l2(ftr[:, :d], ytr, gtr)
    results[f"tiny-clip features, L2 {l2:g} chosen on the train houses"] = probe(ftr[:, :d], ytr, fte[:, :d], yte, l2)
    results[f"tiny-clip features + logits ({enc.dim}-d)"] = probe(ftr, ytr, fte, yte)
    # zero-shot: the room columns of the logits (region_classes starts with the room types)
    assert enc.classes[:len(ROOM_TYPES)] == list(ROOM_TYPES)
    results["tiny-clip zero-shot (no training)"] = float((fte[:, d:d + len(ROOM_TYPES)].argmax(1) == yte).mean())
    results["objects: true presence (35 classes)"] = probe(otr, ytr, ote, yte)
    results["contents: finishes + objects, colour-blind"] = probe(ctr[0], ytr, cte[0], yte)
    results["contents: the same, accent apart"] = probe(ctr[1], ytr, cte[1], yte)
    nf = len(FINISHES)  # what the features miss: each half of the contents beside them
    results["tiny-clip features + true finish fractions"] = probe(np.c_[ftr[:, :d], ctr[0][:, :nf]], ytr,
                                                                 np.c_[fte[:, :d], cte[0][:, :nf]], yte)
    results["tiny-clip features + true object fractions"] = probe(np.c_[ftr[:, :d], ctr[0][:, nf:]], ytr,
                                                                 np.c_[fte[:, :d], cte[0][:, nf:]], yte)
    if enc.processor.do_center_crop:
        wtr, wte = whole_view_readouts(enc, xtr), whole_view_readouts(enc, xte)
        for k in wtr:
            results[f"tiny-clip, whole view: {k}"] = probe(wtr[k], ytr, wte[k], yte)
        l2 = cv_l2(wtr["mean of 3 crops"], ytr, gtr)
        results[f"tiny-clip, whole view: mean of 3 crops, L2 {l2:g} chosen on the train houses"] = probe(
            wtr["mean of 3 crops"], ytr, wte["mean of 3 crops"], yte, l2)
    print("room-type accuracy on val_unseen views (label: the room the view shows):")
    for k, v in results.items():
        print(f"  {k:45s} {100 * v:5.1f}%")
    row = np.tile(np.repeat([0, 1, 2], 12), len(xte) // 36)
    rtr = np.tile(np.repeat([0, 1, 2], 12), len(xtr) // 36)
    per_row = [probe(ftr[rtr == r, :d], ytr[rtr == r], fte[row == r, :d], yte[row == r]) for r in range(3)]
    print("  tiny-clip, one probe per elevation (down / horizon / up): "
          + " / ".join(f"{100 * a:.1f}%" for a in per_row))
    pano = {"majority class": float((pte == np.bincount(ptr).argmax()).mean()),
            f"random vectors ({d}-d)": probe(r.normal(size=(len(ptr), d)), ptr, r.normal(size=(len(pte), d)), pte),
            f"thumbnails ({ttr.shape[1]}-d)": probe(panorama_mean(ttr), ptr, panorama_mean(tte), pte),
            f"tiny-clip features ({d}-d)": probe(panorama_mean(ftr[:, :d]), ptr, panorama_mean(fte[:, :d]), pte),
            "objects: true presence (35 classes)": probe(panorama_mean(otr), ptr, panorama_mean(ote), pte),
            # the per-view probe (5,688 training rows, not 158), its probabilities averaged over the 36 views
            "tiny-clip, per-view probe, mean of 36 views' probabilities": float(
                (panorama_mean(fit_probe(ftr[:, :d], ytr)(fte[:, :d])).argmax(1) == pte).mean()),
            "objects, per-view probe, mean of 36 views' probabilities": float(
                (panorama_mean(fit_probe(otr, ytr)(ote)).argmax(1) == pte).mean())}
    print(f"room-type accuracy on val_unseen viewpoints ({len(pte)}; mean of the 36 view rows; label: the "
          "viewpoint's room):")
    for k, v in pano.items():
        print(f"  {k:45s} {100 * v:5.1f}%")


if __name__ == "__main__":
    main()
