"""Taubin smoothing: noise out, size kept, bad inputs refused."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from diffgi.smooth import TaubinSmooth


def _edges(faces: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def test_noise_goes_and_the_size_stays():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.2)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    rng = np.random.default_rng(0)
    noisy = v + rng.normal(0, 0.004, v.shape)  # 4 mm of noise on a 20 cm ball, edges about 1.6 cm
    smooth = TaubinSmooth(_edges(f), len(v))
    out = smooth(noisy, 10)
    radius = lambda x: np.linalg.norm(x, axis=1)  # noqa: E731
    assert np.abs(radius(out) - 0.2).mean() < 0.4 * np.abs(radius(noisy) - 0.2).mean()
    assert abs(radius(out).mean() - 0.2) < 0.002  # Taubin keeps the size ...
    plain = TaubinSmooth(_edges(f), len(v), lam=0.5, mu=-0.5000001)  # ... and nearly plain smoothing also
    shrink = noisy.copy()
    mean = plain._mean
    for _ in range(20):
        shrink = shrink + 0.5 * (mean @ shrink - shrink)  # Laplacian steps alone shrink the ball
    assert radius(shrink).mean() < 0.2 - 0.004 < radius(out).mean()
    assert np.array_equal(smooth(noisy, 0), noisy) and smooth(noisy, 3).dtype == np.float64


def test_isolated_vertices_stay_and_bad_inputs_are_refused():
    edges = np.array([[0, 1], [1, 2]])
    v = np.array([[0.0, 0, 0], [1, 1, 0], [2, 0, 0], [5, 5, 5]])
    out = TaubinSmooth(edges, 4)(v, 2)
    assert np.array_equal(out[3], v[3]) and not np.array_equal(out[1], v[1])
    with pytest.raises(ValueError, match="outside"):
        TaubinSmooth(np.array([[0, 4]]), 4)
    with pytest.raises(ValueError, match="0 < lam < -mu < 1"):
        TaubinSmooth(edges, 4, lam=0.5, mu=-0.4)
    with pytest.raises(ValueError, match=r"expected \(4, 3\)"):
        TaubinSmooth(edges, 4)(v[:3], 1)
    with pytest.raises(ValueError, match="iterations"):
        TaubinSmooth(edges, 4)(v, -1)
