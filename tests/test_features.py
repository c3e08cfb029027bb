"""Feature files in DUET's HDF5 layout and the CLIP encoder path (tiny offline models)."""
import h5py
import numpy as np
import pytest
from PIL import Image

from panogenpp.config import load_config
from panogenpp.errors import PanogenError
from panogenpp.features import FeatureReader, merge_shards, write_shard
from panogenpp.features.extract import encoder_from_config

FEATURES = load_config()["features"]  # config.yaml's features section: every setting the encoder reads

WORDS = ["a photo of a kitchen with a stove", "a photo of a bedroom with a bed", "a photo of a sofa in a living room",
         "a photo of a bathroom with a toilet and a sink", "a photo of an office with a desk and a chair"]


def clip_encoder(folder, **settings):
    """The encoder of config.yaml's features section on another model folder, logits none unless given."""
    return encoder_from_config({**FEATURES, "encoder": str(folder), "logits": "none", **settings})


def save_tiny_clip(out):
    """A super-tiny random CLIPModel folder made by the same builders as models/tiny-clip."""
    import torch

    from tools.tiny_sd import train_tokenizer
    from tools.pretrain_clip import build_model, build_processor, save_folder

    tok = train_tokenizer(WORDS * 4, vocab_size=300, max_length=16)
    torch.manual_seed(0)
    mcfg = {"image_size": 32, "patch_size": 8, "projection_dim": 12, "max_length": 16,
            "vision": {"hidden_size": 24, "intermediate_size": 48, "num_hidden_layers": 1, "num_attention_heads": 2},
            "text": {"hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2}}
    save_folder(out, build_model(mcfg, tok), build_processor(32), tok)
    return out


@pytest.fixture(scope="module")
def tiny_clip(tmp_path_factory):
    import torch
    from transformers import ViTConfig, ViTForImageClassification, ViTImageProcessorPil

    out = tmp_path_factory.mktemp("clip")
    save_tiny_clip(out / "clip")
    torch.manual_seed(0)
    vit = ViTForImageClassification(ViTConfig(hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                                              num_attention_heads=2, image_size=32, patch_size=8, num_labels=1000))
    vit.save_pretrained(out / "vit")
    ViTImageProcessorPil(size={"height": 32, "width": 32}).save_pretrained(out / "vit")
    return out


def _views(seed, h=48, w=64):
    return np.random.default_rng(seed).integers(0, 255, (36, h, w, 3)).astype(np.uint8)


def test_clip_encoder_dims_and_determinism(tiny_clip):
    enc = clip_encoder(str(tiny_clip / "clip"), batch_size=7)
    f = enc.encode(_views(0))
    assert f.shape == (36, 12) and f.dtype == np.float32 and enc.dim == 12 and enc.logits_dim == 0
    assert np.array_equal(f, clip_encoder(str(tiny_clip / "clip"), batch_size=7).encode(_views(0)))  # same bytes
    assert np.allclose(f, clip_encoder(str(tiny_clip / "clip"), batch_size=36).encode(_views(0)), atol=1e-5)
    pre = clip_encoder(str(tiny_clip / "clip"), pre_projection=True, logits="imagenet",
                       logits_model=str(tiny_clip / "vit"))
    g = pre.encode(_views(0))
    assert g.shape == (36, 24 + 1000) and pre.dim == 1024 and pre.feature_dim == 24 and pre.logits_dim == 1000


def test_zero_shot_logits_are_scaled_cosines_with_the_class_prompts(tiny_clip):
    import torch

    from panogenpp.features.encoders import class_prompts

    classes = FEATURES["zero_shot_classes"]
    assert list(classes)[:2] == ["living room", "kitchen"] and "stairs" in classes and "wall" not in classes
    assert len(set(class_prompts(classes.values(), "a photo of"))) == len(classes)  # no two columns alike
    assert class_prompts([classes[c] for c in ("stairs", "kitchen", "armchair")], "a photo of") == [
        "a photo of a staircase", "a photo of a kitchen", "a photo of an armchair"]
    enc = clip_encoder(tiny_clip / "clip", logits="zero_shot")
    # the tokenizer really splits the prompts into words (not only begin/end tokens)
    assert len(enc.tokenizer("a photo of a kitchen").input_ids) > 4
    x = _views(3)[:5]
    row = enc.encode(x)
    assert row.shape == (5, 12 + len(classes)) and enc.attrs()["logits_dim"] == len(classes)
    assert enc.attrs()["logits_classes"] == list(classes)
    img = torch.nn.functional.normalize(torch.from_numpy(enc.embed_images(x)), dim=-1)
    txt = torch.nn.functional.normalize(enc.encode_text(class_prompts(classes.values(), "a photo of")), dim=-1)
    scale = float(enc.model.logit_scale.exp())
    assert np.allclose(row[:, 12:], scale * (img @ txt.T).numpy(), atol=1e-4)
    assert np.allclose(row[:, :12], enc.embed_images(x), atol=1e-6)  # features first, then the logits
    with pytest.raises(PanogenError, match="features.zero_shot_classes"):
        clip_encoder(tiny_clip / "clip", logits="zero_shot", zero_shot_classes={})


def test_the_zero_shot_classes_are_the_worlds_vocabulary():
    """config.yaml's zero-shot classes are the embedded world's room types, then its other object
    classes ("stairs" once), each named as the world's captions name it."""
    from panogenpp.captions.world import OBJECT_NOUN, ROOM_NOUN, article
    from panogenpp.world.layout import CLASSES, ROOM_TYPES, STRUCTURE

    world = list(ROOM_TYPES) + [c for c in CLASSES if c not in STRUCTURE and c not in ROOM_TYPES]
    assert list(FEATURES["zero_shot_classes"]) == world and len(world) == 9 + 35 - 4 - 1
    assert list(FEATURES["zero_shot_classes"].values()) == [article(ROOM_NOUN.get(c, OBJECT_NOUN.get(c, c)))
                                                            for c in world]


def test_missing_model_and_bad_settings_are_one_clear_error(tmp_path, tiny_clip):
    from transformers import CLIPTokenizer

    with pytest.raises(PanogenError, match="cannot load"):
        clip_encoder(str(tmp_path / "nothing"))
    with pytest.raises(PanogenError, match="features.logits_model"):
        clip_encoder(str(tiny_clip / "clip"), logits="imagenet")
    with pytest.raises(PanogenError, match="features.logits"):
        clip_encoder(str(tiny_clip / "clip"), logits="soft")
    # a tokenizer saved without its vocabulary turns every word into one unknown token
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(tiny_clip / "clip", bad)
    for f in bad.glob("tokenizer*"):
        f.unlink()
    CLIPTokenizer(model_max_length=16).save_pretrained(bad)
    with pytest.raises(PanogenError, match="special tokens only"):
        clip_encoder(str(bad), logits="zero_shot")


def test_hdf5_layout_reads_back_as_duet_expects(tiny_clip, tmp_path):
    enc = clip_encoder(str(tiny_clip / "clip"), logits="zero_shot")
    views = {("scanA", "vp1"): _views(1), ("scanA", "vp2"): _views(2), ("scanB", "vp3"): _views(3)}
    feats = {k: enc.encode(v) for k, v in views.items()}
    write_shard(tmp_path / "a.h5", [(s, v, feats[(s, v)]) for s, v in feats if s == "scanA"], 640, 480, 60, enc.attrs())
    write_shard(tmp_path / "b.h5", [(s, v, feats[(s, v)]) for s, v in feats if s == "scanB"], 640, 480, 60, enc.attrs())
    assert merge_shards([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "all.hdf5") == 3
    d = 12 + enc.logits_dim
    with h5py.File(tmp_path / "all.hdf5", "r") as f:
        assert sorted(f.keys()) == ["scanA_vp1", "scanA_vp2", "scanB_vp3"]
        ds = f["scanA_vp2"]
        assert ds.shape == (36, d) and ds.dtype == np.float32
        assert dict(ds.attrs) == {"scanId": "scanA", "viewpointId": "vp2", "image_w": 640, "image_h": 480, "vfov": 60.0}
        assert f.attrs["feature_dim"] == 12 and f.attrs["logits_dim"] == enc.logits_dim
        assert f.attrs["encoder"] == str(tiny_clip / "clip") and f.attrs["logits"] == "zero_shot"
        assert f.attrs["encoder_weights"].startswith("sha256:")  # same folder, new weights: a different file
        assert list(f.attrs["logits_classes"])[:2] == ["living room", "kitchen"]
    r = FeatureReader(tmp_path / "all.hdf5")
    for (s, v), x in feats.items():
        got = r.get(s, v)
        assert np.array_equal(got, x)
        # row i is view i: the row of view 5 is the encoding of view 5 alone
        assert np.allclose(got[5], enc.encode(views[(s, v)][5:6])[0], atol=1e-5)
    assert r.dim == d and r.feature_dim == 12 and r.logits_dim == enc.logits_dim and "scanB_vp3" in r
    with pytest.raises(PanogenError, match="scanB_nope"):
        r.get("scanB", "nope")


def test_shards_reject_bad_shapes_duplicate_keys_and_mixed_encoders(tmp_path):
    with pytest.raises(PanogenError, match="expected"):
        write_shard(tmp_path / "x.h5", [("s", "v", np.zeros((35, 4)))], 1, 1, 60)
    with pytest.raises(PanogenError, match=r"expected \(36, 6\)"):  # feature_dim + logits_dim = 6
        write_shard(tmp_path / "x.h5", [("s", "v", np.zeros((36, 4)))], 1, 1, 60, {"feature_dim": 4, "logits_dim": 2})
    assert not (tmp_path / "x.h5").exists()
    write_shard(tmp_path / "a.h5", [("s", "v", np.zeros((36, 4)))], 1, 1, 60, {"encoder": "e1"})
    write_shard(tmp_path / "b.h5", [("s", "v", np.ones((36, 4)))], 1, 1, 60, {"encoder": "e1"})
    write_shard(tmp_path / "c.h5", [("t", "v", np.ones((36, 4)))], 1, 1, 60, {"encoder": "e2"})
    with pytest.raises(PanogenError, match="already"):
        merge_shards([tmp_path / "a.h5", tmp_path / "b.h5"], tmp_path / "m.hdf5")
    with pytest.raises(PanogenError, match="another encoder"):
        merge_shards([tmp_path / "a.h5", tmp_path / "c.h5"], tmp_path / "m.hdf5")
    assert not (tmp_path / "m.hdf5").exists()
    (tmp_path / "junk.hdf5").write_text("not hdf5")
    with pytest.raises(PanogenError, match="junk.hdf5: not a readable HDF5"):
        FeatureReader(tmp_path / "junk.hdf5").keys()


def _write_views(folder, vp, views, fmt="png"):
    (folder / vp).mkdir(parents=True, exist_ok=True)
    for ix, im in enumerate(views):
        Image.fromarray(im).save(folder / vp / f"{ix}.{fmt}")


def test_encode_scan_writes_every_viewpoint_in_view_order(tiny_clip, tmp_path):
    from panogenpp.features.extract import encode_scan

    enc = clip_encoder(str(tiny_clip / "clip"), logits="zero_shot")
    scan_dir = tmp_path / "views" / "scanA"
    pano = {"vpB": _views(5), "vpA": _views(6)}
    for vp, v in pano.items():
        _write_views(scan_dir, vp, v)
    (scan_dir / ".vpC.partial").mkdir()  # a staging folder is not a viewpoint
    vcfg = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    assert encode_scan(enc, scan_dir, "scanA", tmp_path / "s.hdf5", vcfg, None, progress=False) == 2
    r = FeatureReader(tmp_path / "s.hdf5")
    assert sorted(r.keys()) == ["scanA_vpA", "scanA_vpB"]
    for vp, v in pano.items():
        assert np.array_equal(r.get("scanA", vp), enc.encode(v))
    with h5py.File(tmp_path / "s.hdf5") as f:
        assert dict(f["scanA_vpA"].attrs)["image_w"] == 64 and f["scanA_vpA"].attrs["vfov"] == 60.0

    (scan_dir / "vpA" / "17.png").unlink()
    with pytest.raises(PanogenError, match=r"vpA/17.png: missing") as e:
        encode_scan(enc, scan_dir, "scanA", tmp_path / "t.hdf5", vcfg, None, progress=False)
    assert "\n" not in str(e.value) and not (tmp_path / "t.hdf5").exists()
    with pytest.raises(PanogenError, match="the config says 80x60"):
        encode_scan(enc, scan_dir, "scanA", tmp_path / "t.hdf5", {**vcfg, "width": 80, "height": 60}, None,
                    progress=False)
    with pytest.raises(PanogenError, match="views folder missing"):
        encode_scan(enc, tmp_path / "nope", "scanA", tmp_path / "t.hdf5", vcfg, None, progress=False)


def test_a_generated_set_is_encoded_at_its_frame_so_the_crop_sees_the_whole_view(tiny_clip, tmp_path):
    """frame [64, 64] (a generated set's generate.frame, as 640x480 views drawn at 512 x 512): each
    view is resized back to the square frame, whose centre crop is all of it, so a change in the
    outer 4 of 64 columns moves the features, as PanoGen's CLIP saw its square outputs whole; at
    the view's 4:3 size CLIP's centre crop (32 of 43 resized columns) cuts that edge off."""
    from panogenpp.features.extract import encode_scan
    from panogenpp.generation import resize

    enc = clip_encoder(str(tiny_clip / "clip"))
    vcfg = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    views = _views(7)
    edged = views.copy()
    edged[:, :, :4] = 255 - edged[:, :, :4]
    for vp, v in (("vpA", views), ("vpB", edged)):
        _write_views(tmp_path / "scanA", vp, v)
    rows = {}
    for frame in (None, [64, 64]):
        out = tmp_path / f"{frame}.hdf5"
        encode_scan(enc, tmp_path / "scanA", "scanA", out, vcfg, frame, progress=False)
        r = FeatureReader(out)
        rows[str(frame)] = r.get("scanA", "vpA"), r.get("scanA", "vpB")
        assert r.attrs["encoded_at"] == (frame or [64, 48])
        with h5py.File(out) as f:  # DUET's attributes stay the views'
            assert (f["scanA_vpA"].attrs["image_w"], f["scanA_vpA"].attrs["image_h"]) == (64, 48)
    assert np.abs(rows["None"][0] - rows["None"][1]).max() < 1e-6
    assert np.abs(rows["[64, 64]"][0] - rows["[64, 64]"][1]).max() > 1e-4
    assert np.array_equal(rows["[64, 64]"][0], enc.encode(np.stack([resize(v, (64, 64)) for v in views])))


def test_encode_set_merges_its_scans_and_a_killed_job_keeps_finished_scans(tiny_clip, tmp_path, monkeypatch):
    from panogenpp.features import extract
    enc = clip_encoder(str(tiny_clip / "clip"), logits="zero_shot")
    vcfg = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    folders = {}
    for i, scan in enumerate(["scanB", "scanA"]):
        folders[scan] = tmp_path / "views" / scan
        _write_views(folders[scan], f"vp{i}", _views(i))
    out = tmp_path / "set.hdf5"
    assert extract.encode_set(enc, folders, out, vcfg, None, progress=False) == 2
    r = FeatureReader(out)
    assert sorted(r.keys()) == ["scanA_vp1", "scanB_vp0"] and not (tmp_path / ".set.hdf5.partial").exists()
    assert np.array_equal(r.get("scanA", "vp1"), enc.encode(_views(1)))
    reference = out.read_bytes()

    encoded, real = [], extract.encode_scan

    def dies_on_second_scan(encoder, folder, scan, shard, views, frame, progress=True):
        if encoded:
            raise KeyboardInterrupt  # the job is killed inside its second scan
        encoded.append(scan)
        return real(encoder, folder, scan, shard, views, frame, progress)

    monkeypatch.setattr(extract, "encode_scan", dies_on_second_scan)
    with pytest.raises(KeyboardInterrupt):
        extract.encode_set(enc, folders, tmp_path / "again.hdf5", vcfg, None, progress=False)
    stage = tmp_path / ".again.hdf5.partial"
    kept = (stage / "scanB.hdf5").stat().st_mtime_ns
    assert encoded == ["scanB"] and not (tmp_path / "again.hdf5").exists()
    encoded.clear()
    monkeypatch.setattr(extract, "encode_scan", lambda *a, **k: encoded.append(a[2]) or real(*a, **k))
    extract.encode_set(enc, folders, tmp_path / "again.hdf5", vcfg, None, progress=False)
    assert encoded == ["scanA"]  # the restarted job encodes only the scan it had not finished
    assert kept and (tmp_path / "again.hdf5").read_bytes() == reference

    (stage / "scanB.hdf5").parent.mkdir()  # staging of a run with other views (another size)
    write_shard(stage / "scanB.hdf5", [("scanB", "vp0", np.zeros((36, enc.dim)))], 80, 60, 60, enc.attrs())
    (stage / ".fingerprint").write_text("another run")
    extract.encode_set(enc, folders, tmp_path / "again.hdf5", vcfg, None, progress=False)
    assert (tmp_path / "again.hdf5").read_bytes() == reference


def test_weights_fingerprint_changes_with_the_weights_of_the_same_folder(tmp_path):
    from panogenpp.features.encoders import weights_fingerprint

    folder = save_tiny_clip(tmp_path / "clip")
    before = weights_fingerprint(str(folder), None)
    save_tiny_clip(tmp_path / "clip")  # same seed: same bytes
    assert weights_fingerprint(str(folder), None) == before
    data = bytearray((folder / "model.safetensors").read_bytes())
    data[-1] ^= 1  # one bit of one weight
    (folder / "model.safetensors").write_bytes(bytes(data))
    assert weights_fingerprint(str(folder), None) != before


@pytest.mark.parametrize("center_crop,crops", [(True, 1), (False, 1), (True, 3)])
def test_the_whole_view_reaches_the_encoder_only_without_the_centre_crop(tmp_path, center_crop, crops):
    """build_processor(center_crop=False) squashes the 4:3 view to the square input, and crops 3 reads
    the left, centre and right crops, so a change at its left edge changes the features; CLIP's centre
    crop alone cuts that edge off. Saved and reloaded as ClipEncoder loads a model folder."""
    from transformers import AutoTokenizer, CLIPModel

    from tools.pretrain_clip import build_processor, save_folder

    clip = save_tiny_clip(tmp_path / "a")
    save_folder(tmp_path / "b", CLIPModel.from_pretrained(clip), build_processor(32, center_crop=center_crop),
                AutoTokenizer.from_pretrained(clip))
    enc = clip_encoder(str(tmp_path / "b"), crops=crops)
    views = _views(3)  # 48x64: resized to 32x43 and cropped to 32x32 (5 columns cut each side), or squashed
    px = enc.processor(images=list(views[:1]), return_tensors="pt")["pixel_values"]
    assert tuple(px.shape) == (1, 3, 32, 32)
    edged = views.copy()
    edged[:, :, :4] = 255 - edged[:, :, :4]  # the outer 4 of 64 columns
    moved = np.abs(enc.encode(edged) - enc.encode(views)).max()
    if center_crop and crops == 1:
        assert moved < 1e-6
    else:
        assert moved > 1e-4


def test_three_crops_average_the_left_centre_and_right_windows(tiny_clip):
    """crops 3 on a 32x48 view (already at the 32-px shortest edge, so no resampling): the mean of the
    embeddings of its windows at columns 0, 8 and 16, each encoded on its own as a square view; the
    pre-projection features likewise (the projection is linear). A square view has one window."""
    folder = str(tiny_clip / "clip")
    views = _views(5, 32, 48)[:6]
    windows = [clip_encoder(folder).encode(np.ascontiguousarray(views[:, :, o:o + 32])) for o in (0, 8, 16)]
    three = clip_encoder(folder, crops=3)
    assert three.attrs()["crops"] == 3 and three.dim == 12
    assert np.allclose(three.encode(views), np.mean(windows, 0), atol=1e-5)
    pre = [clip_encoder(folder, pre_projection=True).encode(np.ascontiguousarray(views[:, :, o:o + 32]))
           for o in (0, 8, 16)]
    assert np.allclose(clip_encoder(folder, pre_projection=True, crops=3).encode(views), np.mean(pre, 0), atol=1e-5)
    assert not np.allclose(windows[0], windows[2], atol=1e-3)  # the windows do differ
    square = _views(6, 32, 32)[:4]
    assert np.allclose(three.encode(square), clip_encoder(folder).encode(square), atol=1e-6)


def test_three_crops_need_a_centre_cropping_processor(tmp_path):
    from transformers import AutoTokenizer, CLIPModel

    from tools.pretrain_clip import build_processor, save_folder

    clip = save_tiny_clip(tmp_path / "a")
    with pytest.raises(PanogenError, match="features.crops: 2"):
        clip_encoder(str(clip), crops=2)
    save_folder(tmp_path / "b", CLIPModel.from_pretrained(clip), build_processor(32, center_crop=False),
                AutoTokenizer.from_pretrained(clip))
    with pytest.raises(PanogenError, match="features.crops: 3 needs .* set features.crops to 1"):
        clip_encoder(str(tmp_path / "b"), crops=3)


def test_a_feature_file_without_viewpoints_or_with_a_nan_row_is_one_line(tmp_path):
    import h5py

    with h5py.File(tmp_path / "none.hdf5", "w") as f:
        f.attrs["encoder"] = "e1"
    with pytest.raises(PanogenError, match=r"none.hdf5: no viewpoints \(an HDF5 file without features\)"):
        FeatureReader(tmp_path / "none.hdf5").dim
    rows = np.ones((36, 4), np.float32)
    rows[7, 2] = np.nan  # one value spoils view 7
    write_shard(tmp_path / "nan.hdf5", [("s", "v", np.ones((36, 4))), ("s", "w", rows)], 1, 1, 60)
    r = FeatureReader(tmp_path / "nan.hdf5")
    assert r.get("s", "v").sum() == 144
    with pytest.raises(PanogenError) as e:
        r.get("s", "w")
    assert str(e.value).startswith(f"{tmp_path / 'nan.hdf5'}: features of s_w: row 7 (a view) holds a NaN")
