"""Slicing (skybox/equirect -> 36 views) and stitching, against the world's direct renders."""
import io
import math
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from panogenpp import geometry as G
from panogenpp.mp3d import Viewpoint
from panogenpp.panoramas import stitch, stitch_scan
from panogenpp.views import Slicer, load_faces, slice_scan
from panogenpp.world.layout import MATERIAL_ID, CLASS_ID, generate_house
from panogenpp.world.render import Renderer

W, H, VFOV = 128, 96, 60  # the embedded default's view size
SKY = 256  # the embedded default's skybox face size


@pytest.fixture(scope="module")
def house():
    return generate_house(0, "train", 0, "warm",
                          {"viewpoints": [12, 24], "two_floor_prob": 0.0, "room_finishes": False})


def _jpeg(a, q=95):
    b = io.BytesIO()
    Image.fromarray(a).save(b, "JPEG", quality=q)
    return np.asarray(Image.open(b))


def psnr(a, b):
    return 10 * np.log10(255 ** 2 / np.mean((a.astype(float) - b.astype(float)) ** 2))


def _with_marker(house, vp, heading, elevation, dist=0.3, size=0.012):
    """The house plus a small box at a known heading/elevation from viewpoint vp (docs/FORMATS.md)."""
    d = np.array([math.sin(heading) * math.cos(elevation),
                  math.cos(heading) * math.cos(elevation), math.sin(elevation)])
    c = house.viewpoints[vp].position + dist * d
    import copy
    h = copy.copy(house)
    h.lo = np.vstack([house.lo, c - size / 2])
    h.hi = np.vstack([house.hi, c + size / 2])
    h.mat = np.append(house.mat, MATERIAL_ID["light"])
    h.cls = np.append(house.cls, CLASS_ID["lamp"])
    h.box_room = np.append(house.box_room, -1)
    return h, d


def _predicted_pixel(d, ix, width, height, vfov_deg):
    h, e = (math.radians((ix % 12) * 30), math.radians((ix // 12 - 1) * 30))
    f = np.array([math.sin(h) * math.cos(e), math.cos(h) * math.cos(e), math.sin(e)])
    r = np.array([math.cos(h), -math.sin(h), 0])
    u = np.array([-math.sin(h) * math.sin(e), -math.cos(h) * math.sin(e), math.cos(e)])
    t = math.tan(math.radians(vfov_deg) / 2)
    x, y = (d @ r) / (d @ f), (d @ u) / (d @ f)
    # invert x = (2(c+0.5)/W - 1)(W/H)t and y = (1 - 2(r+0.5)/H)t
    return ((x / (width / height * t) + 1) * width / 2 - 0.5, (1 - y / t) * height / 2 - 0.5)


def _marker_centroid(house, vp, heading, elevation, width=160, height=120):
    marked, d = _with_marker(house, vp, heading, elevation)
    slicer = Slicer(width, height, VFOV)
    rot = house.viewpoints[vp].rotation
    plain = slicer.from_cube(np.stack(Renderer(house).skybox(vp, 512)), rot).astype(int)
    with_m = slicer.from_cube(np.stack(Renderer(marked).skybox(vp, 512)), rot).astype(int)
    diff = np.abs(with_m - plain).sum(axis=3)
    return diff, d


SLOW = pytest.mark.workflow  # two 512 px skybox renders each: the slow tier, but for one case


@pytest.mark.parametrize("heading, elevation, ix", [pytest.param(0.0, 0.0, 12, marks=SLOW),
                                                    pytest.param(math.radians(30), 0.0, 13, marks=SLOW),
                                                    (math.radians(100), math.radians(-20), 3),
                                                    pytest.param(math.radians(250), math.radians(25), 32, marks=SLOW)])
def test_marker_lands_on_the_predicted_pixel_of_the_predicted_view(house, heading, elevation, ix):
    diff, d = _marker_centroid(house, 2, heading, elevation)
    # the predicted view is the one whose centre is nearest the marker
    hs, es = G.view_angles(np.arange(36))
    dh = (hs - heading + np.pi) % (2 * np.pi) - np.pi
    assert int(np.argmin(dh ** 2 + (es - elevation) ** 2)) == ix
    m = diff[ix] > 30
    assert m.sum() >= 2, "marker visible in the predicted view"
    rows, cols = np.nonzero(m)
    wts = diff[ix][m]
    c, r = np.average(cols, weights=wts), np.average(rows, weights=wts)
    pc, pr = _predicted_pixel(d, ix, 160, 120, VFOV)
    assert abs(c - pc) <= 1 and abs(r - pr) <= 1, (c, r, pc, pr)


@pytest.mark.workflow  # three 512 px skybox renders: the slow tier
def test_views_0_12_24_look_along_plus_y_and_index_order_turns_right(house):
    diff, _ = _marker_centroid(house, 2, 0.0, 0.0)  # a marker straight along world +y
    for ix in (0, 12, 24):
        cols = np.nonzero(diff[ix] > 30)[1]
        assert len(cols) and abs(cols.mean() - 79.5) <= 1, ix  # on the centre column
    diff, _ = _marker_centroid(house, 2, math.radians(15), 0.0)  # 15 degrees right of +y
    c12, c13 = np.nonzero(diff[12] > 30)[1].mean(), np.nonzero(diff[13] > 30)[1].mean()
    assert c12 > 79.5 and c13 < 79.5  # right half of view 12, left half of view 13


@pytest.fixture(scope="module")
def sliced(house):
    r = Renderer(house)
    out = {}
    for vp in (0, 4, 9):
        faces = np.stack([_jpeg(f) for f in r.skybox(vp, SKY)])
        out[vp] = (faces, Slicer(W, H, VFOV).from_cube(faces, house.viewpoints[vp].rotation))
    return r, out


def test_slicing_agrees_with_direct_perspective_render(house, sliced):
    r, out = sliced
    scores = []
    for vp, (_, views) in out.items():
        for ix in range(36):
            he, el = G.view_angles(ix)
            direct, _, _ = r.perspective(vp, float(he), float(el), W, H, math.radians(VFOV), supersample=2)
            scores.append(psnr(views[ix], direct))
    # measured: min 31.2 dB, mean 37.8 dB (JPEG q95 faces of 256 px, 128x96 views)
    assert min(scores) >= 30.0, min(scores)


def test_skybox_small_and_equirect_sources(house, sliced):
    r, out = sliced
    vp = 4
    faces, views = out[vp]
    rot = house.viewpoints[vp].rotation
    small = np.concatenate([np.asarray(Image.fromarray(f).resize((SKY // 2, SKY // 2), Image.BILINEAR))
                            for f in faces], 1)
    small_faces = small.reshape(SKY // 2, 6, SKY // 2, 3).transpose(1, 0, 2, 3)
    from_small = Slicer(W, H, VFOV).from_cube(small_faces, rot)
    # equirect source: a panorama in the skybox frame (centre column = face 3)
    dirs = G.equirect_rays(1024, 512, G.SKYBOX_BASIS) @ rot.T
    eq, _, _ = r.render(house.viewpoints[vp].position, dirs)
    from_eq = Slicer(W, H, VFOV).from_equirect(eq, rot)
    for ix in (3, 12, 20, 30):
        he, el = G.view_angles(ix)
        direct, _, _ = r.perspective(vp, float(he), float(el), W, H, math.radians(VFOV), supersample=2)
        assert psnr(from_small[ix], direct) >= 27
        assert psnr(from_eq[ix], direct) >= 28
        assert psnr(views[ix], direct) >= psnr(from_small[ix], direct) - 0.5  # full faces are no worse


def test_slicer_computes_ray_directions_once(house, sliced, monkeypatch):
    slicer = Slicer(W, H, VFOV)
    monkeypatch.setattr(G, "perspective_rays", lambda *a, **k: pytest.fail("rays recomputed per viewpoint"))
    faces, views = sliced[1][0]
    assert np.array_equal(slicer.from_cube(faces, house.viewpoints[0].rotation), views)


def test_stitch_of_slices_agrees_with_direct_equirect(house, sliced):
    r, out = sliced
    for vp, (_, views) in out.items():
        pano = stitch(views, 512, 256, VFOV)
        direct = r.equirect(vp, 512, 256)
        alpha = pano[..., 3]
        covered_rows = np.nonzero((alpha == 255).any(axis=1))[0]
        # views reach +-60 degrees (more in their corners): the top and bottom bands are marked
        lat = 90 - (np.arange(256) + 0.5) / 256 * 180
        assert alpha[np.abs(lat) > 76].max() == 0 and (alpha[np.abs(lat) < 59] == 255).all()
        assert np.all(pano[alpha == 0][:, :3] == 0)
        m = alpha == 255
        # measured 30.2 dB: the 128x96 views are coarser than the 512x256 panorama
        assert psnr(pano[..., :3][m], direct[m]) >= 28.0
        assert covered_rows.min() > 0 and covered_rows.max() < 255


def test_stitch_blends_overlaps_smoothly():
    # constant views stitch to the same constant wherever covered (weights normalised)
    views = np.full((36, 48, 64, 3), 77, np.uint8)
    pano = stitch(views, 256, 128, 60)
    assert np.all(pano[pano[..., 3] == 255][:, :3] == 77)


# ----------------------------------------------------------------------------- files and bad input

def _scan_files(tmp_path, house, n=3, size=32):
    r = Renderer(house)
    sky = tmp_path / "sky"
    sky.mkdir()
    vps = []
    for i in range(n):
        v = house.viewpoints[i]
        for f, img in enumerate(r.skybox(i, size)):
            Image.fromarray(img).save(sky / f"{v.image_id}_skybox{f}_sami.jpg", quality=95)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = v.rotation, v.position
        vps.append(Viewpoint(v.image_id, tuple(pose.ravel()), True, (False,) * n, (False,) * n, 1.5))
    return sky, vps


def _killed_after_two_viewpoints(tmp_path, house):
    """A corrupt face on the third viewpoint stops slicing at 32x24 after two; the face is then fixed."""
    sky, vps = _scan_files(tmp_path, house)
    out = tmp_path / "views"
    bad = sky / f"{vps[2].image_id}_skybox4_sami.jpg"
    good = bad.read_bytes()
    bad.write_bytes(b"not a jpeg")
    with pytest.raises(Exception, match=bad.name):
        slice_scan(vps, sky, out, "skybox", 32, 24, 60, "png", progress=False)
    assert not out.exists()
    bad.write_bytes(good)
    return sky, vps, out


def test_slice_scan_layout_and_resume(tmp_path, house):
    sky, vps, out = _killed_after_two_viewpoints(tmp_path, house)
    # the rerun keeps the two finished viewpoints and slices only the third
    assert slice_scan(vps, sky, out, "skybox", 32, 24, 60, "png", progress=False) == 1
    for v in vps:
        assert sorted(int(p.stem) for p in (out / v.image_id).glob("*.png")) == list(range(36))
    with Image.open(out / vps[0].image_id / "0.png") as im:
        assert im.size == (32, 24)
    pano = tmp_path / "pano"
    assert stitch_scan(out, pano, 64, 32, 60, "png", progress=False) == 3
    with Image.open(pano / f"{vps[0].image_id}.png") as im:
        assert im.mode == "RGBA" and im.size == (64, 32)


def test_a_staging_folder_of_other_settings_is_not_resumed(tmp_path, house):
    sky, vps, out = _killed_after_two_viewpoints(tmp_path, house)
    # the two viewpoints staged at 32x24 are not resumed at another size; the finished folder has no mark
    assert slice_scan(vps, sky, out, "skybox", 40, 30, 60, "png", progress=False) == 3
    for v in vps:
        with Image.open(out / v.image_id / "0.png") as im:
            assert im.size == (40, 30)
    assert sorted(p.name for p in out.iterdir()) == sorted(v.image_id for v in vps)
    pano = tmp_path / "pano"
    stage = tmp_path / ".pano.partial"
    stage.mkdir()
    (stage / f"{vps[0].image_id}.png").write_bytes(b"left by another run, without a fingerprint")
    assert stitch_scan(out, pano, 64, 32, 60, "png", progress=False) == 3


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "panogenpp.views", *args], capture_output=True, text=True)


@pytest.mark.parametrize("damage", ["missing", "corrupt", "size"])
def test_bad_face_gives_one_line_naming_the_file(tmp_path, house, damage):
    from panogenpp.mp3d import write_connectivity

    sky, vps = _scan_files(tmp_path, house, n=1)
    conn = tmp_path / "c.json"
    write_connectivity(conn, vps)
    face = sky / f"{vps[0].image_id}_skybox2_sami.jpg"
    if damage == "missing":
        face.unlink()
    elif damage == "corrupt":
        face.write_bytes(face.read_bytes()[:50])
    else:
        Image.new("RGB", (31, 32)).save(face)
    run = _cli("--connectivity", str(conn), "--images", str(sky), "--out", str(tmp_path / "v"),
               "--width", "32", "--height", "24", "--format", "png")
    assert run.returncode == 1 and "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and face.name in lines[0], run.stderr


def test_equirect_of_wrong_aspect_ratio(tmp_path, house):
    from panogenpp.mp3d import write_connectivity

    _, vps = _scan_files(tmp_path, house, n=1)
    conn = tmp_path / "c.json"
    write_connectivity(conn, vps)
    eq = tmp_path / "eq"
    eq.mkdir()
    Image.new("RGB", (300, 200)).save(eq / f"{vps[0].image_id}.jpg")
    run = _cli("--connectivity", str(conn), "--images", str(eq), "--out", str(tmp_path / "v"), "--source", "equirect")
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert (len(run.stderr.strip().splitlines()) == 1 and "aspect" in run.stderr
            and f"{vps[0].image_id}.jpg" in run.stderr)


def test_skybox_small_with_bad_shape(tmp_path):
    Image.new("RGB", (500, 100)).save(tmp_path / "p_skybox_small.jpg")
    from panogenpp.errors import PanogenError
    with pytest.raises(PanogenError, match="p_skybox_small.jpg"):
        load_faces(tmp_path, "p", "skybox_small")


@pytest.mark.parametrize("sizes, bad, expected", [
    # face 0 is the odd one: the message names it and the size the other five share
    ([(40, 40)] + [(32, 32)] * 5, 0, "face is 40x40, expected 32x32 like 5 of the 6 faces"),
    # a non-square face among square ones of its height
    ([(32, 32)] * 3 + [(48, 32)] + [(32, 32)] * 2, 3, "face is 48x32, expected 32x32 like 5 of the 6 faces"),
    ([(48, 32)] * 6, 0, "face is 48x32, no face is square"),
])
def test_skybox_face_at_fault_is_named(tmp_path, sizes, bad, expected):
    from panogenpp.errors import PanogenError

    for i, size in enumerate(sizes):
        Image.new("RGB", size).save(tmp_path / f"p_skybox{i}_sami.jpg")
    with pytest.raises(PanogenError) as excinfo:
        load_faces(tmp_path, "p")
    message = str(excinfo.value)
    assert message.startswith(f"{tmp_path / f'p_skybox{bad}_sami.jpg'}: {expected}") and "\n" not in message
