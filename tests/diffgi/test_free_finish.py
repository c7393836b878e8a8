"""The finish of a garment without a pattern: the canvas's texel density as the rest shape."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi.free_finish import finish_free, texel_scale
from diffgi.garment.quality import fold_share
from diffgi.mesh import UVMesh
from diffgi.wholeness import area_spread


def _sheet(n: int = 24, size: float = 0.48, noise: float = 0.0) -> UVMesh:
    """A flat ``n`` x ``n`` grid ``size`` metres wide whose UVs are a canvas of ``2 n`` pixels (the sheet fills a
    quarter of it), positions jittered by ``noise`` metres."""
    g = np.arange(n + 1)
    ii, jj = np.meshgrid(g, g, indexing="ij")
    uv = np.stack([jj.ravel() / (2 * n), 1 - ii.ravel() / (2 * n)], axis=1)
    verts = np.stack([jj.ravel() * size / n, ii.ravel() * size / n, np.zeros(ii.size)], axis=1)
    verts += np.random.default_rng(0).normal(0.0, noise, verts.shape)
    faces = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    faces = np.asarray(faces)
    return UVMesh(verts, faces, uv, faces.copy(), np.zeros(len(faces), dtype=np.int64), ["panel"])


def test_the_texel_scale_is_the_canvas_scale():
    assert texel_scale(_sheet()) == pytest.approx(0.48 * 2)  # metres per canvas unit: the sheet is half the canvas
    assert texel_scale(_sheet(noise=0.002)) == pytest.approx(0.96, rel=0.1)


def test_smoothing_and_the_relax_iron_out_a_rough_decode():
    rough = _sheet(noise=0.006)  # 6 mm of noise on 2 cm pixels: folded, uneven faces
    folds0, spread0 = fold_share(rough.verts_v3, rough.faces_f3), area_spread(rough.verts_v3, rough.faces_f3)
    timings: dict[str, float] = {}
    done = finish_free(rough, smooth=20, relax=40, timings=timings)
    folds, spread = fold_share(done.verts_v3, done.faces_f3), area_spread(done.verts_v3, done.faces_f3)
    assert folds < folds0 and spread < spread0 and spread < 1.5, (folds0, spread0, folds, spread)
    flat = np.abs(done.verts_v3[:, 2]).max()
    assert flat < np.abs(rough.verts_v3[:, 2]).max()
    span = done.verts_v3[:, :2].max(axis=0) - done.verts_v3[:, :2].min(axis=0)
    assert np.allclose(span, 0.48, atol=0.03)  # the relax keeps the cloth its size
    assert set(timings) == {"smooth", "relax"} and np.array_equal(done.faces_f3, rough.faces_f3)
    assert np.array_equal(finish_free(rough, 0, 0).verts_v3, rough.verts_v3)
    with pytest.raises(ValueError, match=">= 0"):
        finish_free(rough, -1, 0)
