"""Learned drapes against physics drapes: vertex error, seam gaps, ``evaluate --task drape``, the pictures."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from gen_fixtures import pattern_dataset, tiny_drape_pipeline

from diffgi.garment.io.native import load_pattern
from diffgi.garment.layout import flat_mesh
from diffgi.models.unet import unet_from_preset
from diffgi.models.vae import DiffGIVAE
from diffgi.obj_io import read_obj
from diffgi.pipeline import DrapePipeline, PipelineConfig
from training import drape_eval, drape_pictures, evaluate

RES = 64  # a 64^2 pipeline keeps the meshes small (~2-3K vertices)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return pattern_dataset(tmp_path_factory)


@pytest.fixture(scope="module")
def pipe_folder(tmp_path_factory):
    return tiny_drape_pipeline(tmp_path_factory, RES)


@pytest.fixture(scope="module")
def garment(data):
    folder = data / "garments" / "g000004"  # trousers: four panels, six seams
    return load_pattern(folder / "pattern.json"), read_obj(folder / "drape.obj")


def test_vertex_error_is_zero_against_itself_and_the_shift_against_a_shifted_copy(garment):
    _, physics = garment
    assert np.nanmax(drape_eval.vertex_error(physics, physics)) < 1e-9
    shift = np.array([0.006, -0.008, 0.0])  # 1 cm
    err = drape_eval.vertex_error(replace(physics, verts_v3=physics.verts_v3 + shift), physics)
    assert err.shape == (len(physics.verts_v3),)
    np.testing.assert_allclose(err, 0.01, atol=1e-9)
    shifted = replace(physics, verts_v3=physics.verts_v3 + shift)
    assert drape_eval.panel_shift(shifted, physics) == pytest.approx((0.01, 0.0), abs=1e-9)
    # one panel shifted, the others jittered: the shift is the one panel's share, the rest the jitter's
    moved = physics.verts_v3.copy()
    front = np.unique(physics.faces_f3[physics.face_groups_f == 0])
    rest = np.setdiff1d(np.arange(len(moved)), front)
    moved[front] += [0.0, 0.05, 0.0]
    rng = np.random.default_rng(0)
    moved[rest] += rng.normal(0, 0.002, (len(rest), 3))
    shift_m, rest_m = drape_eval.panel_shift(replace(physics, verts_v3=moved), physics)
    assert 0.05 / len(physics.group_names) * 0.5 < shift_m < 0.05 and 0.0005 < rest_m < 0.004


def test_vertex_error_matches_the_same_pattern_point_across_triangulations(garment):
    pattern, _ = garment
    coarse, fine = flat_mesh(pattern, max_area=30.0), flat_mesh(pattern, max_area=3.0)
    # flat panels are affine in the pattern point: any triangulation interpolates them exactly,
    # while the nearest *vertex* of the coarse mesh is centimetres away
    err = drape_eval.vertex_error(fine, coarse)
    assert err.max() < 1e-6
    from scipy.spatial import cKDTree

    assert cKDTree(coarse.verts_v3).query(fine.verts_v3)[0].max() > 0.01
    # a panel name the reference lacks is an error that names it
    with pytest.raises(ValueError, match="left_f"):
        drape_eval.vertex_error(fine, replace(coarse, group_names=["a", "b", "c", "d"]))


def test_seam_gap_after_is_zero_welded_and_the_gap_unwelded(pipe_folder, garment):
    pattern, physics = garment
    pipe = DrapePipeline.from_pretrained(pipe_folder)
    welded, open_ = pipe(pattern, seed=1), pipe(pattern, seed=1, weld=False)
    assert np.array_equal(drape_eval.seam_gap_after(welded.mesh, pattern), np.zeros(len(pattern.seams)))
    gap = drape_eval.seam_gap_after(open_.mesh, pattern)
    # the unwelded mesh measures what the pipeline measured before welding (its own, independent chains)
    np.testing.assert_allclose(gap, welded.seam_gap, rtol=0.1)
    row = drape_eval.score_drape(welded, physics, pattern, samples=2000)
    assert set(row) | {"plausible"} == set(drape_eval.COLUMNS) and row["seam gap after (mm)"] == 0.0
    assert row["seam gap before (mm)"] == pytest.approx(welded.seam_gap.max() * 1e3)


def test_evaluate_task_drape_prints_the_table(pipe_folder, data, tmp_path, capsys):
    out = tmp_path / "drape.md"
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--split", "test",
                        "--samples", "2000", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0 and out.read_text().strip() == text.strip()
    header = text.splitlines()[0]
    assert all(c in header for c in drape_eval.COLUMNS)
    cells = [c.strip() for c in text.splitlines()[2].split("|")[1:-1]]
    row = dict(zip(["name", *drape_eval.COLUMNS], cells, strict=True))
    assert "2 garments" in row["name"] and row["seam gap after (mm)"] == "0.000"
    assert float(row["vertex error (cm)"]) > 1.5 and "NOT met" in text  # random weights miss the target


def test_evaluate_task_drape_can_average_samples(pipe_folder, data, capsys):
    """``--ensemble k`` scores the pipeline with ``PipelineConfig.ensemble = k`` (a different garment)."""
    one, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False)
    two, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False, ensemble=2)
    assert one["garments"] == two["garments"] == 2 and one["vertex error (cm)"] != two["vertex error (cm)"]
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--ensemble", "2",
                        "--samples", "2000"])
    assert rc == 0 and "mean of 2 samples" in capsys.readouterr().out
    assert evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--ensemble", "0"]) == 2
    assert "--ensemble must be at least 1" in capsys.readouterr().err


def test_evaluate_task_drape_can_relax(pipe_folder, data, capsys):
    """``--relax n`` scores the pipeline with ``PipelineConfig.relax = n``: the same garment, relaxed."""
    plain, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False)
    relaxed, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False, relax=4)
    assert plain["garments"] == relaxed["garments"] == 2
    assert relaxed["vertex error (cm)"] != plain["vertex error (cm)"]
    assert relaxed["seam gap after (mm)"] == 0.0  # welded seams stay welded
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--relax", "4", "--samples", "2000"])
    assert rc == 0 and "4 relax steps" in capsys.readouterr().out
    assert evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--relax", "-1"]) == 2
    assert "--relax must be >= 0" in capsys.readouterr().err
    rounds, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False, relax=4,
                                          relax_rounds=2)
    assert rounds["vertex error (cm)"] != relaxed["vertex error (cm)"]  # a push-out between the two rounds
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--relax", "4", "--relax-rounds",
                        "2", "--samples", "2000"])
    assert rc == 0 and "4 relax steps in 2 rounds" in capsys.readouterr().out
    assert evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--relax-rounds", "0"]) == 2
    assert "--relax-rounds must be at least 1" in capsys.readouterr().err


def test_evaluate_task_drape_at_a_coarser_mesh(pipe_folder, data, capsys):
    """``--mesh-resolution r``: the drapes' meshes extracted at ``r`` (the app's preview), scored as any other."""
    r = DrapePipeline.from_pretrained(pipe_folder).config.resolution
    full, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False)
    coarse, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False,
                                          mesh_resolution=r // 2)
    assert coarse["garments"] == full["garments"] == 2
    assert coarse["vertex error (cm)"] != full["vertex error (cm)"]
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--mesh-resolution", str(r // 2),
                        "--samples", "2000"])
    assert rc == 0 and f"mesh at {r // 2} px" in capsys.readouterr().out
    assert evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--mesh-resolution", "7"]) == 2
    assert "mesh_resolution must be" in capsys.readouterr().err


def test_evaluate_task_drape_by_the_preview_decoder(pipe_folder, data, capsys, tmp_path):
    """``--preview-decode``: decoded by the folder's preview decoder, meshed at its resolution; refused without one."""
    from diffgi.models.preview_decoder import PreviewDecoder

    assert evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--preview-decode"]) == 2
    assert "no preview decoder" in capsys.readouterr().err
    pipe = DrapePipeline.from_pretrained(pipe_folder, runtime="torch")
    torch.manual_seed(0)
    pipe.preview = PreviewDecoder([8, 8, 16], groups=4)
    pipe.save_pretrained(tmp_path / "with_preview")
    r = pipe.config.resolution
    coarse, _ = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False,
                                          mesh_resolution=r // 2)
    quick, _ = drape_eval.evaluate_drape(tmp_path / "with_preview", data, "test", samples=2000, progress=False,
                                         preview_decode=True)
    assert quick["garments"] == coarse["garments"] == 2
    assert quick["vertex error (cm)"] != coarse["vertex error (cm)"]  # another decoder's positions, same mesh size
    rc = evaluate.main(["--task", "drape", str(tmp_path / "with_preview"), "--data", str(data), "--preview-decode",
                        "--samples", "2000"])
    assert rc == 0 and "the preview decoder" in capsys.readouterr().out


def test_encoded_drapes_score_the_vae_alone(pipe_folder, data, capsys):
    """``--encoded``: the physics drape's own geometry image goes through the VAE, no sampling."""
    pipe = DrapePipeline.from_pretrained(pipe_folder)
    folder = data / "garments" / "g000004"
    pattern = load_pattern(folder / "pattern.json")
    a, b = (drape_eval.encoded_drape(pipe, folder, pattern, seed) for seed in (0, 7))
    assert torch.equal(a.latent, b.latent) and np.array_equal(a.mesh.verts_v3, b.mesh.verts_v3)  # seed unused
    sampled = pipe(pattern, seed=0)
    assert not torch.equal(a.latent, sampled.latent) and a.mesh.group_names == pattern.panel_names
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--split", "test",
                        "--samples", "2000", "--encoded"])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0 and lines[5].startswith("| the physics drape encoded and decoded") and "target" in lines[6]


def test_held_out_split_family_rows_and_the_plausible_share(pipe_folder, data, capsys):
    """``--held-out TAGS --split held_out`` drapes the held-out garments alone; a split of several families gets a
    row per family; ``plausible`` is the share of drapes whose plausibility report finds no problem."""
    families: list[str] = []
    means, rows = drape_eval.evaluate_drape(pipe_folder, data, "test", samples=2000, progress=False,
                                            families=families)
    assert families == ["skirt", "trousers"] and all(r["plausible"] in (0.0, 1.0) for r in rows)
    assert means["plausible"] == pytest.approx(np.mean([r["plausible"] for r in rows]))
    fam = dict(drape_eval.by_family(rows, families))
    assert fam["skirt"]["garments"] == 1 and fam["skirt"]["vertex error (cm)"] == rows[0]["vertex error (cm)"]
    pipe = DrapePipeline.from_pretrained(pipe_folder)
    from diffgi.garment.quality import plausibility

    rough = pipe(load_pattern(data / "garments" / "g000003" / "pattern.json"), seed=0)  # random weights: a tangle
    assert rows[0]["plausible"] == float(plausibility(rough.mesh, collider=pipe.collider).plausible) == 0.0
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--split", "held_out",
                        "--held-out", "trousers", "--samples", "2000"])
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0 and "(held_out, 1 garments" in lines[2] and "plausible" in lines[0]
    assert not any(line.startswith("|   ") for line in lines)  # one family: no family rows
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--split", "test",
                        "--held-out", "trousers", "--samples", "2000"])
    assert rc == 0 and "(test, 1 garments" in capsys.readouterr().out
    assert evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(data), "--split", "held_out"]) == 2
    assert "needs the tags to hold out" in capsys.readouterr().err


def test_drape_pictures_writes_one_row_per_garment(pipe_folder, data, tmp_path):
    from PIL import Image

    out = tmp_path / "pics" / "learned.png"
    assert drape_pictures.main([str(pipe_folder), "--data", str(data), "--split", "test", "--n", "2",
                                "--out", str(out)]) == 0
    img = np.asarray(Image.open(out).convert("RGB")).astype(float)
    assert img.shape == (2 * drape_pictures.ROW_H, 3 * drape_pictures.COL_W, 3)
    for r in range(2):  # every cell of every row has something drawn in it
        for c in range(3):
            cell = img[r * drape_pictures.ROW_H:(r + 1) * drape_pictures.ROW_H,
                       c * drape_pictures.COL_W:(c + 1) * drape_pictures.COL_W]
            assert cell.std() > 10, (r, c)


@pytest.mark.parametrize("tool", ["evaluate", "pictures"])
def test_bad_inputs_exit_2_with_one_line(tool, pipe_folder, data, tmp_path, capsys):
    empty = tmp_path / "empty"
    (empty / "garments").mkdir(parents=True)
    (empty / "manifest.json").write_text(json.dumps({"garments": []}))
    cases = [([str(tmp_path / "missing"), "--data", str(data)], "pipeline.json"),
             ([str(pipe_folder), "--data", str(empty)], "has no garments")]
    for args, message in cases:
        if tool == "evaluate":
            rc = evaluate.main(["--task", "drape", *args])
        else:
            rc = drape_pictures.main([*args, "--out", str(tmp_path / "x.png")])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "x.png").exists()


def test_locate_finds_the_containing_triangle_or_the_nearest_point():
    from training.uv_locate import locate

    tri = np.array([[[0, 0], [1, 0], [0, 1]], [[1, 0], [1, 1], [0, 1]], [[5, 5], [6, 5], [5, 6]]], dtype=float)
    face, w, d = locate(np.array([[0.25, 0.25], [0.9, 0.6], [-1.0, 0.5], [2.0, 2.0]]), tri, k=1)
    np.testing.assert_array_equal(face[:3], [0, 1, 0])
    np.testing.assert_allclose(w[0], [0.5, 0.25, 0.25])
    np.testing.assert_allclose(np.einsum("pk,pkc->pc", w, tri[face]), [[0.25, 0.25], [0.9, 0.6], [0, 0.5], [1, 1]])
    np.testing.assert_allclose(d, [0, 0, 1, np.sqrt(2)])


def test_rounded_corner_vertices_of_a_neighbouring_seam_are_not_gaps():
    """A tee whose armpit corner (four panels) puts a vertex of the armhole seam nearest the sleeve fold."""
    import torch

    from diffgi.garment import templates
    from diffgi.pipeline import DrapePipeline
    from training.drape_eval import seam_gap_after
    from training.make_dataset import garment_seed

    _, _, _, pattern = templates.sample(seed=garment_seed(0, 24))
    torch.manual_seed(0)
    pipe = DrapePipeline(DiffGIVAE("tiny"), unet_from_preset("UNet-Test"), PipelineConfig("occupancy", steps=1))
    r = pipe(pattern, seed=0)
    px_cm = r.layout.resolution / (r.gi.resolution * r.layout.px_per_uv)
    assert np.nanmax(seam_gap_after(r.mesh, pattern, 0.1 * px_cm, corner_cm=px_cm)) == 0
    # without the corner rule the rounded corner's vertex, welded to the bodice, is nearest the fold; the cloth is
    # closed round it, so it is no gap either
    assert np.nanmax(seam_gap_after(r.mesh, pattern, 0.1 * px_cm)) == 0
    apart = pipe(pattern, seed=0, weld=False)
    assert np.nanmax(seam_gap_after(apart.mesh, pattern, 0.1 * px_cm, corner_cm=px_cm)) > 0.01  # open seams still count


def test_each_garment_is_judged_against_the_body_it_was_draped_on(pipe_folder, data, tmp_path, monkeypatch, capsys):
    """A garment whose design records its body is pushed out of and judged against that body's mannequin; with
    ``own_body=False`` (``--default-body``) against the pipeline's default one."""
    import dataclasses
    import shutil

    import diffgi.garment.body as body_module
    from diffgi.garment.templates import Body

    root = tmp_path / "data"
    shutil.copytree(data, root)
    manifest = json.loads((root / "manifest.json").read_text())
    small = Body(height=150.0, bust=84.0, waist=68.0, hip=90.0, arm_angle=30.0)
    for e in manifest["garments"]:
        if e.get("split") == "test":
            e["design"] = {"body": dataclasses.asdict(small)}
    (root / "manifest.json").write_text(json.dumps(manifest))
    asked, real = [], body_module.mannequin
    monkeypatch.setattr(body_module, "mannequin", lambda body=Body(), **kw: asked.append(body) or real(body, **kw))
    own, _ = drape_eval.evaluate_drape(pipe_folder, root, "test", samples=2000, progress=False)
    assert small in asked and asked.count(small) == 1  # both test garments share it: built once
    asked.clear()
    default, _ = drape_eval.evaluate_drape(pipe_folder, root, "test", samples=2000, progress=False, own_body=False)
    assert small not in asked and own["garments"] == default["garments"] == 2
    # the push-out of another body moves the cloth elsewhere
    assert own["vertex error (cm)"] != default["vertex error (cm)"]
    rc = evaluate.main(["--task", "drape", str(pipe_folder), "--data", str(root), "--samples", "2000",
                        "--default-body"])
    assert rc == 0 and "against the default mannequin" in capsys.readouterr().out


def test_a_dart_tip_the_weld_closed_is_not_a_gap(monkeypatch):
    """A dart's legs converge below a pixel near its apex, so the extracted outline ends each dart with one tip
    vertex on one leg only: no partner on the other leg, yet the welded cloth closes round it."""
    from diffgi.garment import designs
    from training import drape_eval as de

    pattern = designs.sample("top", 0).pattern
    darts = [i for i, s in enumerate(pattern.seams) if s.panel_a == s.panel_b]
    assert darts
    torch.manual_seed(0)
    pipe = DrapePipeline(DiffGIVAE("tiny"), unet_from_preset("UNet-Test"), PipelineConfig("occupancy", steps=1))
    r = pipe(pattern, seed=0)
    tol = 0.1 * r.layout.resolution / (r.gi.resolution * r.layout.px_per_uv)
    gap = de.seam_gap_after(r.mesh, pattern, tol, corner_cm=10 * tol)
    assert np.nanmax(gap) == 0
    real = de.open_vertices
    with monkeypatch.context() as m:  # every vertex counted as open: the tips measure as gaps
        m.setattr(de, "open_vertices", lambda mesh: np.ones(len(mesh.verts_v3), dtype=bool))
        assert (de.seam_gap_after(r.mesh, pattern, tol, corner_cm=10 * tol)[darts] > 0).any()
    assert de.open_vertices is real
    apart = pipe(pattern, seed=0, weld=False)  # open darts still count
    assert (de.seam_gap_after(apart.mesh, pattern, tol, corner_cm=10 * tol)[darts] > 0.001).all()
