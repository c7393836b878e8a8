"""The pipelines of garments without a pattern (label, image) on tiny random models: determinism, folders, the
image DiT's own encoder, labels the model never trained on, and charts named after the panels of the class."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from helpers import perturbed

from diffgi.models.dit import ImageDiT, LabelDiT
from diffgi.models.vae import DiffGIVAE
from diffgi.panel_names import PanelAtlas, PanelPlace
from diffgi.pipeline import ImagePipeline, LabelPipeline, PipelineConfig

LABELS = ("dress", "skirt", "tee")


def _label_pipe(**config) -> LabelPipeline:
    torch.manual_seed(0)
    gen = perturbed(LabelDiT(num_classes=3, hidden_size=32, depth=1, num_heads=2), std=0.05)
    return LabelPipeline(DiffGIVAE("tiny"), gen, PipelineConfig(task="label", steps=2, guidance=2.0, labels=LABELS,
                                                                **config))


def _own_image_pipe() -> ImagePipeline:
    torch.manual_seed(0)
    gen = perturbed(ImageDiT(cond_dim=16, hidden_size=32, depth=1, num_heads=2,
                             encoder={"image_size": 32, "widths": [4, 8, 8, 16]}), std=0.05)
    return ImagePipeline(DiffGIVAE("tiny"), gen, PipelineConfig(task="image", steps=2, guidance=1.5))


def test_label_pipeline(tmp_path):
    pipe = _label_pipe()
    a = pipe("skirt", seed=1, weld_tolerance=0.0)
    pipe.save_pretrained(tmp_path / "l")
    b = LabelPipeline.from_pretrained(tmp_path / "l")("skirt", seed=1, weld_tolerance=0.0)
    assert torch.equal(a.latent, b.latent) and np.array_equal(a.mesh.verts_v3, b.mesh.verts_v3)
    assert not torch.equal(a.latent, pipe("tee", seed=1, weld_tolerance=0.0).latent)
    with pytest.raises(ValueError, match="unknown label 'coat'"):
        pipe("coat")


def test_a_label_the_model_never_trained_on_is_refused(tmp_path):
    pipe = _label_pipe(untrained=("dress",))
    with pytest.raises(ValueError, match=r"not trained on 'dress' \(held out\); choose one of skirt, tee"):
        pipe("dress")
    with pytest.raises(ValueError, match="known labels: skirt, tee$"):
        pipe("coat")
    pipe.save_pretrained(tmp_path / "l")
    assert LabelPipeline.from_pretrained(tmp_path / "l").config.untrained == ("dress",)
    with pytest.raises(ValueError, match="not in labels"):
        PipelineConfig(task="label", labels=LABELS, untrained=("coat",))


def test_charts_are_named_after_the_panels_of_the_class(tmp_path):
    pipe = _label_pipe()
    plain = pipe("skirt", seed=1, weld_tolerance=0.0)
    assert all(name.startswith("chart_") for name in plain.mesh.group_names)
    # an atlas whose skirt panels sit where the two largest charts of this sample are
    from scipy import ndimage

    from diffgi.panel_names import chart_centers

    gi = plain.gi
    centers, shares = chart_centers(gi.position, gi.chart, len(gi.meta.charts))
    first, second = np.argsort(shares)[::-1][:2]
    places = (PanelPlace("front", tuple(centers[first]), 0.5, 1.0),
              PanelPlace("back", tuple(centers[second]), 0.5, 1.0))
    pipe.atlas = PanelAtlas({"skirt": places})
    named = pipe("skirt", seed=1, weld_tolerance=0.0)
    assert np.array_equal(named.mesh.verts_v3, plain.mesh.verts_v3)  # the same garment, named
    assert named.gi.meta.charts[first].name == "front" and named.gi.meta.charts[second].name == "back"
    assert {"front", "back"} <= set(named.mesh.group_names)
    assert ndimage.label(gi.tsdf > 0)[1] == len(named.gi.meta.charts)
    pipe.save_pretrained(tmp_path / "l")
    assert (tmp_path / "l" / "panels.json").is_file()
    back = LabelPipeline.from_pretrained(tmp_path / "l")
    assert back.atlas == PanelAtlas.from_json(pipe.atlas.to_json())  # centres kept to 0.1 mm
    assert back("skirt", seed=1, weld_tolerance=0.0).gi.meta.charts[first].name == "front"


def test_tries_keep_the_first_sample_that_fits_the_regions_of_its_class(monkeypatch, tmp_path):
    import diffgi.wholeness as wholeness
    from diffgi.garment_regions import GarmentRegions, surface_samples

    real = wholeness.wholeness_of
    monkeypatch.setattr(wholeness, "wholeness_of", lambda mesh, *a, **k: dataclasses.replace(
        real(mesh, *a, **k), pieces=1, stray_share=0.0, folds=0.0, spread=1.0, layered=0.0))  # every sample whole
    pipe = _label_pipe()
    one = pipe("skirt", seed=5)
    assert one.garment_class == "skirt" and pipe.fit_of(one) is None and pipe.is_garment(one)  # no regions: whole
    points = surface_samples(one.mesh.verts_v3, one.mesh.faces_f3)[0]  # (a tiny random VAE's cloth is a scatter)
    pipe.regions = GarmentRegions.build([("skirt", points), ("tee", points + [0.0, 0.0, 1.0])])
    fit = pipe.fit_of(one)
    assert fit.label == "skirt" and fit.fits and pipe.is_garment(one)
    kept = pipe("skirt", seed=5, tries=3)
    assert kept.timings["tries"] == 1 and kept.gi.meta.source == "label:skirt (seed 5, try 1 of 3)"
    away = pipe("tee", seed=5, tries=3)  # the tee's cloth lies a metre in front: no sample fits it
    assert pipe.fit_of(away).outside > 0.9 and not pipe.is_garment(away) and pipe.faults(one) == []
    assert [f for f in pipe.faults(away) if f.startswith("not shaped like a tee (")]
    assert pipe.verdict(one) == "whole garment" and pipe.verdict(away) == "not shaped like a tee"
    from diffgi.free_pipelines import garment_faults

    legs = GarmentRegions.build([("trousers", points + [0.0, 0.0, 1.0])])
    assert garment_faults(dataclasses.replace(one, garment_class="trousers"), legs)[0].startswith(
        "not shaped like trousers (100% of the cloth where trousers' never lies")
    gowns = GarmentRegions.build([("dress", points + [0.0, 0.0, 1.0])])
    assert garment_faults(dataclasses.replace(one, garment_class="dress"), gowns)[0].startswith(
        "not shaped like a dress (100% of the cloth where a dress's never lies")
    assert away.timings["tries"] == 3 and away.gi.meta.source == "label:tee (seed 5, none of 3 whole)"
    pipe.save_pretrained(tmp_path / "l")
    back = LabelPipeline.from_pretrained(tmp_path / "l")
    assert sorted(back.regions.classes) == ["skirt", "tee"] and back.fit_of(one) == fit


def test_image_pipeline_on_dino_tokens(tmp_path):
    pytest.importorskip("transformers")
    from diffgi.models.conditioning import DinoEncoder

    torch.manual_seed(0)
    dino = DinoEncoder.from_config({"hidden_size": 32, "num_hidden_layers": 1, "num_attention_heads": 2,
                                    "intermediate_size": 64, "patch_size": 8, "image_size": 32})
    gen = perturbed(ImageDiT(cond_dim=32, hidden_size=32, depth=1, num_heads=2), std=0.05)
    pipe = ImagePipeline(DiffGIVAE("tiny"), gen, PipelineConfig(task="image", steps=2, guidance=1.5), dino)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (40, 48, 3), dtype=np.uint8)
    a = pipe(image, seed=2, weld_tolerance=0.0)
    pipe.save_pretrained(tmp_path / "i")
    assert sorted(p.name for p in (tmp_path / "i").iterdir()) == ["dino", "generator", "pipeline.json", "vae"]
    b = ImagePipeline.from_pretrained(tmp_path / "i")(image, seed=2, weld_tolerance=0.0)
    assert torch.equal(a.latent, b.latent) and np.array_equal(a.mesh.verts_v3, b.mesh.verts_v3)
    other = pipe(255 - image, seed=2, weld_tolerance=0.0)
    assert not torch.equal(a.latent, other.latent)  # the image conditions the garment
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        pipe(image[..., :1])
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        pipe(image.astype(np.float32))
    with pytest.raises(ValueError, match="not both or neither"):
        ImagePipeline(DiffGIVAE("tiny"), gen, pipe.config)


def test_image_pipeline_with_its_own_encoder_ships_without_dino(tmp_path):
    pipe = _own_image_pipe()
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (40, 48, 3), dtype=np.uint8)
    a = pipe(image, seed=2, weld_tolerance=0.0)
    pipe.save_pretrained(tmp_path / "i", generator_dtype=torch.float16)
    assert sorted(p.name for p in (tmp_path / "i").iterdir()) == ["generator", "pipeline.json", "vae"]
    back = ImagePipeline.from_pretrained(tmp_path / "i")
    assert back.encoder is None and back.generator.encoder.pos.dtype == torch.float32
    b = back(image, seed=2, weld_tolerance=0.0)
    assert torch.allclose(a.latent, b.latent, atol=0.05)  # float16 weights
    assert not torch.equal(a.latent, pipe(255 - image, seed=2, weld_tolerance=0.0).latent)
    with pytest.raises(ValueError, match="not both or neither"):
        ImagePipeline(DiffGIVAE("tiny"), pipe.generator, pipe.config, object())


def test_a_free_garment_is_finished_toward_its_canvas_lengths():
    from diffgi.wholeness import area_spread

    plain = _label_pipe()("skirt", seed=1)
    done = _label_pipe(smooth=10, relax=10)("skirt", seed=1)
    assert np.array_equal(done.gi.position, plain.gi.position)  # the decoded geometry image is the model's own
    assert np.array_equal(done.mesh.faces_f3, plain.mesh.faces_f3) and done.mesh.group_names == plain.mesh.group_names
    assert not np.allclose(done.mesh.verts_v3, plain.mesh.verts_v3)
    assert area_spread(done.mesh.verts_v3, done.mesh.faces_f3) < \
        area_spread(plain.mesh.verts_v3, plain.mesh.faces_f3)  # evener faces
    assert {"smooth", "relax"} <= set(done.timings)


def test_tries_keep_the_first_whole_sample(monkeypatch):
    import diffgi.wholeness as wholeness

    pipe = _label_pipe()
    one = pipe("skirt", seed=5)
    assert "tries" not in one.timings and one.gi.meta.source == "label:skirt"
    calls = []
    real = wholeness.wholeness_of

    def second_is_whole(mesh, *a, **k):
        calls.append(mesh)
        w = real(mesh, *a, **k)
        return dataclasses.replace(w, pieces=1, stray_share=0.0, folds=0.0, spread=1.0, layered=0.0) \
            if len(calls) == 2 else dataclasses.replace(w, pieces=3)

    monkeypatch.setattr(wholeness, "wholeness_of", second_is_whole)
    kept = pipe("skirt", seed=4, tries=4)
    assert kept.timings["tries"] == 2 and len(calls) == 2
    assert np.array_equal(kept.mesh.verts_v3, one.mesh.verts_v3)  # seed 4 + 1
    assert kept.gi.meta.source == "label:skirt (seed 5, try 2 of 4)"
    calls.clear()
    monkeypatch.setattr(wholeness, "wholeness_of", lambda mesh, *a, **k: dataclasses.replace(real(mesh), pieces=2))
    first = _label_pipe(tries=3)("skirt", seed=4)
    assert first.timings["tries"] == 3 and first.gi.meta.source == "label:skirt (seed 4, none of 3 whole)"
    assert np.array_equal(first.mesh.verts_v3, pipe("skirt", seed=4, tries=1).mesh.verts_v3)  # the seed asked for
    with pytest.raises(ValueError, match="tries must be at least 1"):
        pipe("skirt", tries=0)
    with pytest.raises(ValueError, match="tries must be at least 1"):
        PipelineConfig(task="label", labels=LABELS, tries=0)
