"""The preview of a local edit decodes only the window of the latent cells it re-sampled."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from helpers import tiny_drape_pipeline

from diffgi.garment import templates
from diffgi.pipeline import Edit


@pytest.fixture(scope="module")
def drape_pipe():
    return tiny_drape_pipeline()


@pytest.fixture(scope="module")
def tees():
    design = templates.Design()
    tee = templates.make("tee", design=design)
    shorter = templates.make("tee", design=dataclasses.replace(design, sleeve_length=design.sleeve_length - 4))
    return tee, shorter, tuple(n for n in tee.panel_names if "sleeve" in n)[:2]


def test_keeping_a_result_for_edits_changes_no_drape(drape_pipe, tees):
    tee = tees[0]
    plain = drape_pipe(tee, seed=3)
    kept = drape_pipe(tee, seed=3, keep_for_edits=True)
    assert torch.equal(plain.latent, kept.latent)
    # the recording decoder sums its GroupNorm statistics in another order: 1.3e-5 m apart at most on an AVX-512 host
    np.testing.assert_allclose(kept.gi.position, plain.gi.position, atol=5e-5)


def test_a_region_decode_holds_the_rest_and_decodes_the_window(drape_pipe, tees, monkeypatch):
    """The tiny random decoder sees about 8.5 latent cells around a pixel: with a halo that wide the window is its
    whole decode but for the GroupNorm statistics of the cells outside it."""
    import diffgi.region_edit

    monkeypatch.setattr(diffgi.region_edit, "REGION_HALO", 9)
    monkeypatch.setattr(diffgi.region_edit, "REGION_SHARE", 1.0)
    tee, shorter, sleeves = tees
    first = drape_pipe(tee, seed=5, keep_for_edits=True, collide=False)
    quick = drape_pipe(shorter, seed=5, edit=Edit(first, sleeves), ensemble=1, relax=0, collide=False,
                       region_decode=True)
    whole = drape_pipe(shorter, seed=5, edit=Edit(first, sleeves), ensemble=1, relax=0, collide=False)
    assert torch.equal(quick.latent, whole.latent)
    boxes = drape_pipe._windows(drape_pipe.edit_mask([quick.gi.chart, first.gi.chart],
                                                     [tee.panel_names.index(s) for s in sleeves]), Edit(first, sleeves))
    inside = np.zeros(quick.gi.chart.shape, dtype=bool)
    for (a, b), (c, e) in boxes:
        inside[8 * a:8 * b, 8 * c:8 * e] = True
    assert 0 < inside.mean() < 0.5
    assert np.array_equal(quick.gi.position[:, ~inside], first.gi.position[:, ~inside])  # held, bit for bit
    win = inside & (quick.gi.chart >= 0)
    moved = np.abs(whole.gi.position[:, win] - first.gi.position[:, win]).mean()
    off = np.abs(quick.gi.position[:, win] - whole.gi.position[:, win]).mean()
    assert off < 0.5 * moved, (off, moved)  # the window shows the edit: nearer the whole decode than before it


def test_without_kept_statistics_the_decode_is_whole(drape_pipe, tees):
    tee, shorter, sleeves = tees
    first = drape_pipe(tee, seed=7, collide=False)
    asked = drape_pipe(shorter, seed=7, edit=Edit(first, sleeves), ensemble=1, relax=0, collide=False,
                       region_decode=True)
    whole = drape_pipe(shorter, seed=7, edit=Edit(first, sleeves), ensemble=1, relax=0, collide=False)
    assert np.array_equal(asked.gi.position, whole.gi.position)
