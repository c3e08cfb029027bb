"""Quality of generated environments (Table 6): FID, KID, CLIP-score and a seam score.

- FID: the Fréchet distance of the feature means and covariances of generated and real views.
- KID (Bińkowski et al., 2018): the unbiased MMD^2 with the cubic polynomial kernel
  k(x, y) = (x.y / d + 1)^3, averaged over random subsets (mean and std reported).
- CLIP-score: 100 * max(cos(image embedding, caption embedding), 0) per generated view, averaged
  (the x100 convention of torchmetrics' CLIPScore), with the workflow's own CLIP encoder.
- Seam score: see `seam_score`.
- Room accuracy: whether a view still shows its room (`room_probe`): a linear room-type probe on the
  encoder's embeddings, trained on original views only and cross-fitted by house, read on each set's
  views beside the original views at the same positions.

Features for FID/KID come from a named extractor: Inception-v3 pool3 (2048-d, pytorch-fid's
network and weights file, loaded offline from `quality.inception_weights`) when configured, else
the workflow's image encoder (its projected CLIP embeddings). Every table names the extractor,
as numbers from different extractors are not comparable.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import linalg

from .errors import PanogenError, rebuild_command
from .seeding import rng as make_rng

INCEPTION_FILE = "pt_inception-2015-12-05-6726825d.pth"  # the name pytorch-fid downloads to


def _features_pair(a, b, what: str) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or min(len(a), len(b)) < 2:
        raise PanogenError(f"{what}: features must be two (N, D) arrays with the same D and N >= 2, "
                           f"got {a.shape} and {b.shape}; extract both sets with the same extractor")
    return a, b


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """||mu_a - mu_b||^2 + Tr(S_a + S_b - 2 (S_a S_b)^(1/2)) of two feature sets (N, D)."""
    a, b = _features_pair(a, b, "FID")
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    sa, sb = np.atleast_2d(np.cov(a, rowvar=False)), np.atleast_2d(np.cov(b, rowvar=False))
    covmean = linalg.sqrtm(sa @ sb)
    if not np.isfinite(covmean).all():  # near-singular product: regularise, as pytorch-fid does
        eps = np.eye(sa.shape[0]) * 1e-6
        covmean = linalg.sqrtm((sa + eps) @ (sb + eps))
    covmean = covmean.real
    return float(((mu_a - mu_b) ** 2).sum() + np.trace(sa) + np.trace(sb) - 2 * np.trace(covmean))


def fid_bootstrap_std(feats: np.ndarray, panoramas, real_feats: np.ndarray, n: int, seed: int, name: str) -> float:
    """Std of the FID over n resamples of a set's panoramas with replacement (each panorama's views
    kept together, as they are generated together): how far another draw of as many panoramas
    could land. NaN for n < 2 or a single panorama."""
    ids = np.unique(np.asarray(panoramas), axis=0, return_inverse=True)[1].reshape(-1)
    rows = [np.flatnonzero(ids == k) for k in range(ids.max() + 1)]
    if n < 2 or len(rows) < 2:
        return float("nan")
    r = make_rng(seed, "quality", "bootstrap", name)
    vals = [frechet_distance(feats[np.concatenate([rows[k] for k in r.integers(0, len(rows), len(rows))])], real_feats)
            for _ in range(n)]
    return float(np.std(vals, ddof=1))


def fid_difference(a: dict, b: dict, real_feats: np.ndarray, resamples: int, level: float,
                   rng: np.random.Generator) -> dict:
    """FID(a) - FID(b) of two sets of the same panoramas (the sets share their noise), with the
    percentile interval of a paired bootstrap: each draw takes the panoramas with replacement, the
    same ones in both sets, each with all its views. a, b: {"set": name, "_feats": (N, D),
    "_panoramas": the (scan, viewpoint) of each row}. One panorama: no interval (NaN)."""
    def groups(s):
        keys = [tuple(k) for k in s["_panoramas"]]
        out: dict = {}
        for i, k in enumerate(keys):
            out.setdefault(k, []).append(i)
        return out

    ga, gb = groups(a), groups(b)
    if set(ga) != set(gb):
        only = sorted(set(ga) ^ set(gb))
        raise PanogenError(f"quality: sets {a['set']} and {b['set']} hold other panoramas ({len(ga)} and {len(gb)}; "
                           f"e.g. {only[0][0]}_{only[0][1]} in one only): a paired FID difference needs the same "
                           "panoramas in both; generate both sets on the same scans and viewpoints")
    shared = sorted(ga)
    diff = frechet_distance(a["_feats"], real_feats) - frechet_distance(b["_feats"], real_feats)
    if len(shared) < 2 or resamples < 1:  # nothing to resample
        return {"difference": diff, "low": float("nan"), "high": float("nan"), "level": level,
                "excludes_zero": False, "panoramas": len(shared)}
    draws = []
    for _ in range(resamples):
        pick = [shared[k] for k in rng.integers(len(shared), size=len(shared))]
        fa = a["_feats"][np.concatenate([ga[k] for k in pick])]
        fb = b["_feats"][np.concatenate([gb[k] for k in pick])]
        draws.append(frechet_distance(fa, real_feats) - frechet_distance(fb, real_feats))
    low, high = np.quantile(draws, [(1 - level) / 2, (1 + level) / 2])
    return {"difference": diff, "low": float(low), "high": float(high), "level": level,
            "excludes_zero": bool(low > 0 or high < 0), "panoramas": len(shared)}


def view_distance(a: dict, b: dict, real: dict) -> dict:
    """How far set a's views are from set b's drawn from the same noise: the mean feature distance
    (L2, the FID extractor's features) between the two sets' views of the same (scan, viewpoint,
    view), beside the mean distance of those views of b to the original view at that position (the
    scale of a real change of image). Each of a, b, real: {"_feats": (N, D), "_views": the
    (scan, viewpoint, view) of each row}. No shared view: NaN."""
    def index(s):
        return {tuple(k): i for i, k in enumerate(s["_views"])}

    ia, ib, ir = index(a), index(b), index(real)
    shared = sorted(set(ia) & set(ib))
    if not shared:
        return {"view_distance": float("nan"), "real_view_distance": float("nan"), "views_compared": 0}
    fa = a["_feats"][[ia[k] for k in shared]]
    fb = b["_feats"][[ib[k] for k in shared]]
    with_real = [k for k in shared if k in ir]
    to_real = (np.linalg.norm(b["_feats"][[ib[k] for k in with_real]] - real["_feats"][[ir[k] for k in with_real]],
                              axis=1).mean() if with_real else float("nan"))
    return {"view_distance": float(np.linalg.norm(fa - fb, axis=1).mean()), "real_view_distance": float(to_real),
            "views_compared": len(shared)}


def mmd2_unbiased(x: np.ndarray, y: np.ndarray) -> float:
    """Unbiased MMD^2 of two samples with KID's kernel (x.y / d + 1)^3 (diagonals excluded)."""
    d = x.shape[1]
    kxx, kyy, kxy = [(p @ q.T / d + 1) ** 3 for p, q in ((x, x), (y, y), (x, y))]
    m, n = len(x), len(y)
    return float((kxx.sum() - np.trace(kxx)) / (m * (m - 1)) + (kyy.sum() - np.trace(kyy)) / (n * (n - 1))
                 - 2 * kxy.mean())


def kid(a: np.ndarray, b: np.ndarray, subsets: int = 100,
        subset_size: int = 1000, seed: int = 0) -> tuple[float, float]:
    """KID: mean and std of mmd2_unbiased over `subsets` random subsets of min(subset_size, |a|, |b|)
    rows of each set (drawn without replacement; seeded)."""
    a, b = _features_pair(a, b, "KID")
    m = min(subset_size, len(a), len(b))
    r = make_rng(seed, "kid")
    vals = [mmd2_unbiased(a[r.choice(len(a), m, replace=False)], b[r.choice(len(b), m, replace=False)])
            for _ in range(subsets)]
    return float(np.mean(vals)), float(np.std(vals))


def clip_score(image_emb: np.ndarray, text_emb: np.ndarray) -> float:
    """Mean over views of 100 * max(cos(image_i, caption_i), 0)."""
    a, b = np.asarray(image_emb, np.float64), np.asarray(text_emb, np.float64)
    if a.shape != b.shape or a.ndim != 2 or not len(a):
        raise PanogenError(f"CLIP-score: image and caption embeddings must pair up as (N, D), got {a.shape}, {b.shape}")
    cos = (a * b).sum(1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12)
    return float(100 * np.maximum(cos, 0).mean())


def seam_score(views: np.ndarray, vfov_deg: float) -> float:
    """Discontinuity of a panorama's 36 views across their shared boundaries, in 8-bit levels.

    For each of the 36 horizontally adjacent pairs (view i and the view 30 degrees to its right in
    the same elevation row, including the wrap-around pair 11 -> 0, 23 -> 12, 35 -> 24 where
    outpainting closes its loop), the right neighbour is reprojected into view i's camera (a pure
    rotation, `panogenpp.generation.reproject`) and the mean absolute RGB difference is taken over
    the pixels both views see; the score is the mean over the pairs. A geometrically consistent
    panorama (e.g. views sliced from one skybox) scores only its resampling error; views that
    disagree where they overlap, which a stitched panorama shows as seams, score higher.
    """
    from .generation import reproject  # geometry shared with the outpainting canvases

    views = np.asarray(views)
    if views.ndim != 4 or views.shape[0] != 36 or views.shape[-1] != 3:
        raise PanogenError(f"seam score: expected the 36 views (36, H, W, 3) of a panorama, got {views.shape}")
    v = views.astype(np.float64)
    diffs = []
    for row in range(3):
        for k in range(12):
            i, j = 12 * row + k, 12 * row + (k + 1) % 12
            warped, valid = reproject(v[j], j, i, math.radians(vfov_deg))
            diffs.append(np.abs(v[i][valid] - warped[valid]).mean())
    return float(np.mean(diffs))


def thumbnail_features(images: np.ndarray, size: tuple[int, int] = (8, 6)) -> np.ndarray:
    """A pixel baseline feature: area-averaged RGB thumbnails (N, w*h*3) in [0, 1]."""
    from PIL import Image

    return np.stack([np.asarray(Image.fromarray(im).resize(size, Image.BOX), np.float64).ravel() / 255
                     for im in images])


def fit_probe(x: np.ndarray, y: np.ndarray, classes: int, l2: float, steps: int):
    """An L2-regularised softmax regression on (x, y) (y in 0..classes-1), features standardised on x,
    full-batch L-BFGS from zeros (deterministic); returns x -> class probabilities (N, classes)."""
    import torch

    mu, sd = x.mean(0), x.std(0) + 1e-6
    a = torch.tensor((x - mu) / sd, dtype=torch.float64)
    target = torch.as_tensor(np.asarray(y), dtype=torch.long)
    w = torch.zeros(a.shape[1], classes, dtype=torch.float64, requires_grad=True)
    c = torch.zeros(classes, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w, c], max_iter=steps, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(a @ w + c, target) + l2 * (w ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)

    @torch.no_grad()
    def predict(z):
        return torch.softmax(torch.tensor((z - mu) / sd, dtype=torch.float64) @ w + c, 1).numpy()

    return predict


def view_rooms(data_dir: str | Path, scans) -> dict:
    """{(scan, viewpoint, view): the room the view shows} from the world's metadata. The label is
    `view_room` (the viewpoint's room unless the view mostly sees another, through a doorway), not the
    viewpoint's room: a view looking into the kitchen shows a kitchen, whatever room the camera is in."""
    from .captions.world import view_room
    from .world.build import load_metadata

    return {(scan, vp, ix): view_room(v) for scan in scans
            for vp, views in load_metadata(data_dir, scan, keys=("views",))["views"].items()
            for ix, v in enumerate(views)}


def room_probe(real: dict, sets: list[dict], rooms: dict, l2: float, steps: int) -> tuple[dict, dict]:
    """Whether a view still shows its room. A room-type probe (`fit_probe` on the encoder embeddings
    `_emb`) is trained on original views only, cross-fitted by house: house h's views, original and
    generated, are scored by the probe trained on the other houses' originals, so no score comes from
    a probe that saw the house. rooms: {(scan, viewpoint, view): room} (`view_rooms`); real and each of
    sets: {"set", "_emb": (N, D), "_views": (scan, viewpoint, view) per row}.
    Returns ({set: {room_acc, room_acc_original, room_views}}, with the original's own row under
    "original"; and a note for the table). A set's room_acc is its views' accuracy, room_acc_original
    the original views' at the same (scan, viewpoint, view): the two are read side by side. Fewer than
    two houses: no probe can be cross-fitted, every value NaN and the note says so."""
    keys = [tuple(k) for k in real["_views"]]
    unknown = [k for k in keys if k not in rooms]
    if unknown:
        s, v, ix = unknown[0]
        raise PanogenError(f"world metadata of scan {s}: no room for view {ix} of viewpoint {v}; rebuild the world "
                           "(python -m panogenpp.world) so its metadata describes the views that were rendered")
    classes = sorted({rooms[k] for k in keys})
    y = np.array([classes.index(rooms[k]) for k in keys])
    house = np.array([k[0] for k in keys])
    houses = sorted(set(house))
    empty = {"room_acc": float("nan"), "room_acc_original": float("nan"), "room_views": 0}
    if len(houses) < 2:
        return ({name: dict(empty) for name in ["original", *(s["set"] for s in sets)]},
                f"room probe: {len(houses)} house, none left to train a cross-fitted probe on")
    probes, hit = {}, np.zeros(len(keys), bool)
    for h in houses:
        out = house == h
        probes[h] = fit_probe(real["_emb"][~out], y[~out], len(classes), l2, steps)
        hit[out] = probes[h](real["_emb"][out]).argmax(1) == y[out]
    real_hit = dict(zip(keys, hit))
    result = {"original": {"room_acc": float(hit.mean()), "room_acc_original": float(hit.mean()),
                           "room_views": len(keys)}}
    for s in sets:
        idx = [i for i, k in enumerate(s["_views"]) if tuple(k) in real_hit]
        if not idx:
            result[s["set"]] = dict(empty)
            continue
        shared = [tuple(s["_views"][i]) for i in idx]
        own = np.array([k[0] for k in shared])
        ys = np.array([classes.index(rooms[k]) for k in shared])
        emb = s["_emb"][idx]
        gen_hit = np.zeros(len(idx), bool)
        for h in sorted(set(own)):
            at = own == h
            gen_hit[at] = probes[h](emb[at]).argmax(1) == ys[at]
        result[s["set"]] = {"room_acc": float(gen_hit.mean()),
                            "room_acc_original": float(np.mean([real_hit[k] for k in shared])),
                            "room_views": len(shared)}
    return result, (f"room probe: softmax regression on the encoder embeddings (L2 {l2:g}), trained on original "
                    f"views only, each of {len(houses)} houses scored by the probe of the other houses")


# ----------------------------------------------------------------------------- extractors

class EncoderExtractor:
    """FID/KID features from the workflow's CLIP encoder: its projected image embeddings."""

    def __init__(self, encoder):
        self.encoder = encoder
        self.name = f"clip:{encoder.name} ({encoder.model.config.projection_dim}-d projected)"

    def __call__(self, images: np.ndarray) -> np.ndarray:
        return self.encoder.embed_images(images).astype(np.float64)


class InceptionExtractor:
    """pytorch-fid's Inception-v3 pool3 features (2048-d), weights from a local file (no download)."""

    def __init__(self, weights: str | Path, device: str = "cpu", batch_size: int = 50):
        import os
        import tempfile

        import torch

        from .devices import torch_device

        device = torch_device(device, "features.device")
        weights = Path(weights)
        if not weights.is_file():
            raise PanogenError(f"quality.inception_weights: {weights} not found; give the path of pytorch-fid's "
                               f"{INCEPTION_FILE} or set quality.extractor to encoder")
        try:
            from pytorch_fid.inception import InceptionV3
        except ImportError:
            raise PanogenError("quality.inception_weights: Inception-v3 FID needs the pytorch-fid package "
                               "(pip install pytorch-fid==0.3.0); or set quality.extractor to encoder") from None
        # pytorch-fid fetches its weights through torch.hub's cache: a cache holding only this file
        hub = Path(tempfile.mkdtemp(prefix="fid_hub_"))
        (hub / "checkpoints").mkdir()
        os.symlink(weights.resolve(), hub / "checkpoints" / INCEPTION_FILE)
        old = torch.hub.get_dir()
        torch.hub.set_dir(str(hub))
        try:
            self.model = InceptionV3([InceptionV3.BLOCK_INDEX_BY_DIM[2048]]).to(device).eval()
        finally:
            torch.hub.set_dir(old)
        self.device, self.batch_size = device, batch_size
        self.name = f"inception-v3 pool3 (pytorch-fid, {weights.name})"

    def __call__(self, images: np.ndarray) -> np.ndarray:
        import torch

        out = []
        with torch.no_grad():
            for s in range(0, len(images), self.batch_size):
                x = torch.from_numpy(np.ascontiguousarray(images[s:s + self.batch_size])).permute(0, 3, 1, 2)
                f = self.model(x.float().div(255).to(self.device))[0]  # resized to 299 and scaled inside
                out.append(f.squeeze(-1).squeeze(-1).cpu().numpy())
        return np.concatenate(out).astype(np.float64)


def make_extractor(qcfg: dict, encoder, device: str = "cpu"):
    """`quality.extractor`: inception, encoder, or auto (inception when the weights file is given:
    a given path that is not a file is an error, never a silent switch of extractor)."""
    kind, weights = qcfg["extractor"], qcfg["inception_weights"]
    if kind == "inception" and not weights:
        raise PanogenError("quality.inception_weights: extractor 'inception' needs the path of pytorch-fid's "
                           f"{INCEPTION_FILE}; or set quality.extractor to encoder")
    if kind == "inception" or (kind == "auto" and weights):
        return InceptionExtractor(weights, device)
    return EncoderExtractor(encoder)


# ----------------------------------------------------------------------------- the table

def sample_views(items: list, n: int | None, seed: int, name: str) -> list:
    """A seeded sample of n items (all, in order, when n is None or there are fewer)."""
    if n is None or n >= len(items):
        return list(items)
    idx = np.sort(make_rng(seed, "quality", name).choice(len(items), n, replace=False))
    return [items[i] for i in idx]


def _panoramas(folders: dict):
    """(scan, viewpoint, folder) of every viewpoint folder of the given {scan: folder}."""
    from .features.extract import viewpoint_folders

    return [(scan, vp, Path(f)) for scan, f in sorted(folders.items()) for vp in viewpoint_folders(f)]


def _read(items, fmt: str, views_cfg: dict) -> np.ndarray:
    from .views import read_rgb, view_path

    out = []
    for _, vp, ix, folder in items:
        path = view_path(folder, vp, ix, fmt)
        fix = f"regenerate it: {rebuild_command(folder)}"
        im = read_rgb(path, fix)
        if im.shape[:2] != (views_cfg["height"], views_cfg["width"]):
            raise PanogenError(f"{path}: view is {im.shape[1]}x{im.shape[0]}, expected "
                               f"{views_cfg['width']}x{views_cfg['height']} (views.width/height); {fix}")
        out.append(im)
    return np.stack(out)


def _embed(items, fmt, views_cfg, fns, chunk: int = 512) -> list[np.ndarray]:
    """Each of fns over the images of items, read once, chunk by chunk (N can be 10,000 real-size views)."""
    parts = [[] for _ in fns]
    for s in range(0, len(items), chunk):
        images = _read(items[s:s + chunk], fmt, views_cfg)
        for part, fn in zip(parts, fns):
            part.append(fn(images))
    return [np.concatenate(p) for p in parts]


def set_quality(name: str, folders: dict, fmt: str, real: dict | None, extractor, encoder, captions: dict,
                qcfg: dict, views_cfg: dict, seed: int) -> dict:
    """One row: FID (and its bootstrap std), KID and colour FD of a set's sampled views against the
    real row `real` (None: this is the real row), CLIP-score of the sampled views with their
    captions, and the mean seam score of all the set's panoramas."""
    from .features.extract import read_panorama

    panos = _panoramas(folders)
    if not panos:
        raise PanogenError(f"quality: set {name} has no panoramas in {sorted(map(str, folders.values()))}")
    items = sample_views([(s, v, ix, f) for s, v, f in panos for ix in range(36)], qcfg["n_views"], seed, name)
    missing = [(s, v, ix, f) for s, v, ix, f in items if (s, v, ix) not in captions]
    if missing:  # the captions are the original views': a generated viewpoint must be one of them
        s, v, ix, f = missing[0]
        raise PanogenError(f"{f / v}: no caption for view {ix} (set {name}): a set's viewpoints must be captioned "
                           f"views of scan {s}; regenerate the set: {rebuild_command(f)}")
    own = isinstance(extractor, EncoderExtractor)
    emb, thumbs, *other = _embed(items, fmt, views_cfg,
                                 [encoder.embed_images, thumbnail_features] + ([] if own else [extractor]))
    feats = emb.astype(np.float64) if own else other[0]
    text = encoder.encode_text([captions[(s, v, ix)] for s, v, ix, _ in items]).numpy()
    row = {"FID": np.nan, "FID_std": np.nan, "KID": np.nan, "KID_std": np.nan, "colour FD": np.nan}
    if real is not None:
        k, k_std = kid(feats, real["_feats"], qcfg["kid_subsets"], qcfg["kid_subset_size"], seed)
        row = {"FID": frechet_distance(feats, real["_feats"]),
               "FID_std": fid_bootstrap_std(feats, [(s, v) for s, v, _, _ in items], real["_feats"],
                                            qcfg["fid_bootstrap"], seed, name),
               "KID": k, "KID_std": k_std, "colour FD": frechet_distance(thumbs, real["_thumbs"])}
    seams = [seam_score(read_panorama(f, v, fmt, views_cfg["width"], views_cfg["height"],
                                      f"regenerate it: {rebuild_command(f)}"),
                        views_cfg["vfov"]) for _, v, f in panos]
    return {**row, "CLIP-score": clip_score(emb, text), "seam score": float(np.mean(seams)),
            "n_views": len(items), "n_panoramas": len(panos), "_feats": feats, "_thumbs": thumbs, "_emb": emb,
            "_panoramas": [(s, v) for s, v, _, _ in items], "_views": [(s, v, ix) for s, v, ix, _ in items]}


def fid_table(real_folders: dict, gen_folders: dict, captions: dict, encoder, qcfg: dict, views_cfg: dict,
              seed: int, out: str | Path, device: str, labels: dict, differences_out: str | Path, rooms: dict | None):
    """Write Table 6 to `out` (CSV): one row per generated set (named by labels, e.g. the sets'
    `label` in generate.sets), then the real views themselves as a reference row (FID, KID and
    colour FD blank). Colour FD is the Frechet distance of 8x6 RGB thumbnails (thumbnail_features):
    the colour layout, where the domain gap of a style lies and which the embedded default's
    tiny CLIP is trained to ignore. `differences_out` (CSV): the FID difference of every later set
    to every earlier one, with its paired-bootstrap interval (`fid_difference`,
    quality.difference_resamples draws at quality.difference_level), and how far apart their
    views drawn from the same noise are (`view_distance`). room_acc, room_acc_original and room_views:
    the room-type probe's accuracy on the set's views and on the original views at the same positions
    (`room_probe`, quality.room_probe's L2 and steps); rooms: {(scan, viewpoint, view): room}
    (`view_rooms`), or None without a world's metadata (real scans): the columns empty, room_probe saying why.

    real_folders: {scan: original views folder} of the generated split's scans;
    gen_folders: {set: {scan: generated folder}}; captions: {(scan, viewpoint, view): caption}."""
    import pandas as pd

    from .io import atomic_path

    extractor = make_extractor(qcfg, encoder, device)
    real = set_quality("original", real_folders, views_cfg["format"], None, extractor, encoder, captions, qcfg,
                       views_cfg, seed)
    rows = []
    for name, folders in gen_folders.items():
        r = set_quality(name, folders, "png", real, extractor, encoder, captions, qcfg, views_cfg, seed)
        rows.append({"method": labels[name], "set": name, **r})
    diffs = []
    for i, a in enumerate(rows):
        for b in rows[:i]:
            d = fid_difference(a, b, real["_feats"], qcfg["difference_resamples"], qcfg["difference_level"],
                               make_rng(seed, "quality", "difference", a["set"], b["set"]))
            diffs.append({"method": a["method"], "set": a["set"], "reference": b["method"],
                          "reference_set": b["set"], "metric": "FID", **d, **view_distance(a, b, real)})
    rows.append({"method": "Original views (reference)", "set": "original", **real})
    if rooms is None:
        room = {r["set"]: {"room_acc": np.nan, "room_acc_original": np.nan, "room_views": 0} for r in rows}
        room_note = "room probe: no world metadata (world: null), so no room labels"
    else:
        room, room_note = room_probe(real, rows[:-1], rooms, qcfg["room_probe"]["l2"], qcfg["room_probe"]["steps"])
    for r in rows:
        r.update(room[r["set"]])
    with atomic_path(differences_out) as tmp:
        pd.DataFrame(diffs).to_csv(tmp, index=False, float_format="%.6g")
    df = pd.DataFrame(rows).drop(columns=["_feats", "_thumbs", "_emb", "_panoramas", "_views"])
    df["n_real"] = real["n_views"]
    df["extractor"] = extractor.name
    df["room_probe"] = room_note
    df = df[["method", "set", "FID", "FID_std", "KID", "KID_std", "colour FD", "CLIP-score", "seam score", "extractor",
             "n_views", "n_real", "n_panoramas", "room_acc", "room_acc_original", "room_views", "room_probe"]]
    with atomic_path(out) as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    return df
