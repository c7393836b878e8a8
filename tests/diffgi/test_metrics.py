"""Metrics against hand-computable cases."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi import metrics


def _square(z=0.0, size=1.0, n=8):
    """A flat square grid in the xy plane at height z (two triangles per cell)."""
    g = np.linspace(0, size, n + 1)
    x, y = np.meshgrid(g, g)
    verts = np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return verts, np.concatenate([np.c_[a, b, c], np.c_[a, c, d]])


def test_identical_meshes_score_perfectly():
    v, f = _square()
    s = metrics.compare_meshes(v, f, v, f)  # 100K samples: the floor of independent samplings
    assert s.cd < 5e-5 and s.f1 > 0.99 and s.hd < 0.03 and s.jsd < 5e-3 and s.emd < 0.1


def test_offset_plane_distances():
    v, f = _square()
    v2 = v + [0, 0, 0.05]  # 0.05 m is 0.1 in the reference's [-1, 1] units (half extent 0.5)
    norm = metrics.Normalisation.of(v)
    a = norm(metrics.sample_surface(v2, f, 20_000, seed=1))
    d = metrics.point_to_surface(a, norm(v), f)
    assert np.allclose(d, 0.1)
    assert metrics.surface_hausdorff(v2, f, v, f) == pytest.approx(0.1)
    s = metrics.compare_meshes(v2, f, v, f, n=20_000)
    assert s.cd == pytest.approx(2 * 0.1**2, rel=0.05)
    assert s.f1 == 0.0


def test_point_to_surface_is_exact_off_the_edges():
    v, f = _square(n=1)
    pts = np.array([[0.5, 0.5, 2.0], [2.0, 0.5, 0.0], [-1.0, -1.0, 1.0]])
    assert np.allclose(metrics.point_to_surface(pts, v, f), [2.0, 1.0, np.sqrt(3.0)])


def test_boundary_samples_lie_on_the_outline():
    v, f = _square()
    b = metrics.sample_boundary(v, f, 1000)
    on_edge = np.isclose(b[:, 0], 0) | np.isclose(b[:, 0], 1) | np.isclose(b[:, 1], 0) | np.isclose(b[:, 1], 1)
    assert on_edge.all()
    assert len(metrics.boundary_edges(f)) == 4 * 8


def test_emd_of_a_shift_and_jsd_of_disjoint_sets():
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.5, 0.5, size=(512, 3))
    assert metrics.emd(p + [0.2, 0, 0], p, n=512) == pytest.approx(0.2, abs=1e-9)
    a = rng.uniform(-1, -0.5, size=(1000, 3))
    assert metrics.jsd(a, -a) == pytest.approx(np.log(2))


def test_bad_input():
    v, f = _square()
    with pytest.raises(ValueError, match="no faces"):
        metrics.compare_meshes(v, f[:0], v, f)
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        metrics.compare_meshes(bad, f, v, f)


def test_normal_consistency_of_meshes():
    v, f = _square()
    bumped = v.copy()
    bumped[:, 2] = 0.05 * np.sin(6 * bumped[:, 0])
    assert metrics.normal_consistency(v, f, v, f, size=64) == 1.0
    assert metrics.normal_consistency(bumped, f, v, f, size=64) < 1.0
