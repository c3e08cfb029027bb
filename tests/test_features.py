"""Feature files in DUET's HDF5 layout and the CLIP encoder path (tiny offline models)."""
import h5py
import numpy as np
import pytest
from PIL import Image

from panogenpp.errors import PanogenError
from panogenpp.features import FeatureReader, merge_shards, write_shard

WORDS = ["a photo of a kitchen with a stove", "a photo of a bedroom with a bed", "a photo of a sofa in a living room",
         "a photo of a bathroom with a toilet and a sink", "a photo of an office with a desk and a chair"]


def save_tiny_clip(out):
    """A super-tiny random CLIPModel folder made by the same builders as models/tiny-clip."""
    import torch

    from panogenpp.diffusion.tiny import train_tokenizer
    from panogenpp.features.pretrain import build_model, build_processor, save_folder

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
    from panogenpp.features.encoders import ClipEncoder

    enc = ClipEncoder(str(tiny_clip / "clip"), batch_size=7)
    f = enc.encode(_views(0))
    assert f.shape == (36, 12) and f.dtype == np.float32 and enc.dim == 12 and enc.logits_dim == 0
    assert np.array_equal(f, ClipEncoder(str(tiny_clip / "clip"), batch_size=7).encode(_views(0)))  # same bytes
    assert np.allclose(f, ClipEncoder(str(tiny_clip / "clip"), batch_size=36).encode(_views(0)), atol=1e-5)
    pre = ClipEncoder(str(tiny_clip / "clip"), pre_projection=True, logits="imagenet", logits_model=str(tiny_clip / "vit"))
    g = pre.encode(_views(0))
    assert g.shape == (36, 24 + 1000) and pre.dim == 1024 and pre.feature_dim == 24 and pre.logits_dim == 1000


def test_zero_shot_logits_are_scaled_cosines_with_the_class_prompts(tiny_clip):
    import torch

    from panogenpp.features.encoders import ClipEncoder, class_prompts, region_classes

    classes = region_classes()
    assert classes[:2] == ["living room", "kitchen"] and "stairs" in classes and "wall" not in classes
    assert len(classes) == 9 + 35 - 4 - 1  # rooms, objects less structure, "stairs" once
    assert len(set(class_prompts(classes))) == len(classes)  # no two columns with the same prompt
    prompts = class_prompts(["stairs", "kitchen", "armchair"])
    assert prompts == ["a photo of a staircase", "a photo of a kitchen", "a photo of an armchair"]
    enc = ClipEncoder(str(tiny_clip / "clip"), logits="zero_shot")
    # the tokenizer really splits the prompts into words (not only begin/end tokens)
    assert len(enc.tokenizer("a photo of a kitchen").input_ids) > 4
    x = _views(3)[:5]
    row = enc.encode(x)
    assert row.shape == (5, 12 + len(classes)) and enc.attrs()["logits_dim"] == len(classes)
    img = torch.nn.functional.normalize(torch.from_numpy(enc.embed_images(x)), dim=-1)
    txt = torch.nn.functional.normalize(enc.encode_text(class_prompts(classes)), dim=-1)
    scale = float(enc.model.logit_scale.exp())
    assert np.allclose(row[:, 12:], scale * (img @ txt.T).numpy(), atol=1e-4)
    assert np.allclose(row[:, :12], enc.embed_images(x), atol=1e-6)  # features first, then the logits


def test_missing_model_and_bad_settings_are_one_clear_error(tmp_path, tiny_clip):
    from transformers import CLIPTokenizer

    from panogenpp.features.encoders import ClipEncoder

    with pytest.raises(PanogenError, match="cannot load"):
        ClipEncoder(str(tmp_path / "nothing"))
    with pytest.raises(PanogenError, match="features.logits_model"):
        ClipEncoder(str(tiny_clip / "clip"), logits="imagenet")
    with pytest.raises(PanogenError, match="features.logits"):
        ClipEncoder(str(tiny_clip / "clip"), logits="soft")
    # a tokenizer saved without its vocabulary turns every word into one unknown token
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(tiny_clip / "clip", bad)
    for f in bad.glob("tokenizer*"):
        f.unlink()
    CLIPTokenizer(model_max_length=16).save_pretrained(bad)
    with pytest.raises(PanogenError, match="special tokens only"):
        ClipEncoder(str(bad), logits="zero_shot")


def test_hdf5_layout_reads_back_as_duet_expects(tiny_clip, tmp_path):
    from panogenpp.features.encoders import ClipEncoder

    enc = ClipEncoder(str(tiny_clip / "clip"), logits="zero_shot")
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
    from panogenpp.features.encoders import ClipEncoder
    from panogenpp.features.extract import encode_scan

    enc = ClipEncoder(str(tiny_clip / "clip"), logits="zero_shot")
    scan_dir = tmp_path / "views" / "scanA"
    pano = {"vpB": _views(5), "vpA": _views(6)}
    for vp, v in pano.items():
        _write_views(scan_dir, vp, v)
    (scan_dir / ".vpC.partial").mkdir()  # a staging folder is not a viewpoint
    vcfg = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    assert encode_scan(enc, scan_dir, "scanA", tmp_path / "s.hdf5", vcfg, progress=False) == 2
    r = FeatureReader(tmp_path / "s.hdf5")
    assert sorted(r.keys()) == ["scanA_vpA", "scanA_vpB"]
    for vp, v in pano.items():
        assert np.array_equal(r.get("scanA", vp), enc.encode(v))
    with h5py.File(tmp_path / "s.hdf5") as f:
        assert dict(f["scanA_vpA"].attrs)["image_w"] == 64 and f["scanA_vpA"].attrs["vfov"] == 60.0

    (scan_dir / "vpA" / "17.png").unlink()
    with pytest.raises(PanogenError, match=r"vpA/17.png: missing") as e:
        encode_scan(enc, scan_dir, "scanA", tmp_path / "t.hdf5", vcfg, progress=False)
    assert "\n" not in str(e.value) and not (tmp_path / "t.hdf5").exists()
    with pytest.raises(PanogenError, match="the config says 80x60"):
        encode_scan(enc, scan_dir, "scanA", tmp_path / "t.hdf5", {**vcfg, "width": 80, "height": 60}, progress=False)
    with pytest.raises(PanogenError, match="views folder missing"):
        encode_scan(enc, tmp_path / "nope", "scanA", tmp_path / "t.hdf5", vcfg, progress=False)


def test_encode_set_merges_its_scans_and_a_killed_job_keeps_finished_scans(tiny_clip, tmp_path, monkeypatch):
    from panogenpp.features import extract
    from panogenpp.features.encoders import ClipEncoder

    enc = ClipEncoder(str(tiny_clip / "clip"), logits="zero_shot")
    vcfg = {"format": "png", "width": 64, "height": 48, "vfov": 60}
    folders = {}
    for i, scan in enumerate(["scanB", "scanA"]):
        folders[scan] = tmp_path / "views" / scan
        _write_views(folders[scan], f"vp{i}", _views(i))
    out = tmp_path / "set.hdf5"
    assert extract.encode_set(enc, folders, out, vcfg, progress=False) == 2
    r = FeatureReader(out)
    assert sorted(r.keys()) == ["scanA_vp1", "scanB_vp0"] and not (tmp_path / ".set.hdf5.partial").exists()
    assert np.array_equal(r.get("scanA", "vp1"), enc.encode(_views(1)))
    reference = out.read_bytes()

    encoded, real = [], extract.encode_scan

    def dies_on_second_scan(encoder, folder, scan, shard, views, progress=True):
        if encoded:
            raise KeyboardInterrupt  # the job is killed inside its second scan
        encoded.append(scan)
        return real(encoder, folder, scan, shard, views, progress)

    monkeypatch.setattr(extract, "encode_scan", dies_on_second_scan)
    with pytest.raises(KeyboardInterrupt):
        extract.encode_set(enc, folders, tmp_path / "again.hdf5", vcfg, progress=False)
    stage = tmp_path / ".again.hdf5.partial"
    kept = (stage / "scanB.hdf5").stat().st_mtime_ns
    assert encoded == ["scanB"] and not (tmp_path / "again.hdf5").exists()
    encoded.clear()
    monkeypatch.setattr(extract, "encode_scan", lambda *a, **k: encoded.append(a[2]) or real(*a, **k))
    extract.encode_set(enc, folders, tmp_path / "again.hdf5", vcfg, progress=False)
    assert encoded == ["scanA"]  # the restarted job encodes only the scan it had not finished
    assert kept and (tmp_path / "again.hdf5").read_bytes() == reference

    (stage / "scanB.hdf5").parent.mkdir()  # staging of a run with other views (another size)
    write_shard(stage / "scanB.hdf5", [("scanB", "vp0", np.zeros((36, enc.dim)))], 80, 60, 60, enc.attrs())
    (stage / ".fingerprint").write_text("another run")
    extract.encode_set(enc, folders, tmp_path / "again.hdf5", vcfg, progress=False)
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


def test_training_captions_lose_their_colour_words_only():
    from panogenpp.features.pretrain import strip_colours

    assert (strip_colours("a photo of a purple sofa in a living room with dark grey walls and a blue tiled floor")
            == "a photo of a sofa in a living room with walls and a tiled floor")
    assert strip_colours("a photo of a kitchen with a stove") == "a photo of a kitchen with a stove"


def test_the_room_term_is_the_zero_shot_cross_entropy_at_the_room_each_caption_names(tiny_clip):
    """caption_rooms reads the one room a caption names ("a staircase" is the stairs; none or two: -1);
    clip_loss's room term is room_weight times the cross-entropy of ClipEncoder's zero-shot room logits
    (the first len(ROOM_TYPES) columns) at those rooms, over the captions that name one."""
    import torch
    import torch.nn.functional as F

    from panogenpp.features.encoders import ClipEncoder, class_prompts
    from panogenpp.features.pretrain import caption_rooms, clip_loss
    from panogenpp.world.layout import ROOM_TYPES

    caps = ["a photo of a stove in a kitchen", "a photo of a corner of a staircase", "a photo of a bedroom",
            "a photo of a corner", "a photo of a bathroom door in a hallway", "a photo of a dining room"]
    rooms = caption_rooms(caps)
    assert rooms.tolist() == [1, 8, 2, -1, -1, 4]
    enc = ClipEncoder(str(tiny_clip / "clip"), logits="zero_shot")
    views = _views(3, 32, 32)[:6]
    px = enc.processor(images=list(views), return_tensors="pt")["pixel_values"]
    tok = enc._tokenizer()(caps, padding=True, truncation=True, return_tensors="pt")
    prompts = enc._tokenizer()(class_prompts(list(ROOM_TYPES)), padding=True, return_tensors="pt")
    args = (enc.model, px, tok.input_ids, tok.attention_mask, torch.from_numpy(rooms),
            (prompts.input_ids, prompts.attention_mask))
    with torch.no_grad():
        base = float(clip_loss(*args[:4]))
        assert float(clip_loss(*args, room_weight=0.0)) == base
        assert float(clip_loss(*args[:4], torch.full((6,), -1), args[5], room_weight=2.0)) == pytest.approx(base)
        logits = torch.from_numpy(enc.encode(views)[:, enc.feature_dim:enc.feature_dim + len(ROOM_TYPES)])
        keep = rooms >= 0
        ce = float(F.cross_entropy(logits[keep], torch.from_numpy(rooms[keep])))
        assert float(clip_loss(*args, room_weight=1.0)) - base == pytest.approx(ce, rel=1e-4)
        assert float(clip_loss(*args, room_weight=2.5)) - base == pytest.approx(2.5 * ce, rel=1e-4)


def test_encoder_pretraining_writes_a_loadable_folder_and_resumes(tmp_path):
    """python -m panogenpp.features.pretrain on a micro config: the folder ClipEncoder loads, its
    metrics, and a rerun that resumes the finished run (same bytes) instead of training again."""
    import json
    from pathlib import Path

    import yaml

    from panogenpp.features import pretrain
    from panogenpp.features.encoders import ClipEncoder

    cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "clip_tiny.yaml").read_text())
    cfg.update(threads=1, work_dir=str(tmp_path / "work"))
    c = cfg["corpus"]
    c.update(cache_dir=str(tmp_path / "corpus"), width=32, height=24, supersample=1, workers=1)
    c["generic"].update(n_images=16, views_per_house=4)
    c["heldout"].update(n_images=4, views_per_house=2)
    cfg["model"].update(image_size=24, patch_size=8, projection_dim=8, vocab_size=300, max_length=16)
    cfg["model"]["vision"].update(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2)
    cfg["model"]["text"].update(hidden_size=16, intermediate_size=32, num_hidden_layers=1, num_attention_heads=2)
    cfg["train"].update(max_steps=3, warmup_steps=1, batch_size=8, room_weight=0.5)
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    args = ["--config", str(tmp_path / "cfg.yaml"), "--out", str(tmp_path / "out")]
    assert pretrain.main(args) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["train"]["steps"] == 3 and m["corpus"]["generic_images"] == 16 and m["heldout_distinct_captions"] >= 1
    enc = ClipEncoder(str(tmp_path / "out"), logits="zero_shot")
    rows = enc.encode(_views(0, 24, 32)[:4])
    assert rows.shape == (4, 8 + enc.logits_dim) and np.isfinite(rows).all()
    weights = (tmp_path / "out" / "model.safetensors").read_bytes()
    assert pretrain.main(args) == 0  # done earlier: the same weights, nothing trained
    assert (tmp_path / "out" / "model.safetensors").read_bytes() == weights
    cfg["train"]["lr"] = 5e-4  # another run's checkpoint is not resumed
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(PanogenError, match="phase.lr"):
        pretrain.main(args)

    # a fine-tune of that folder at patch 4: its tokenizer, the other settings checked against the folder
    cfg["train"]["lr"] = 1e-3
    cfg["model"].update(init_from=str(tmp_path / "out"), patch_size=4)
    cfg["work_dir"] = str(tmp_path / "work4")
    (tmp_path / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    assert pretrain.main(["--config", str(tmp_path / "cfg4.yaml"), "--out", str(tmp_path / "out4")]) == 0
    enc4 = ClipEncoder(str(tmp_path / "out4"), logits="zero_shot")
    assert enc4.model.config.vision_config.patch_size == 4 and enc4.encode(_views(0, 24, 32)[:4]).shape == rows.shape
    assert (tmp_path / "out4" / "tokenizer.json").read_bytes() == (tmp_path / "out" / "tokenizer.json").read_bytes()
    assert json.loads((tmp_path / "out4" / "metrics.json").read_text())["train"]["steps"] == 3
    cfg["model"]["init_from"] = str(tmp_path / "nowhere")
    (tmp_path / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(PanogenError, match="init_from .*nowhere is not a model folder"):
        pretrain.main(["--config", str(tmp_path / "cfg4.yaml"), "--out", str(tmp_path / "out5")])
    cfg["model"]["init_from"] = str(tmp_path / "out")
    cfg["model"]["vision"]["hidden_size"] = 32
    (tmp_path / "cfg4.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(PanogenError, match=r"model.vision.hidden_size: 32 \(the folder's: 16\)"):
        pretrain.main(["--config", str(tmp_path / "cfg4.yaml"), "--out", str(tmp_path / "out5")])


def test_re_cut_patches_embed_a_shrunk_patch_as_the_old_patch(tmp_path):
    """resize_patches (FlexiViT's PI-resize), patch 8 -> 4 on a 32-px input: for a patch x in the range of
    the shrinking map's adjoint (x = B^T z), the new kernel on the shrunk patch B x gives exactly the old
    kernel's embedding of x; the position grid goes from 4x4 to 8x8 with the class position kept, a
    constant grid stays constant, and every other weight is the old model's."""
    import torch
    import torch.nn.functional as F
    from transformers import CLIPModel

    from panogenpp.features.pretrain import resize_patches

    old = CLIPModel.from_pretrained(save_tiny_clip(tmp_path / "c"))
    emb = old.vision_model.embeddings
    with torch.no_grad():
        emb.position_embedding.weight[1:] = emb.position_embedding.weight[1]  # one value per channel
    new = resize_patches(old, 4)
    assert new.config.vision_config.patch_size == 4 and old.config.vision_config.patch_size == 8

    def shrink(v):
        return F.interpolate(v, size=(4, 4), mode="bilinear", antialias=True, align_corners=False)

    z = torch.randn(5, 3, 4, 4, dtype=torch.float64)
    v = torch.zeros(5, 3, 8, 8, dtype=torch.float64, requires_grad=True)
    (x,) = torch.autograd.grad((shrink(v) * z).sum(), v)  # x = B^T z, the adjoint of shrinking
    w_old = emb.patch_embedding.weight.double()
    w_new = new.vision_model.embeddings.patch_embedding.weight.double()
    e_old = F.conv2d(x, w_old, stride=8).flatten(1)
    e_new = F.conv2d(shrink(x), w_new, stride=4).flatten(1)
    assert torch.allclose(e_new, e_old, atol=1e-4 * e_old.abs().max().item()), (e_new - e_old).abs().max()
    r = torch.randn(5, 3, 8, 8, dtype=torch.float64)  # a generic patch is only approximately kept
    assert not torch.allclose(F.conv2d(shrink(r), w_new, stride=4), F.conv2d(r, w_old, stride=8), atol=1e-4)

    pos_old, pos_new = emb.position_embedding.weight, new.vision_model.embeddings.position_embedding.weight
    assert pos_new.shape == (1 + 8 * 8, pos_old.shape[1])
    assert torch.equal(pos_new[0], pos_old[0]) and torch.allclose(pos_new[1:], pos_old[1].expand(64, -1), atol=1e-6)
    sd_old, sd_new = old.state_dict(), new.state_dict()
    same = [k for k in sd_old if "patch_embedding" not in k and "position_" not in k]
    assert len(same) > 20 and all(torch.equal(sd_old[k], sd_new[k]) for k in same)


@pytest.mark.parametrize("center_crop,crops", [(True, 1), (False, 1), (True, 3)])
def test_the_whole_view_reaches_the_encoder_only_without_the_centre_crop(tmp_path, center_crop, crops):
    """build_processor(center_crop=False) squashes the 4:3 view to the square input, and crops 3 reads
    the left, centre and right crops, so a change at its left edge changes the features; CLIP's centre
    crop alone cuts that edge off. Saved and reloaded as ClipEncoder loads a model folder."""
    from transformers import AutoTokenizer, CLIPModel

    from panogenpp.features.encoders import ClipEncoder
    from panogenpp.features.pretrain import build_processor, save_folder

    clip = save_tiny_clip(tmp_path / "a")
    save_folder(tmp_path / "b", CLIPModel.from_pretrained(clip), build_processor(32, center_crop=center_crop),
                AutoTokenizer.from_pretrained(clip))
    enc = ClipEncoder(str(tmp_path / "b"), crops=crops)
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
    from panogenpp.features.encoders import ClipEncoder

    folder = str(tiny_clip / "clip")
    views = _views(5, 32, 48)[:6]
    windows = [ClipEncoder(folder).encode(np.ascontiguousarray(views[:, :, o:o + 32])) for o in (0, 8, 16)]
    three = ClipEncoder(folder, crops=3)
    assert three.attrs()["crops"] == 3 and three.dim == 12
    assert np.allclose(three.encode(views), np.mean(windows, 0), atol=1e-5)
    pre = [ClipEncoder(folder, pre_projection=True).encode(np.ascontiguousarray(views[:, :, o:o + 32]))
           for o in (0, 8, 16)]
    assert np.allclose(ClipEncoder(folder, pre_projection=True, crops=3).encode(views), np.mean(pre, 0), atol=1e-5)
    assert not np.allclose(windows[0], windows[2], atol=1e-3)  # the windows do differ
    square = _views(6, 32, 32)[:4]
    assert np.allclose(three.encode(square), ClipEncoder(folder).encode(square), atol=1e-6)


def test_three_crops_need_a_centre_cropping_processor(tmp_path):
    from transformers import AutoTokenizer, CLIPModel

    from panogenpp.features.encoders import ClipEncoder
    from panogenpp.features.pretrain import build_processor, save_folder

    clip = save_tiny_clip(tmp_path / "a")
    with pytest.raises(PanogenError, match="features.crops: 2"):
        ClipEncoder(str(clip), crops=2)
    save_folder(tmp_path / "b", CLIPModel.from_pretrained(clip), build_processor(32, center_crop=False),
                AutoTokenizer.from_pretrained(clip))
    with pytest.raises(PanogenError, match="features.crops: 3 needs .* set features.crops to 1"):
        ClipEncoder(str(tmp_path / "b"), crops=3)
