"""Vectorised ray casting of a house with procedural textures and simple lighting.

Rays from one viewpoint share an origin, so each ray-box slab test is an outer product of
per-box offsets and per-ray inverse directions. Rays are grouped into small image tiles; each
tile only tests the boxes whose bounding spheres fall inside its cone of rays.
"""

from __future__ import annotations

import numpy as np

from .. import geometry
from .layout import CLASS_ID, House
from .styles import KIND_ID

TILE = 16
NONE = -1  # class id of rays that hit nothing


def _hash(*ints: np.ndarray) -> np.ndarray:
    """Deterministic integer hash of lattice coordinates -> uniform floats in [0, 1)."""
    h = np.uint64(0x9E3779B97F4A7C15)
    for v in ints:
        h = (h ^ (v.astype(np.int64).astype(np.uint64) * np.uint64(0xBF58476D1CE4E5B9))) * np.uint64(0x94D049BB133111EB)
        h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def _value_noise(s: np.ndarray, t: np.ndarray, salt: int = 0) -> np.ndarray:
    i, j = np.floor(s), np.floor(t)
    fs, ft = s - i, t - j
    fs, ft = fs * fs * (3 - 2 * fs), ft * ft * (3 - 2 * ft)
    salt_arr = np.full(s.shape, salt)
    c = [_hash(i + di, j + dj, salt_arr) for di in (0, 1) for dj in (0, 1)]
    return (c[0] * (1 - fs) * (1 - ft) + c[1] * (1 - fs) * ft + c[2] * fs * (1 - ft) + c[3] * fs * ft)


class Renderer:
    def __init__(self, house: House):
        self.house = house
        self.lo, self.hi = house.lo, house.hi
        self.centre = (self.lo + self.hi) / 2
        self.radius = np.linalg.norm(self.hi - self.lo, axis=1) / 2
        st = house.style
        self.kind = st.kinds[house.mat]
        self.color = st.colors[house.mat]
        self.scale = st.scales[house.mat]
        self.rooms_lo = np.array([[r.rect[0], r.rect[1], r.z0 - 0.05] for r in house.rooms])
        self.rooms_hi = np.array([[r.rect[2], r.rect[3], r.z1 + 0.05] for r in house.rooms])
        self.lights = np.array([r.light for r in house.rooms])

    # ------------------------------------------------------------------ ray casting
    def cast(self, origin: np.ndarray, dirs: np.ndarray, cull: bool = True):
        """dirs (H, W, 3) -> box index (H, W) (-1 for none), distance t, hit axis.

        cull=False tests every box for every ray (the benchmark's baseline)."""
        H, W, _ = dirs.shape
        ph, pw = -H % TILE, -W % TILE
        d = np.pad(dirs, ((0, ph), (0, pw), (0, 0)), mode="edge")
        th, tw = d.shape[0] // TILE, d.shape[1] // TILE
        tiles = d.reshape(th, TILE, tw, TILE, 3).transpose(0, 2, 1, 3, 4).reshape(th * tw, TILE * TILE, 3)
        unit = tiles / np.linalg.norm(tiles, axis=2, keepdims=True)
        cone = unit.mean(axis=1)
        cone /= np.linalg.norm(cone, axis=1, keepdims=True)
        half = np.arccos(np.clip(np.einsum("tpk,tk->tp", unit, cone).min(axis=1), -1, 1))

        to_box = self.centre - origin
        dist = np.linalg.norm(to_box, axis=1)
        near = dist <= self.radius + 1e-6
        ang_r = np.arcsin(np.clip(self.radius / np.maximum(dist, 1e-9), 0, 1))
        box_dir = to_box / np.maximum(dist, 1e-9)[:, None]
        ang = np.arccos(np.clip(cone @ box_dir.T, -1, 1))  # (T, B)
        cand_mask = near[None] | (ang <= half[:, None] + ang_r[None] + 1e-6) | (not cull)

        lo_o, hi_o = self.lo - origin, self.hi - origin
        n_t = len(tiles)
        out_box = np.full((n_t, TILE * TILE), -1, dtype=np.int64)
        out_t = np.full((n_t, TILE * TILE), np.inf)
        out_axis = np.zeros((n_t, TILE * TILE), dtype=np.int64)
        for s in range(0, n_t, 64):
            m = cand_mask[s:s + 64]
            k = int(m.sum(axis=1).max()) if len(m) else 0
            if k == 0:
                continue
            idx = np.argsort(~m, axis=1, kind="stable")[:, :k]  # (t, k)
            valid = np.take_along_axis(m, idx, axis=1)
            with np.errstate(divide="ignore"):
                inv = 1.0 / np.where(np.abs(tiles[s:s + 64]) < 1e-12, 1e-12, tiles[s:s + 64])
            tnear = np.full((len(m), TILE * TILE, k), -np.inf)
            tfar = np.full((len(m), TILE * TILE, k), np.inf)
            axis = np.zeros(tnear.shape, dtype=np.int8)
            for a in range(3):
                t1 = lo_o[idx, a][:, None, :] * inv[:, :, a, None]
                t2 = hi_o[idx, a][:, None, :] * inv[:, :, a, None]
                tn = np.minimum(t1, t2)
                upd = tn > tnear
                tnear = np.where(upd, tn, tnear)
                axis[upd] = a
                np.minimum(tfar, np.maximum(t1, t2), out=tfar)
            hit = (tnear <= tfar) & (tnear > 1e-6) & valid[:, None, :]
            tnear = np.where(hit, tnear, np.inf)
            best = tnear.argmin(axis=2)
            bt = np.take_along_axis(tnear, best[..., None], axis=2)[..., 0]
            ok = np.isfinite(bt)
            out_box[s:s + 64] = np.where(ok, np.take_along_axis(idx, best, axis=1), -1)
            out_t[s:s + 64] = bt
            out_axis[s:s + 64] = np.take_along_axis(axis, best[..., None], axis=2)[..., 0]

        def untile(a):
            a = a.reshape(th, tw, TILE, TILE).transpose(0, 2, 1, 3).reshape(th * TILE, tw * TILE)
            return a[:H, :W]

        return untile(out_box), untile(out_t), untile(out_axis)

    # ------------------------------------------------------------------ shading
    def _albedo(self, box, p, axis):
        kind, base, scale = self.kind[box], self.color[box], self.scale[box]
        # surface coordinates: the two world axes orthogonal to the hit face's normal
        a1 = np.where(axis == 0, 1, 0)
        a2 = np.where(axis == 2, 1, 2)
        s = np.take_along_axis(p, a1[:, None], 1)[:, 0]
        t = np.take_along_axis(p, a2[:, None], 1)[:, 0]
        sc = scale
        col = base.copy()
        f = np.ones(len(box))
        emit = np.zeros(len(box), bool)

        def sel(name):
            return kind == KIND_ID[name]

        m = sel("paint")
        f[m] = 0.94 + 0.06 * _value_noise(s[m] / 0.4, t[m] / 0.4, 1)
        m = sel("wallpaper")
        f[m] = np.where(np.mod(s[m] / sc[m], 1.0) < 0.5, 1.0, 0.86) * (0.96 + 0.04 * _value_noise(s[m] / 0.3,
                                                                                                  t[m] / 0.3, 2))
        m = sel("wood")
        plank = np.floor(t[m] / sc[m])
        seg = np.floor((s[m] + 0.7 * _hash(plank)) / 1.3)
        grain = _value_noise(s[m] / 0.5, t[m] / 0.015, 3)
        seam = np.mod(t[m] / sc[m], 1.0) < 0.06
        f[m] = (0.82 + 0.3 * _hash(plank, seg)) * (0.9 + 0.12 * grain) * np.where(seam, 0.6, 1.0)
        m = sel("tile")
        gs, gt = np.mod(s[m] / sc[m], 1.0), np.mod(t[m] / sc[m], 1.0)
        grout = (gs < 0.05) | (gt < 0.05)
        f[m] = np.where(grout, 0.65, 0.95 + 0.08 * _hash(np.floor(s[m] / sc[m]), np.floor(t[m] / sc[m])))
        m = sel("fabric")
        f[m] = 0.88 + 0.12 * _value_noise(s[m] / sc[m], t[m] / sc[m], 4)
        m = sel("stone")
        f[m] = 0.78 + 0.22 * (0.6 * _value_noise(s[m] / sc[m], t[m] / sc[m], 5)
                              + 0.4 * _value_noise(s[m] / 0.07, t[m] / 0.07, 6))
        m = sel("foliage")
        f[m] = 0.6 + 0.6 * _value_noise(s[m] / sc[m], t[m] / sc[m], 7)
        m = sel("rug")
        edge = np.minimum(np.mod(s[m] / 0.15, 4.0), np.mod(t[m] / 0.15, 4.0)) < 0.5
        f[m] = np.where(edge, 1.35, 0.85 + 0.15 * _value_noise(s[m] / 0.12, t[m] / 0.12, 8))
        m = sel("books")
        spine = np.floor(s[m] / sc[m])
        hue = _hash(spine, np.floor(t[m] / 0.5))
        col[m] = np.stack([0.25 + 0.6 * hue, 0.2 + 0.5 * _hash(spine, spine), 0.2 + 0.5 * (1 - hue)], 1)
        m = sel("art")
        cell = _hash(np.floor(s[m] / sc[m]), np.floor(t[m] / sc[m]))
        col[m] = base[m] * (0.4 + 0.9 * cell[:, None]) * np.stack([np.ones_like(cell),
                                                                   1 - 0.5 * cell, 0.5 + 0.5 * cell], 1)
        m = sel("glass")
        frame = (np.abs(np.mod(s[m], sc[m]) - sc[m] / 2) < 0.02) | (np.mod(t[m], 0.6) < 0.03)
        sky = np.clip((p[m, 2] % 3.0 - 0.9) / 1.2, 0, 1)
        col[m] = np.where(frame[:, None], 0.9, (1 - sky[:, None]) * np.array([0.85, 0.92, 0.95])
                          + sky[:, None] * np.array([0.55, 0.72, 0.98]))
        emit |= m
        m = sel("mirror")
        f[m] = 0.8 + 0.25 * np.clip((p[m, 2] % 3.0 - 1.2) / 0.7, 0, 1)
        emit |= sel("light")
        return np.clip(col * f[:, None], 0, 1), emit

    def render(self, origin: np.ndarray, dirs: np.ndarray, shade: bool = True, boxes: bool = False):
        """dirs (H, W, 3) world rays -> (rgb uint8 (H, W, 3) or None, class id (H, W), room (H, W)),
        and with `boxes` the index of the box each ray hit (H, W) (-1 for none) fourth."""
        box, t, axis = self.cast(origin, dirs)
        hitm = box >= 0
        cls = np.where(hitm, self.house.cls[np.maximum(box, 0)], NONE)
        d = dirs.reshape(-1, 3)
        b, tt, ax = box.ravel()[hitm.ravel()], t.ravel()[hitm.ravel()], axis.ravel()[hitm.ravel()]
        dh = d[hitm.ravel()]
        p = origin + tt[:, None] * dh
        normal = np.zeros_like(p)
        normal[np.arange(len(ax)), ax] = -np.sign(dh[np.arange(len(ax)), ax])
        probe = p + 0.02 * normal
        inside = np.all((probe[:, None] >= self.rooms_lo[None]) & (probe[:, None] <= self.rooms_hi[None]), axis=2)
        room_of = np.where(inside.any(axis=1), inside.argmax(axis=1), -1)
        room = np.full(box.shape, -1)
        room.reshape(-1)[hitm.ravel()] = room_of
        labels = (cls, room, box) if boxes else (cls, room)
        if not shade:
            return None, *labels
        albedo, emit = self._albedo(b, p, ax)
        st = self.house.style
        light = self.lights[np.maximum(room_of, 0)]
        to_l = light - p
        dist2 = np.einsum("ij,ij->i", to_l, to_l)
        lam = np.clip(np.einsum("ij,ij->i", normal, to_l) / np.sqrt(dist2 + 1e-9), 0, 1)
        direct = st.light_power * lam / (1 + 0.09 * dist2)
        direct = np.where(room_of >= 0, direct, 0)
        # faces turned up catch more of the room's bounce light
        ambient = st.ambient * (1.0 + 0.25 * normal[:, 2])
        lit = albedo * (ambient[:, None] + direct[:, None] * st.light_rgb[None])
        lit = np.where(emit[:, None], albedo, lit)
        rgb = np.zeros(box.shape + (3,))
        rgb.reshape(-1, 3)[hitm.ravel()] = lit
        return (np.clip(rgb, 0, 1) ** (1 / 1.6) * 255 + 0.5).astype(np.uint8), *labels

    # ------------------------------------------------------------------ cameras
    def skybox(self, vp: int, size: int, supersample: int = 1) -> list[np.ndarray]:
        """The six skybox faces of viewpoint vp, Matterport3D orientation (docs/FORMATS.md)."""
        v = self.house.viewpoints[vp]
        faces = []
        for f in range(6):
            dirs = geometry.face_rays(f, size * supersample) @ v.rotation.T
            rgb, _, _ = self.render(v.position, dirs)
            faces.append(_downsample(rgb, supersample))
        return faces

    def perspective(self, vp: int, heading: float, elevation: float, width: int, height: int,
                    vfov: float, supersample: int = 1, shade: bool = True, boxes: bool = False):
        """A view (rgb at width x height; labels, and with `boxes` box indices, at the supersampled size)."""
        v = self.house.viewpoints[vp]
        dirs = geometry.perspective_rays(heading, elevation, width * supersample, height * supersample, vfov)
        rgb, *labels = self.render(v.position, dirs, shade, boxes)
        return ((_downsample(rgb, supersample) if rgb is not None else None), *labels)

    def equirect(self, vp: int, width: int, height: int):
        """World-aligned equirectangular panorama (geometry.equirect_rays: centre column = heading 0)."""
        v = self.house.viewpoints[vp]
        rgb, _, _ = self.render(v.position, geometry.equirect_rays(width, height))
        return rgb


def _downsample(img: np.ndarray, k: int) -> np.ndarray:
    if k == 1:
        return img
    h, w, c = img.shape
    return (img.reshape(h // k, k, w // k, k, c).astype(np.float64).mean(axis=(1, 3)) + 0.5).astype(np.uint8)


def class_fractions(cls: np.ndarray, room: np.ndarray, house: House) -> tuple[dict, dict]:
    """Pixel fractions of object classes and of the room types the pixels lie in."""
    from .layout import CLASSES

    n = cls.size
    ids, counts = np.unique(cls[cls >= 0], return_counts=True)
    objects = {CLASSES[i]: round(c / n, 4) for i, c in zip(ids, counts)}
    types: dict[str, float] = {}
    rid, rcounts = np.unique(room[room >= 0], return_counts=True)
    for r, c in zip(rid, rcounts):
        t = house.rooms[r].type
        types[t] = round(types.get(t, 0.0) + c / n, 4)
    return objects, types


__all__ = ["Renderer", "class_fractions", "CLASS_ID"]
