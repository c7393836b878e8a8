"""What the drape worker does with one request: previews are quick, held to the last full drape, and never kept."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from helpers import tiny_drape_pipeline

from app.ui.drape_engine import (
    PREVIEW_COARSEN,
    PREVIEW_ENSEMBLE,
    PREVIEW_RELAX,
    PREVIEW_STEPS,
    DrapeEngine,
    DrapeRequest,
    network_threads,
    preview_settings,
    previews,
    previews_on_the_way,
    worker_threads,
)
from diffgi.garment import templates
from diffgi.garment.quality import CheckStopped
from diffgi.pipeline import Edit, _with


@pytest.fixture(scope="module")
def one():
    """The tiny random pipeline: one sample, no relax."""
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def three(one):
    """The same weights averaging 3 samples and relaxing 4 steps, as the shipped pipeline averages 8 and relaxes 10."""
    return _with(one, ensemble=3, relax=4)


@pytest.fixture(scope="module")
def tees():
    """The tee and the tee with shorter sleeves (a local edit of the sleeves), and the sleeves' names."""
    design = templates.Design()
    tee = templates.make("tee", design=design)
    shorter = templates.make("tee", design=dataclasses.replace(design, sleeve_length=design.sleeve_length - 6))
    return tee, shorter, tuple(n for n in tee.panel_names if "sleeve" in n)


def _held(pipe, after, before, panels: tuple[str, ...], names: list[str]) -> torch.Tensor:
    """``(h, w)`` the latent cells a local edit of ``panels`` holds to ``before``."""
    return pipe.edit_mask([after.gi.chart, before.gi.chart], [names.index(p) for p in panels])[0, 0] == 0


def _window_pixels(pipe, after, before, panels: tuple[str, ...], names: list[str]) -> np.ndarray:
    """``(R, R)`` the pixels a region decode of a local edit of ``panels`` decodes."""
    mask = pipe.edit_mask([after.gi.chart, before.gi.chart], [names.index(p) for p in panels])
    out = np.zeros(after.gi.chart.shape, dtype=bool)
    for (a, b), (c, e) in pipe._windows(mask, Edit(before, panels)):
        out[8 * a:8 * b, 8 * c:8 * e] = True
    return out


def test_a_preview_is_held_to_the_last_full_drape_and_never_replaces_it(three, tees):
    tee, shorter, sleeves = tees
    engine = DrapeEngine(lambda: three)
    ran, first = engine.drape(DrapeRequest(1, tee, 5, collide=False, local=True, preview=True))
    assert ran.preview and ran.edit_panels is None and engine.last_result is None  # the first drape's preview
    ran, first = engine.drape(DrapeRequest(1, tee, 5, collide=False, local=True))
    assert not ran.preview and ran.edit_panels is None and engine.last_result is first
    assert first.report is None  # sent unchecked; the check follows, where the drape was made
    with pytest.raises(CheckStopped):
        engine.check(lambda: True)
    report = engine.check()
    assert first.report is report and report.area_ratio and engine.check() is report  # made once
    # the sleeve edit: its preview re-drapes the sleeves alone, one sample, held to the full drape, and is not kept
    ran, quick = engine.drape(DrapeRequest(2, shorter, 5, collide=False, local=True, preview=True))
    assert ran.preview and ran.edit_panels == sleeves and engine.last_result is first and quick.report is None
    reference = three(shorter, seed=5, collide=False, edit=Edit(first, sleeves), ensemble=PREVIEW_ENSEMBLE,
                      relax=PREVIEW_RELAX, mesh_resolution=three.config.resolution // PREVIEW_COARSEN,
                      region_decode=True, carry_finish=True, steps=min(three.config.steps, PREVIEW_STEPS))
    assert torch.equal(quick.latent, reference.latent) and "relax" not in quick.timings
    assert np.array_equal(quick.mesh.verts_v3, reference.mesh.verts_v3)
    assert len(quick.mesh.verts_v3) < 0.4 * len(engine.last_result.mesh.verts_v3)  # the preview's coarser mesh
    keep = _held(three, quick, first, sleeves, shorter.panel_names)
    assert keep.any() and (~keep).any() and torch.equal(quick.latent[0][:, keep], first.latent[0][:, keep])
    # the full drape that follows still sees the sleeves changed (the preview did not become the last drape)
    ran, full = engine.drape(DrapeRequest(2, shorter, 5, collide=False, local=True))
    assert not ran.preview and ran.edit_panels == sleeves and engine.last_result is full
    assert torch.equal(full.latent, three(shorter, seed=5, collide=False, edit=Edit(first, sleeves)).latent)
    held = ~_window_pixels(three, quick, first, sleeves, shorter.panel_names)  # the preview decoded the sleeves' window
    assert held.any() and np.array_equal(quick.gi.position[:, held], first.gi.position[:, held])
    assert torch.equal(full.latent[0][:, keep], first.latent[0][:, keep]) and "relax" in full.timings
    assert not torch.equal(full.latent, quick.latent)
    # nothing changed since the full drape: a preview asked for gives that drape, as the full one
    ran, same = engine.drape(DrapeRequest(3, shorter, 5, collide=False, local=True, preview=True))
    assert same is full and ran.edit_panels == () and not ran.preview


def test_a_pipeline_with_a_preview_decoder_previews_by_it(three, tees):
    """The preview decodes by the pipeline's preview decoder, at its resolution; the full drape by the VAE."""
    import copy

    from diffgi.models.preview_decoder import PreviewDecoder

    tee, shorter, sleeves = tees
    pipe = copy.copy(three)
    torch.manual_seed(3)
    pipe.preview = PreviewDecoder([8, 8, 16], groups=4).eval()
    assert preview_settings(pipe)["preview_decode"] and "region_decode" not in preview_settings(pipe)
    assert "mesh_resolution" not in preview_settings(pipe) and preview_settings(three)["region_decode"]
    engine = DrapeEngine(lambda: pipe)
    _, first = engine.drape(DrapeRequest(1, tee, 5, collide=False, local=True))
    ran, quick = engine.drape(DrapeRequest(2, shorter, 5, collide=False, local=True, preview=True))
    assert ran.preview and ran.edit_panels == sleeves
    reference = pipe(shorter, seed=5, collide=False, edit=Edit(first, sleeves), ensemble=PREVIEW_ENSEMBLE,
                     relax=PREVIEW_RELAX, preview_decode=True, carry_finish=True,
                     steps=min(three.config.steps, PREVIEW_STEPS))
    assert np.array_equal(quick.mesh.verts_v3, reference.mesh.verts_v3)
    with torch.no_grad():
        small = pipe.preview(pipe._raw(quick.latent))[0, :, 5, 7].numpy() + np.array(pipe.config.frame_center)
    np.testing.assert_allclose(quick.gi.position[:, 10:12, 14:16], np.broadcast_to(small[:, None, None], (3, 2, 2)),
                               atol=1e-6)  # the preview decoder's positions, not the VAE's
    assert preview_settings(pipe)["carry_finish"] and first.finish_offset is not None  # kept by the full drape
    _, full = engine.drape(DrapeRequest(2, shorter, 5, collide=False, local=True))
    assert len(full.mesh.verts_v3) > 2.5 * len(quick.mesh.verts_v3)


def test_a_pipeline_with_a_student_previews_by_it(three, tees):
    """The preview's latent is the student's one evaluation (held cells the full drape's); the full drape samples."""
    import copy

    from diffgi.models.unet import UNetTiny

    tee, shorter, sleeves = tees
    pipe = copy.copy(three)
    torch.manual_seed(4)
    pipe.student = UNetTiny(**three.generator.config).eval()
    quick_settings = preview_settings(pipe)
    assert quick_settings["student"] and "steps" not in quick_settings and "student" not in preview_settings(three)
    engine = DrapeEngine(lambda: pipe)
    _, first = engine.drape(DrapeRequest(1, tee, 5, collide=False, local=True))
    assert torch.equal(first.latent, three(tee, seed=5, collide=False).latent)  # the full drape is sampled
    ran, quick = engine.drape(DrapeRequest(2, shorter, 5, collide=False, local=True, preview=True))
    assert ran.preview and ran.edit_panels == sleeves
    mask = pipe.edit_mask([quick.gi.chart, first.gi.chart],
                          [shorter.panel_names.index(p) for p in sleeves])
    cond = pipe.condition(shorter, quick.layout)[0]
    with torch.no_grad():
        own = pipe.student(torch.zeros_like(first.latent), torch.zeros(1), occupancy=cond)
    torch.testing.assert_close(quick.latent, torch.where(mask == 0, first.latent, own), atol=1e-6, rtol=0)


def test_a_full_drape_by_the_student_hands_out_its_preview_on_the_way(three, tees, monkeypatch):
    """A pipeline whose full drape is the student's with a preview decoder drapes a preview request once: the
    preview (the same as a preview drape's) goes to ``on_preview`` part way, and the full drape is kept."""
    import copy

    from diffgi.models.preview_decoder import PreviewDecoder
    from diffgi.models.unet import UNetTiny
    from diffgi.pipeline import DrapePipeline

    tee, shorter, sleeves = tees
    pipe = _with(three, use_student=True, student="student", preview="preview", relax=2, smooth=1)
    torch.manual_seed(5)
    pipe.student = UNetTiny(**three.generator.config).eval()
    pipe.preview = PreviewDecoder([8, 8, 16], groups=4).eval()
    sampled = copy.copy(pipe)
    sampled.config = dataclasses.replace(pipe.config, use_student=False)
    assert previews_on_the_way(pipe) and not previews_on_the_way(sampled) and not previews_on_the_way(three)
    engine, alone = DrapeEngine(lambda: pipe), DrapeEngine(lambda: pipe)
    _, first = engine.drape(DrapeRequest(1, tee, 5, collide=False, local=True))
    alone.drape(DrapeRequest(1, tee, 5, collide=False, local=True))
    latents = []  # one student evaluation per drape made
    student = DrapePipeline._sample_student
    monkeypatch.setattr(DrapePipeline, "_sample_student", lambda self, *a: latents.append(1) or student(self, *a))
    got = []
    ran, full = engine.drape(DrapeRequest(2, shorter, 5, collide=False, local=True, preview=True),
                             on_preview=lambda r, res: got.append((r, res)))
    assert len(latents) == 1 and len(got) == 1  # one drape: the preview came on its way
    assert not ran.preview and ran.edit_panels == sleeves and engine.last_result is full and "relax" in full.timings
    (seen, quick), = got
    assert seen.preview and seen.edit_panels == sleeves and seen.id == 2 and torch.equal(quick.latent, full.latent)
    ran_alone, reference = alone.drape(DrapeRequest(2, shorter, 5, collide=False, local=True, preview=True))
    assert ran_alone.preview and np.array_equal(quick.mesh.verts_v3, reference.mesh.verts_v3)  # a preview drape's
    _, again = alone.drape(DrapeRequest(2, shorter, 5, collide=False, local=True))
    np.testing.assert_array_equal(full.mesh.verts_v3, again.mesh.verts_v3)
    assert len(latents) == 3


def test_a_one_sample_pipeline_gives_its_full_drape_for_a_preview(one, tees):
    """No preview is quicker than a pipeline of one sample: the drape asked for as a preview is the full one."""
    tee = tees[0]
    engine = DrapeEngine(lambda: one)
    assert not previews(one) and previews(_with(one, ensemble=2)) and not previews(object())
    ran, result = engine.drape(DrapeRequest(1, tee, 2, collide=False, preview=True))
    assert not ran.preview and engine.last_result is result
    assert torch.equal(result.latent, one(tee, seed=2, collide=False).latent)


def test_the_networks_run_on_every_core_but_the_guis_and_the_rest_on_one_unless_set(monkeypatch):
    monkeypatch.delenv("DIFFGI_DRAPE_THREADS", raising=False)
    monkeypatch.setattr("os.cpu_count", lambda: 8)
    assert network_threads() == 7 and worker_threads() == 1
    monkeypatch.setattr("os.cpu_count", lambda: 1)
    assert network_threads() == 1
    monkeypatch.setenv("DIFFGI_DRAPE_THREADS", "2")
    assert network_threads() == 2
    for bad in ("0", "two", "-1", "1000"):
        monkeypatch.setenv("DIFFGI_DRAPE_THREADS", bad)
        with pytest.raises(ValueError, match="DIFFGI_DRAPE_THREADS"):
            network_threads()


def test_the_pipeline_runs_its_networks_on_their_threads(monkeypatch):
    pipe = tiny_drape_pipeline()
    seen = []
    real = pipe.runtime.velocity

    def velocity(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return real(*args, **kwargs)

    pipe.runtime.velocity = velocity
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        pipe.network_threads = 2
        pipe(templates.make("skirt"), seed=0, collide=False, relax=0)
        assert seen and set(seen) == {2} and torch.get_num_threads() == 1  # restored for the stages after
    finally:
        torch.set_num_threads(before)
