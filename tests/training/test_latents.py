"""The latent cache: shapes, statistics, the re-lay-out augmentation, and its errors."""

from __future__ import annotations

import json

import pytest
import torch
from gen_fixtures import GARMENTS, pattern_dataset, tiny_vae

from diffgi.geometry_image import GeometryImage
from diffgi.models.gi_tensor import to_tensor
from diffgi.models.vae import DiffGIVAE
from training import latents


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    data, vae = pattern_dataset(tmp_path_factory), tiny_vae(tmp_path_factory)
    folder = latents.build_cache(data, vae, tmp_path_factory.mktemp("cache") / "c", "train", variants=3, seed=5,
                                 image_size=32, batch=4, progress=False)
    return data, vae, folder, latents.load_cache(folder)


def test_shapes_labels_and_stats(cache):
    data, vae, folder, c = cache
    train = [i for i, g in enumerate(GARMENTS) if g[1] == "train"]
    t = c.tensors
    assert len(c) == 3 * len(train)
    assert t["mean"].shape == t["logvar"].shape == (9, 4, 8, 8) and t["mean"].dtype == torch.float32
    assert t["cond"].shape == (9, 1, 64, 64) and t["cond"].dtype == torch.float16
    assert t["placement"].shape == (9, 3, 64, 64) and t["placement"].dtype == torch.float16
    assert t["image"].shape == (9, 3, 32, 32) and t["image"].dtype == torch.uint8
    assert t["garment"].tolist() == [g for g in train for _ in range(3)]
    assert t["variant"].tolist() == [0, 1, 2] * 3
    # the vocabulary: sorted families of every finished garment, failed ones left out
    assert c.labels == ["skirt", "tee", "trousers"]
    assert [c.labels[i] for i in t["label"].tolist()] == [GARMENTS[g][0] for g in t["garment"].tolist()]
    # statistics: mean and std of the posterior means, per channel
    m = t["mean"].double()
    shift, scale = c.stats()
    assert torch.allclose(shift.view(-1).double(), m.mean(dim=(0, 2, 3)), atol=1e-6)
    assert torch.allclose(scale.view(-1).double(), m.permute(1, 0, 2, 3).reshape(4, -1).std(1, unbiased=False),
                          atol=1e-6)
    meta = json.loads((folder / "cache.json").read_text())
    assert meta["variants"] == 3 and meta["seed"] == 5 and meta["relaid_out"] == 3 and meta["resolution"] == 64
    assert meta["vae"]["config"] == {"layout": "tiny"} and meta["vae"]["sha256"] == latents.file_digest(
        vae / "model.safetensors")


def test_variant_zero_is_the_stored_image_and_the_others_are_relaid_out(cache):
    data, vae, _, c = cache
    t = c.tensors
    x = to_tensor(GeometryImage.load(data / "garments" / "g000000" / "gi.exr"))
    model = DiffGIVAE.from_pretrained(vae).eval()
    with torch.no_grad():
        post = model.encode(x[None])
    assert torch.allclose(t["mean"][0], post.mean[0], atol=1e-5)
    assert torch.allclose(t["logvar"][0], post.logvar[0], atol=1e-5)
    assert torch.equal(t["cond"][0, 0], x[3].half())
    for row in (1, 2):  # the same garment in other layouts: another map, about the same panel area
        assert not torch.equal(t["cond"][row], t["cond"][0])
        area, area0 = (t["cond"][row] > 0).sum(), (t["cond"][0] > 0).sum()
        assert abs(int(area) - int(area0)) < 0.1 * int(area0)
        assert torch.equal(t["image"][row], t["image"][0])  # one surface, one front view
        # the placement map moves with the charts: the same start positions, re-laid out
        for rows in ((0, row),):
            means = [t["placement"][r].float()[:, t["cond"][r, 0] > 0].mean(1) for r in rows]
            assert torch.allclose(means[0], means[1], atol=0.02)
    assert torch.all(t["placement"][0][:, t["cond"][0, 0] <= 0] == 0)
    assert c.meta["placement_missing"] == 0
    assert (t["image"][0] > 0).any() and not torch.equal(t["image"][0], t["image"][3])


def test_rebuild_is_deterministic(cache, tmp_path):
    data, vae, _, c = cache
    again = latents.load_cache(latents.build_cache(data, vae, tmp_path / "c", "train", variants=3, seed=5,
                                                   image_size=32, progress=False))
    assert all(torch.equal(again.tensors[k], v) for k, v in c.tensors.items())
    other = latents.load_cache(latents.build_cache(data, vae, tmp_path / "d", "train", variants=2, seed=6,
                                                   image_size=32, limit=1, progress=False))
    assert len(other) == 2 and other.labels == c.labels


def test_held_out_tags_leave_the_cache(cache, tmp_path, capsys):
    """``held_out``: the garments carrying those tags are not encoded, and the cache records the tags."""
    data, vae, _, c = cache
    out = latents.build_cache(data, vae, tmp_path / "c", "train", variants=1, image_size=16, progress=False,
                              held_out=("tee",))
    kept = latents.load_cache(out)
    train = [i for i, g in enumerate(GARMENTS) if g[1] == "train" and g[0] != "tee"]
    assert kept.tensors["garment"].tolist() == train and kept.meta["held_out"] == ["tee"]
    assert kept.labels == c.labels  # the vocabulary is the whole set's: label ids stay comparable
    assert c.meta["held_out"] == []
    assert latents.main(["--data", str(data), "--vae", str(vae), "--out", str(tmp_path / "d"), "--image-size", "16",
                         "--held-out", "tee, skirt"]) == 2  # nothing left of the train split
    assert "'train' split has no finished garments" in capsys.readouterr().err


def test_without_drapes_there_is_no_augmentation(gi_dataset, tmp_path_factory, tmp_path, capsys):
    out = latents.build_cache(gi_dataset, tiny_vae(tmp_path_factory), tmp_path / "c", "val", variants=2,
                              image_size=16, progress=False)
    assert "2 of 2 garments have no drape.obj + pattern.json" in capsys.readouterr().err
    c = latents.load_cache(out)
    assert len(c) == 2 and c.tensors["variant"].tolist() == [0, 0] and c.labels == ["skirt"]
    assert c.meta["placement_missing"] == 2 and not c.tensors["placement"].any()  # no pattern, no placement


def test_bad_inputs(cache, tmp_path, capsys):
    data, vae, folder, _ = cache
    with pytest.raises(ValueError, match="variants must be at least 1"):
        latents.build_cache(data, vae, tmp_path / "x", variants=0)
    with pytest.raises(FileNotFoundError, match="no manifest.json"):
        latents.build_cache(tmp_path, vae, tmp_path / "x")
    with pytest.raises(ValueError, match="'val' split has no finished garments"):
        latents.build_cache(data, vae, tmp_path / "x", "val")
    with pytest.raises(FileNotFoundError, match="neither a model folder"):
        latents.build_cache(data, tmp_path, tmp_path / "x")
    assert not latents.has_cache(tmp_path / "x")
    with pytest.raises(FileNotFoundError, match="no latents.safetensors"):
        latents.load_cache(tmp_path / "x")
    capsys.readouterr()
    assert latents.main(["--data", str(data), "--vae", str(vae), "--out", str(tmp_path / "y"),
                         "--variants", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("latents: error: variants must be at least 1") and err.count("\n") == 1


def test_family_layout_puts_every_panel_in_its_family_slot(cache, tmp_path):
    from diffgi.garment.family_layout import slots_from_json

    data, vae, _, stored = cache
    folder = latents.build_cache(data, vae, tmp_path / "f", "train", image_size=32, progress=False, layout="family")
    c = latents.load_cache(folder)
    meta = json.loads((folder / "cache.json").read_text())
    assert meta["layout"] == "family" and len(c) == 3
    slots = slots_from_json((folder / latents.FAMILY_LAYOUTS).read_text())
    assert sorted(slots) == ["skirt", "tee", "trousers"]  # from every split, so every cache of the data agrees
    gi = latents._family_gi(data / "garments" / "g000000", GeometryImage.load(data / "garments" / "g000000" /
                                                                                "gi.exr"), slots["skirt"])
    assert gi.meta.px_per_uv == slots["skirt"].px_per_uv
    assert torch.equal(c.tensors["cond"][0, 0], to_tensor(gi)[3].half())  # the re-laid-out garment was encoded
    assert not torch.equal(c.tensors["cond"][0], stored.tensors["cond"][0])
    with pytest.raises(ValueError, match="takes variants = 1"):
        latents.build_cache(data, vae, tmp_path / "g", "train", variants=2, layout="family", progress=False)
    with pytest.raises(ValueError, match="unknown layout 'packed'; choose stored or family"):
        latents.build_cache(data, vae, tmp_path / "g", "train", layout="packed", progress=False)
