"""Pipelines on tiny random models: determinism, save/load, exact pattern edges, local edits, bad input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from helpers import perturbed, tiny_drape_pipeline

from diffgi.garment import templates
from diffgi.garment.layout import keep_layout, pattern_layout
from diffgi.models.vae import DiffGIVAE
from diffgi.pipeline import DrapePipeline, Edit, LabelPipeline, PipelineConfig


@pytest.fixture(scope="module")
def drape_pipe():
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def tee():
    body, design = templates.Body(), templates.Design()
    return body, design, templates.make("tee", body, design)


def test_drape_is_deterministic_and_round_trips(drape_pipe, tee, tmp_path):
    _, _, pattern = tee
    a = drape_pipe(pattern, seed=3, weld=False)
    b = drape_pipe(pattern, seed=3, weld=False)
    c = drape_pipe(pattern, seed=4, weld=False)
    assert np.array_equal(a.mesh.verts_v3, b.mesh.verts_v3) and not np.array_equal(a.latent, c.latent)
    drape_pipe.save_pretrained(tmp_path / "p")
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["generator", "pipeline.json", "vae"]
    back = DrapePipeline.from_pretrained(tmp_path / "p")
    d = back(pattern, seed=3, weld=False)
    assert torch.equal(a.latent, d.latent) and np.array_equal(a.mesh.verts_v3, d.mesh.verts_v3)
    assert set(a.timings) >= {"sampling", "decode", "dms", "weld", "total"}


def test_a_given_latent_is_decoded_instead_of_sampled(drape_pipe, tee):
    _, _, pattern = tee
    a = drape_pipe(pattern, seed=3)
    b = drape_pipe(pattern, seed=11, latent=(a.latent, a.layout))  # the seed is not used
    assert torch.equal(a.latent, b.latent) and np.array_equal(a.mesh.verts_v3, b.mesh.verts_v3)
    assert b.layout == a.layout and "sampling" in b.timings
    with pytest.raises(ValueError, match="decodes"):
        drape_pipe(pattern, latent=(a.latent[:, :, :8], a.layout))
    skirt = templates.make("skirt")
    with pytest.raises(ValueError, match="not the pattern's panels"):
        drape_pipe(skirt, latent=(a.latent, a.layout))


def test_drape_edges_are_the_drawn_edges(drape_pipe, tee):
    _, _, pattern = tee
    r = drape_pipe(pattern, seed=0, weld=False)
    assert r.mesh.group_names == pattern.panel_names
    # boundary vertices, in pattern cm (the UVs), lie on their panel's outline
    from diffgi.metrics import boundary_edges

    edges = boundary_edges(r.mesh.faces_f3)
    for k, panel in enumerate(pattern.panels):
        faces = np.flatnonzero(r.mesh.face_groups_f == k)
        on = np.isin(edges, r.mesh.faces_f3[faces]).all(axis=1)
        verts = np.unique(edges[on])
        uv = r.mesh.uvs_t2[verts]  # DMS meshes keep one UV per vertex
        o = panel.outline(0.05)
        seg_a, seg_b = o, np.roll(o, -1, axis=0)
        d = np.min(_point_segment(uv, seg_a, seg_b), axis=1)
        assert np.percentile(d, 99) < 0.05, (panel.name, d.max())  # cm
    assert r.gi.meta.center == (0.0, 1.0, 0.0)  # the body frame: positions in metres


def _point_segment(p, a, b):
    ab = b - a
    t = np.clip(((p[:, None] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12)[None], 0, 1)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None] - q, axis=-1)


def test_sleeve_edit_keeps_the_rest(drape_pipe, tee):
    body, design, pattern = tee
    first = drape_pipe(pattern, seed=5, weld=False)
    shorter = templates.make("tee", body, dataclasses.replace(design, sleeve_length=design.sleeve_length - 6))
    sleeves = tuple(n for n in pattern.panel_names if "sleeve" in n)
    assert keep_layout(first.layout, shorter) is not None
    edited = drape_pipe(shorter, seed=5, weld=False, edit=Edit(first, sleeves))
    mask = drape_pipe.edit_mask([edited.gi.chart, first.gi.chart],
                                [pattern.panel_names.index(s) for s in sleeves])
    keep = mask[0, 0] == 0
    assert keep.any() and (~keep).any()
    assert torch.equal(edited.latent[0][:, keep], first.latent[0][:, keep])  # exactly held outside the mask
    assert not torch.equal(edited.latent, first.latent)
    # panels away from the sleeves move little; a full re-drape with another seed moves them a lot
    other = drape_pipe(shorter, seed=6, weld=False)
    body_px = np.isin(first.gi.chart, [pattern.panel_names.index(n) for n in ("front", "back")])
    held = np.abs(edited.gi.position[:, body_px] - first.gi.position[:, body_px]).mean()
    fresh = np.abs(other.gi.position[:, body_px] - first.gi.position[:, body_px]).mean()
    assert held < 0.25 * fresh, (held, fresh)


def test_an_ensemble_drape_is_the_mean_of_its_samples(drape_pipe, tee):
    """``ensemble = k``: the latent is the mean of the k samples of one seed's ``(k, 4, h, w)`` noise, the first
    of which is the one-sample drape; a local edit still holds the rest of the garment bit for bit."""
    from diffgi.pipeline import _with

    body, design, pattern = tee
    three = _with(drape_pipe, ensemble=3)
    noise = three._noise(5, 3)
    assert torch.equal(noise[:1], drape_pipe._noise(5))
    cond = three.condition(pattern)[0]
    alone = [drape_pipe._sample(noise[j:j + 1], {"occupancy": cond}, None, None) for j in range(3)]
    mean = three(pattern, seed=5, weld=False)
    assert torch.allclose(mean.latent, torch.stack(alone).mean(0), atol=1e-5)
    assert torch.equal(drape_pipe(pattern, seed=5, weld=False).latent, alone[0])
    assert not torch.allclose(mean.latent, alone[0], atol=1e-3)
    shorter = templates.make("tee", body, dataclasses.replace(design, sleeve_length=design.sleeve_length - 6))
    sleeves = tuple(n for n in pattern.panel_names if "sleeve" in n)
    edited = three(shorter, seed=5, weld=False, edit=Edit(mean, sleeves))
    keep = three.edit_mask([edited.gi.chart, mean.gi.chart], [pattern.panel_names.index(n) for n in sleeves])[0, 0] == 0
    assert keep.any() and torch.equal(edited.latent[0][:, keep], mean.latent[0][:, keep])
    with pytest.raises(ValueError, match="ensemble"):
        PipelineConfig(task="occupancy", ensemble=0)


def test_a_per_call_ensemble_overrides_the_config(drape_pipe, tee):
    """``ensemble=1`` on a pipeline that averages 3 samples gives the one-sample pipeline's latent at the same seed,
    bit for bit (the app's quick preview), and ``ensemble=3`` on the one-sample pipeline the 3-sample one's."""
    from diffgi.pipeline import _with

    _, _, pattern = tee
    three = _with(drape_pipe, ensemble=3)
    one = drape_pipe(pattern, seed=7, weld=False)
    quick = three(pattern, seed=7, weld=False, ensemble=1)
    assert torch.equal(quick.latent, one.latent) and np.array_equal(quick.mesh.verts_v3, one.mesh.verts_v3)
    mean = three(pattern, seed=7, weld=False)
    assert torch.equal(drape_pipe(pattern, seed=7, weld=False, ensemble=3).latent, mean.latent)
    assert not torch.allclose(quick.latent, mean.latent, atol=1e-3)
    assert three.config.ensemble == 3  # the call changed nothing
    with pytest.raises(ValueError, match="ensemble must be >= 1"):
        three(pattern, ensemble=0)


def test_layout_kept_only_when_the_edit_fits(tee):
    body, design, pattern = tee
    layout = pattern_layout(pattern, 1024)
    assert keep_layout(layout, pattern).charts == layout.charts
    huge = templates.make("tee", body, dataclasses.replace(design, sleeve_length=design.sleeve_length + 40))
    assert keep_layout(layout, huge) is None


def test_bad_input(drape_pipe, tmp_path):
    empty = templates.make("tee")
    empty = dataclasses.replace(empty, panels=(), seams=())
    with pytest.raises(ValueError, match="no panels"):
        drape_pipe(empty)
    drape_pipe.save_pretrained(tmp_path / "p")
    with pytest.raises(ValueError, match="but a LabelPipeline was asked for"):
        LabelPipeline.from_pretrained(tmp_path / "p")
    DiffGIVAE("small").save_pretrained(tmp_path / "p" / "generator")  # weights of another model
    with pytest.raises(ValueError, match="not a UNetTiny"):
        DrapePipeline.from_pretrained(tmp_path / "p")
    with pytest.raises(FileNotFoundError, match="not a pipeline folder"):
        DrapePipeline.from_pretrained(tmp_path / "nothing")
    cfg = json.loads((tmp_path / "p" / "pipeline.json").read_text())
    with pytest.raises(ValueError, match="unknown pipeline task"):
        PipelineConfig.from_json(json.dumps({**cfg, "task": "poem"}))


def test_welded_drape_is_one_manifold_piece(drape_pipe, tee):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    _, _, pattern = tee
    r = drape_pipe(pattern, seed=2, collide=False)
    f = r.mesh.faces_f3
    n = len(r.mesh.verts_v3)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert counts.max() <= 2  # no non-manifold edges
    pieces, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    assert pieces == 1  # six panels sewn into one garment
    assert len(r.seam_gap) == len(pattern.seams) and r.mesh.group_names == pattern.panel_names
    assert n < len(drape_pipe(pattern, seed=2, weld=False).mesh.verts_v3)
    # the kept plan (a sparse blend of pixels) gives what DMS + weld give on this geometry image
    from diffgi import seams
    from diffgi.dms import extract

    gi = r.gi
    direct, _ = seams.weld(extract(torch.from_numpy(gi.tsdf), torch.from_numpy(gi.position),
                                   torch.from_numpy(gi.chart)), pattern, r.layout, gi.resolution)
    # (float32 DMS against the plan's float64 blend: micrometres)
    assert np.abs(direct.verts_v3 - r.mesh.verts_v3).max() < 2e-5 and np.array_equal(direct.faces_f3, f)


def test_collide_pushes_the_drape_out_of_the_mannequin(drape_pipe, tee):
    from diffgi.garment.collision import inside_body

    _, _, pattern = tee
    free = drape_pipe(pattern, seed=2, collide=False)
    kept = drape_pipe(pattern, seed=2)
    inside = inside_body(drape_pipe.body, free.mesh.verts_v3)
    assert inside.mean() > 0.01 and free.pushed_out == 0  # random weights: some of it in the body
    assert kept.pushed_out >= inside.sum() and "collide" in kept.timings
    assert inside_body(drape_pipe.body, kept.mesh.verts_v3).mean() < 0.01
    moved = np.any(kept.mesh.verts_v3 != free.mesh.verts_v3, axis=1)
    assert moved.sum() == kept.pushed_out and np.array_equal(kept.mesh.faces_f3, free.mesh.faces_f3)
    # a body of another size replaces the collider
    from diffgi.garment.body import mannequin
    from diffgi.garment.templates import Body

    drape_pipe.body = mannequin(Body(bust=110, waist=100, hip=112))
    try:
        wider = drape_pipe(pattern, seed=2)
        assert inside_body(drape_pipe.body, wider.mesh.verts_v3).mean() < 0.01
        assert not np.array_equal(wider.mesh.verts_v3, kept.mesh.verts_v3)
    finally:
        drape_pipe.body = mannequin()


def test_push_out_toward_the_placement(drape_pipe, tee):
    """``push_out="start"``: each round's push-out goes back toward each vertex's placement on the body
    (:meth:`~diffgi.garment.collision.BodyCollider.push_out_toward`); the drape ends outside the body, and the
    choice is what pipeline.json says."""
    from diffgi.garment.collision import inside_body
    from diffgi.garment.layout import mesh_placement
    from diffgi.relax import EdgeRelax

    _, _, pattern = tee
    set_up = dataclasses.replace(drape_pipe.config, relax=4, relax_rounds=2, relax_inner=4, smooth=0,
                                 push_out="start")
    pipe = DrapePipeline(drape_pipe.vae, drape_pipe.generator, set_up)
    pipe.body = drape_pipe.body
    free = pipe(pattern, seed=2, collide=False, relax=0)
    got = pipe(pattern, seed=2)
    plan_mesh = free.mesh  # the planned mesh's faces, UVs and groups (its rest shape)
    starts = mesh_placement(pattern, plan_mesh)
    relaxer, col = EdgeRelax(plan_mesh, set_up.relax_anchor, inner=4), pipe.collider
    v, moved = free.mesh.verts_v3, np.zeros(len(free.mesh.verts_v3), dtype=bool)
    for _ in range(2):
        v, m = col.push_out_toward(relaxer(v, 2), starts, pipe.clearance)
        moved |= m
    np.testing.assert_allclose(got.mesh.verts_v3, v, atol=1e-9)
    assert got.pushed_out == int(moved.sum()) > 0
    assert inside_body(pipe.body, got.mesh.verts_v3).mean() < 0.01
    nearest = DrapePipeline(drape_pipe.vae, drape_pipe.generator, dataclasses.replace(set_up, push_out="nearest"))
    nearest.body = drape_pipe.body
    assert not np.allclose(nearest(pattern, seed=2).mesh.verts_v3, got.mesh.verts_v3)
    assert PipelineConfig.from_json(json.dumps(dataclasses.asdict(set_up))).push_out == "start"
    with pytest.raises(ValueError, match="push_out 'sideways'"):
        dataclasses.replace(set_up, push_out="sideways")
    with pytest.raises(ValueError, match="push_out must be a string"):
        PipelineConfig.from_json(json.dumps({**dataclasses.asdict(set_up), "push_out": 3}))


def test_a_coarse_first_finish_may_push_out_its_fine_rounds_another_way(drape_pipe, tee):
    """``fine_push_out``: the coarse rounds push toward the placement, the fine ones to the nearest surface, whose
    plan then makes no starts; unset, the fine rounds push out as the coarse ones."""
    from diffgi.pipeline import _with

    _, _, pattern = tee
    base = dataclasses.replace(drape_pipe.config, relax=4, relax_rounds=2, relax_inner=4, smooth=0, push_out="start",
                               finish_coarsen=2, fine_relax=2)

    def drape(**kw):
        pipe = _with(drape_pipe, **{**dataclasses.asdict(base), **kw})
        pipe.__dict__.pop("_plan_ahead", None)
        return pipe, pipe(pattern, seed=2)

    mixed, got = drape(fine_push_out="nearest")
    plans = {k[3]: job.result() for k, job in mixed._plans._jobs.items()}
    r = base.resolution
    assert plans[r // 2].starts_v3 is not None and plans[r].starts_v3 is None
    _, start = drape()
    _, nearest = drape(push_out="nearest")
    _, same = drape(fine_push_out="start")
    np.testing.assert_array_equal(same.mesh.verts_v3, start.mesh.verts_v3)
    assert not np.allclose(got.mesh.verts_v3, start.mesh.verts_v3)
    assert not np.allclose(got.mesh.verts_v3, nearest.mesh.verts_v3)
    with pytest.raises(ValueError, match="fine_push_out 'sideways'"):
        dataclasses.replace(base, fine_push_out="sideways")


def test_a_coarse_finish_is_carried_onto_the_full_mesh_and_finished_there(drape_pipe, tee):
    """``finish_coarsen = 2``: the finish runs on the half-resolution mesh (as a drape meshed there does), its
    displacement is interpolated onto the full mesh, and ``fine_relax`` steps finish that; previews are left as
    they were."""
    from diffgi.finish_offset import finish_offset, upsampled
    from diffgi.mesh_plan import mesh_plan
    from diffgi.relax import rest_edges, stretch

    _, _, pattern = tee
    r = drape_pipe.config.resolution
    base = dataclasses.replace(drape_pipe.config, relax=4, relax_rounds=2, relax_inner=4, smooth=2)

    def pipe(**kw):
        p = DrapePipeline(drape_pipe.vae, drape_pipe.generator, dataclasses.replace(base, **kw))
        p.body = drape_pipe.body
        return p

    carried_only = pipe(finish_coarsen=2, fine_relax=0, fine_smooth=0)(pattern, seed=2, collide=False,
                                                                       keep_for_edits=True)
    coarse = pipe()(pattern, seed=2, collide=False, mesh_resolution=r // 2, keep_for_edits=True)
    np.testing.assert_array_equal(coarse.gi.position, carried_only.gi.position)  # the same latent and decode
    plan = mesh_plan(pattern, carried_only.layout, carried_only.gi, True)
    flat = carried_only.gi.position.reshape(3, -1).T.astype(np.float64)
    want = plan.blend @ (flat + upsampled(coarse.finish_offset, r).reshape(3, -1).T)
    np.testing.assert_allclose(carried_only.mesh.verts_v3, want, atol=1e-6)
    # what the finish moved each pixel by is measured from the decoded mesh, not from the carried one
    moved = finish_offset(plan.blend, plan.blend @ flat, carried_only.mesh.verts_v3, r)
    np.testing.assert_allclose(carried_only.finish_offset, moved, atol=1e-6)
    fine = pipe(finish_coarsen=2, fine_relax=3, fine_smooth=2)(pattern, seed=2, collide=False)
    edges, rest = rest_edges(fine.mesh)

    def strain(v):
        return np.median(np.abs(stretch(v, edges, rest) - 1))

    assert strain(fine.mesh.verts_v3) < strain(carried_only.mesh.verts_v3)  # the fine steps mend what was carried
    full = pipe()(pattern, seed=2, collide=False)
    assert not np.allclose(full.mesh.verts_v3, fine.mesh.verts_v3)  # it is another finish
    quick = pipe(finish_coarsen=2, fine_relax=3)(pattern, seed=2, collide=False, relax=0)
    np.testing.assert_array_equal(quick.mesh.verts_v3, pipe()(pattern, seed=2, collide=False, relax=0).mesh.verts_v3)
    # the fine relax's own conjugate-gradient iterations: the coarse pass's count gives the same drape, others not
    same = pipe(finish_coarsen=2, fine_relax=3, fine_smooth=2, fine_inner=4)(pattern, seed=2, collide=False)
    np.testing.assert_array_equal(same.mesh.verts_v3, fine.mesh.verts_v3)
    fewer = pipe(finish_coarsen=2, fine_relax=3, fine_smooth=2, fine_inner=1)(pattern, seed=2, collide=False)
    assert not np.allclose(fewer.mesh.verts_v3, fine.mesh.verts_v3, atol=1e-6)
    for bad in ({"finish_coarsen": 3}, {"finish_coarsen": 0}, {"fine_relax": -1}, {"fine_rounds": 0},
                {"fine_smooth": -2}, {"fine_inner": -1}):
        with pytest.raises(ValueError, match="finish_coarsen must be a power of two"):
            dataclasses.replace(base, **bad)


def test_placement_condition_tells_the_generator_where_each_panel_goes(tee, tmp_path):
    """A ``tsdf+placement`` pipeline feeds the UNet the TSDF and each panel's start position in the
    position frame; a body twice as tall moves the condition and so the drape; it round-trips."""
    from diffgi.garment.layout import placement_map
    from diffgi.models.unet import unet_from_preset

    body, design, pattern = tee
    torch.manual_seed(0)
    pipe = DrapePipeline(DiffGIVAE("tiny"), perturbed(unet_from_preset("UNet-Test", cond_channels=4), std=0.05),
                         PipelineConfig(task="occupancy", steps=2, condition="tsdf+placement"))
    cond, tsdf, chart, layout = pipe.condition(pattern)
    assert cond.shape == (1, 4, 256, 256)
    assert torch.equal(cond[0, 0], torch.from_numpy(np.clip(tsdf / 15.0, -1, 1).astype(np.float32)))
    inside = tsdf > 0
    want = placement_map(pattern, layout, chart) - np.array([0.0, 1.0, 0.0], dtype=np.float32)[:, None, None]
    assert np.allclose(cond[0, 1:].numpy()[:, inside], want[:, inside], atol=1e-6)
    assert torch.all(cond[0, 1:][:, ~torch.from_numpy(inside)] == 0)
    tall = templates.make("tee", dataclasses.replace(body, height=1.1 * body.height), design)
    a, b = pipe(pattern, seed=0), pipe(tall, seed=0)
    assert a.mesh.verts_v3.shape == b.mesh.verts_v3.shape and not np.allclose(a.mesh.verts_v3, b.mesh.verts_v3)
    pipe.save_pretrained(tmp_path / "p")
    back = DrapePipeline.from_pretrained(tmp_path / "p")
    assert back.config.condition == "tsdf+placement"
    assert np.array_equal(back(pattern, seed=0).mesh.verts_v3, a.mesh.verts_v3)
    with pytest.raises(ValueError, match="choose tsdf, occupancy, tsdf\\+placement"):
        PipelineConfig(task="occupancy", condition="mask")


def test_relax_pulls_the_edges_to_their_pattern_lengths(drape_pipe, tee):
    from diffgi.relax import rest_edges, stretch

    _, _, pattern = tee
    plain = drape_pipe(pattern, seed=1, collide=False)
    relaxed = drape_pipe(pattern, seed=1, collide=False, relax=8)
    again = drape_pipe(pattern, seed=1, collide=False, relax=8)
    assert np.array_equal(relaxed.mesh.verts_v3, again.mesh.verts_v3) and "relax" in relaxed.timings
    assert np.array_equal(relaxed.mesh.faces_f3, plain.mesh.faces_f3) and torch.equal(relaxed.latent, plain.latent)
    edges, rest = rest_edges(plain.mesh)
    off = [np.median(np.abs(stretch(r.mesh.verts_v3, edges, rest) - 1)) for r in (plain, relaxed)]
    assert off[1] < 0.5 * off[0]  # random weights: very rough; the relax takes most of it out
    assert "relax" not in plain.timings and drape_pipe.config.relax == 0
    # the pipeline's own setting, stored in pipeline.json
    set_up = dataclasses.replace(drape_pipe.config, relax=8)
    other = DrapePipeline(drape_pipe.vae, drape_pipe.generator, set_up)
    assert np.array_equal(other(pattern, seed=1, collide=False).mesh.verts_v3, relaxed.mesh.verts_v3)
    assert PipelineConfig.from_json(json.dumps(dataclasses.asdict(set_up))).relax == 8
    with pytest.raises(ValueError, match="relax"):
        drape_pipe(pattern, relax=-1)
    with pytest.raises(ValueError, match="relax_anchor"):
        dataclasses.replace(set_up, relax_anchor=0.0)


def test_smoothing_and_relax_rounds_finish_the_drape(drape_pipe, tee):
    """``smooth``: Taubin smoothing of the welded mesh before the relax (fewer sharp folds); ``relax_rounds``: the
    relax steps split into rounds, each followed by the push-out, the drape ending outside the body."""
    from diffgi.garment.collision import inside_body
    from diffgi.garment.quality import fold_share
    from diffgi.relax import EdgeRelax, rest_edges
    from diffgi.smooth import TaubinSmooth

    _, _, pattern = tee
    plain = drape_pipe(pattern, seed=1, collide=False)
    smoothed = drape_pipe(pattern, seed=1, collide=False, smooth=5)
    want = TaubinSmooth(rest_edges(plain.mesh)[0], len(plain.mesh.verts_v3))(plain.mesh.verts_v3, 5)
    np.testing.assert_allclose(smoothed.mesh.verts_v3, want, atol=1e-12)
    assert "smooth" in smoothed.timings and "smooth" not in plain.timings
    folds = [fold_share(r.mesh.verts_v3, r.mesh.faces_f3) for r in (plain, smoothed)]
    assert folds[1] < 0.5 * folds[0]  # random weights: a tangle of folds, mostly pixel-scale
    set_up = dataclasses.replace(drape_pipe.config, relax=6, relax_rounds=2, relax_inner=4, smooth=2)
    pipe = DrapePipeline(drape_pipe.vae, drape_pipe.generator, set_up)
    pipe.body = drape_pipe.body
    got = pipe(pattern, seed=1)
    relaxer = EdgeRelax(plain.mesh, set_up.relax_anchor, inner=4)
    v = TaubinSmooth(rest_edges(plain.mesh)[0], len(plain.mesh.verts_v3))(plain.mesh.verts_v3, 2)
    for _ in range(2):
        v, _ = drape_pipe.collider.push_out(relaxer(v, 3), drape_pipe.clearance)
    np.testing.assert_allclose(got.mesh.verts_v3, v, atol=1e-9)
    assert inside_body(pipe.body, got.mesh.verts_v3).mean() < 0.01 and got.pushed_out > 0
    back = PipelineConfig.from_json(json.dumps(dataclasses.asdict(set_up)))
    assert (back.relax_rounds, back.relax_inner, back.smooth) == (2, 4, 2)
    with pytest.raises(ValueError, match="smooth"):
        drape_pipe(pattern, smooth=-1)
    with pytest.raises(ValueError, match="relax_rounds"):
        dataclasses.replace(set_up, relax_rounds=0)
    with pytest.raises(ValueError, match="relax_inner must be a whole number"):
        PipelineConfig.from_json(json.dumps({**dataclasses.asdict(set_up), "relax_inner": 0}))
