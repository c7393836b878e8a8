"""The image generator with its own encoder, from training to a scored, named, pictured pipeline (tiny models on
five flat garments): export in float16 with the untrained labels, the panel atlas, free_eval, the grid, examples."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from gen_fixtures import GARMENTS, gen_args, pattern_dataset, tiny_vae
from safetensors import safe_open

from training import example_images, export_pipeline, free_eval, panel_atlas, train_generator

pytest.importorskip("tensorboard")

CONV = ["model.encoder='conv'", "model.encoder_widths=[4, 8, 8, 16]", "model.dino_tiny=false",
        "train.photo=0.5"]


@pytest.fixture(scope="module")
def pipelines(tmp_path_factory):
    data, vae = pattern_dataset(tmp_path_factory), tiny_vae(tmp_path_factory)
    root = tmp_path_factory.mktemp("free_runs")
    cache = root / "cache"
    assert train_generator.main(gen_args("label", data, root / "label", cache, f"data.vae='{vae}'")) == 0
    assert train_generator.main(gen_args("image", data, root / "image", cache, *CONV)) == 0
    out = {}
    for task in ("label", "image"):
        assert export_pipeline.main([str(root / task), str(root / "p" / task), "--steps", "2", "--guidance", "1.5",
                                     "--shared-vae", str(root / "p" / "vae"), "--half", "--tries", "2"]) == 0
        out[task] = root / "p" / task
    return data, out


def test_an_image_generator_with_its_own_encoder_exports_without_dino_in_float16(pipelines):
    data, out = pipelines
    info = json.loads(next((out["image"].parent.parent / "image" / "checkpoints").iterdir()).joinpath(
        "generator.json").read_text())
    assert info["encoder"] == "conv" and info["dino"] is None
    assert sorted(p.name for p in out["image"].iterdir()) == ["generator", "pipeline.json"]
    with safe_open(str(out["image"] / "generator" / "model.safetensors"), framework="pt") as f:
        dtypes = {str(f.get_tensor(k).dtype) for k in f.keys()}
    assert dtypes == {"torch.float16"}
    config = json.loads((out["label"] / "pipeline.json").read_text())
    assert config["labels"] == ["skirt", "tee", "trousers"]
    assert config["untrained"] == ["trousers"]  # no trousers among the training garments
    assert config["tries"] == 2


def test_the_panel_atlas_names_the_panels_of_each_trained_class(pipelines, capsys):
    data, out = pipelines
    assert panel_atlas.main([str(out["label"]), "--data", str(data)]) == 0
    assert "regions of 2 classes on a" in capsys.readouterr().out
    atlas = json.loads((out["label"] / "panels.json").read_text())["classes"]
    assert sorted(atlas) == ["skirt", "tee"]
    assert {p["name"] for p in atlas["tee"]} >= {"front", "back"} and all(0 < p["seen"] <= 1 for p in atlas["skirt"])
    from diffgi.dms import extract
    from diffgi.geometry_image import GeometryImage
    from diffgi.pipeline import LabelPipeline

    pipe = LabelPipeline.from_pretrained(out["label"])
    assert sorted(pipe.regions.classes) == ["skirt", "tee"]
    for i, (family, split, _) in enumerate(GARMENTS):  # every training garment fits its own class
        if split == "train":
            gi = GeometryImage.load(data / "garments" / f"g{i:06d}" / "gi.exr")
            m = extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position), torch.from_numpy(gi.chart))
            assert pipe.regions.fit(family, m.verts_v3.double().numpy(), m.faces_f3.numpy()).outside <= 0.1
    result = pipe("skirt", seed=0)
    assert set(result.gi.meta.chart_names) & {p["name"] for p in atlas["skirt"]} or \
        all(n.startswith("chart_") for n in result.gi.meta.chart_names)  # named only when near a panel
    capsys.readouterr()
    assert panel_atlas.main([str(data), "--data", str(data)]) == 2
    err = capsys.readouterr().err
    assert "no pipeline.json" in err and err.count("\n") == 1


def test_free_eval_scores_image_to_3d_and_label_samples(pipelines, tmp_path, capsys):
    data, out = pipelines
    assert panel_atlas.main([str(out["image"]), "--data", str(data)]) == 0
    capsys.readouterr()
    assert free_eval.main(["image", str(out["image"]), "--data", str(data), "--samples", "2000",
                           "--json", str(tmp_path / "rows.json"), "--out", str(tmp_path / "t.md")]) == 0
    text = capsys.readouterr().out
    assert ("| Garments | garments | CD (1e-3) | F1 | HD | BCD | garment | fits | outside | missed | whole | pieces | "
            "stray | folds | spread | layered |") in text
    assert "| all (test) | 2 |" in text and "| ground truth (test) | - |" in text
    rows = json.loads((tmp_path / "rows.json").read_text())
    assert [r["family"] for r in rows] == ["skirt", "trousers"] and (tmp_path / "t.md").read_text().startswith("|")
    assert all(r["truth whole"] in (0.0, 1.0) for r in rows)
    assert all(r["fits"] in (0.0, 1.0) and r["garment"] <= r["whole"] for r in rows if r["class"] in ("skirt", "tee"))
    truth = {r["family"]: r["truth fits"] for r in rows}
    assert truth["skirt"] in (0.0, 1.0) and math.isnan(truth["trousers"])  # trousers: a class the regions lack
    assert free_eval.main(["image", str(out["image"]), "--data", str(data), "--samples", "2000", "--photo",
                           "--limit", "1"]) == 0
    assert "| all (test) | 1 |" in capsys.readouterr().out
    assert free_eval.main(["label", str(out["label"]), "--data", str(data), "--per-class", "1", "--samples",
                           "2000"]) == 0
    text = capsys.readouterr().out
    assert "| skirt | 1 |" in text and "| tee | 1 |" in text and "| trousers |" not in text and "| all | 2 |" in text
    from diffgi.models.unet import unet_from_preset
    from diffgi.models.vae import DiffGIVAE
    from diffgi.pipeline import DrapePipeline, PipelineConfig

    torch.manual_seed(0)
    DrapePipeline(DiffGIVAE("tiny"), unet_from_preset("UNet-Test"), PipelineConfig("occupancy", steps=1)) \
        .save_pretrained(tmp_path / "drape")
    assert free_eval.main(["label", str(out["label"]), "--data", str(data), "--per-class", "1", "--samples", "2000",
                           "--by-pattern", str(tmp_path / "drape"), "--json", str(tmp_path / "p.json")]) == 0
    text = capsys.readouterr().out
    assert "| skirt | 1 |" in text and "| tee |" not in text  # a tee is not a design family
    row = json.loads((tmp_path / "p.json").read_text())[0]
    assert row["label"] == "skirt" and row["fits"] in (0.0, 1.0)  # judged by the label pipeline's regions
    assert free_eval.main(["label", str(out["label"]), "--data", str(tmp_path), "--per-class", "1"]) == 2
    assert "no manifest.json" in capsys.readouterr().err


def test_front_views_as_training_rendered_them(pipelines):
    from diffgi.geometry_image import GeometryImage

    data, _ = pipelines
    gi = GeometryImage.load(next((data / "garments").iterdir()) / "gi.exr")
    normals = free_eval.front_view(gi, 32, False, 0)
    photo = free_eval.front_view(gi, 32, True, 0)
    assert normals.shape == photo.shape == (32, 32, 3) and normals.dtype == photo.dtype == np.uint8
    seen = normals.any(axis=2)
    assert 0 < seen.mean() < 1 and (photo[~seen] == photo[~seen][0]).all()  # one backdrop grey around the cloth
    assert np.array_equal(free_eval.front_view(gi, 32, True, 0), photo)  # the look is seeded


def test_the_image_grid_and_the_example_views(pipelines, tmp_path):
    pytest.importorskip("pyvista")
    from training import image_grid

    data, out = pipelines
    assert image_grid.main([str(out["image"]), "--data", str(data), "--count", "1", "--out",
                            str(tmp_path / "g.png")]) == 0
    import OpenImageIO as oiio

    spec = oiio.ImageBuf(str(tmp_path / "g.png")).spec()
    assert (spec.width, spec.height) == (5 * image_grid.CELL_W, image_grid.CELL_H)
    paths = example_images.write_examples(tmp_path / "ex", data, 32, examples=(("skirt", False, "a.png"),
                                                                               ("trousers", True, "b.png")))
    assert [p.name for p in paths] == ["a.png", "b.png"] and "trousers of the test split" in \
        (tmp_path / "ex" / "README.md").read_text()
    with pytest.raises(ValueError, match="no dress in the 'test' split"):
        example_images.write_examples(tmp_path / "ex", data, 32, examples=(("dress", False, "c.png"),))
