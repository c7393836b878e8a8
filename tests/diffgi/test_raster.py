"""Rasterisation and dilation against brute-force references."""

from __future__ import annotations

import numpy as np

from diffgi.raster import barycentric_coefficients, block_reduce, dilate, rasterize, rasterize_reduced


def _brute_force(tri, res):
    """Per-pixel point-in-triangle test (the slow reference)."""
    ii, jj = np.mgrid[:res, :res]
    p = np.stack([jj + 0.5, ii + 0.5], axis=-1).reshape(-1, 2)
    covered = np.zeros(len(p), bool)
    for a, b, c in tri:
        def cross(u, v, q):
            return (v[0] - u[0]) * (q[:, 1] - u[1]) - (v[1] - u[1]) * (q[:, 0] - u[0])
        w = np.stack([cross(b, c, p), cross(c, a, p), cross(a, b, p)], axis=1)
        area = cross(a, b, c[None])[0]
        if area == 0:
            continue
        covered |= (w * np.sign(area) >= -1e-9).all(axis=1)
    return covered.reshape(res, res)


def test_coverage_matches_brute_force():
    rng = np.random.default_rng(3)
    tri = rng.uniform(-5, 70, size=(60, 3, 2))
    tri[5] = [[10, 10], [20, 20], [30, 30]]  # degenerate: covers nothing
    face, _ = rasterize(tri, 64)
    assert ((face >= 0) == _brute_force(tri, 64)).all()


def test_interpolation_is_exact_for_affine_attributes():
    rng = np.random.default_rng(4)
    tri = rng.uniform(0, 32, size=(20, 3, 2))
    coef = np.array([[0.3, -0.2, 1.0], [0.05, 0.1, -2.0]])  # attr = A @ (x, y, 1)
    attrs = np.einsum("cd,fkd->fkc", coef, np.concatenate([tri, np.ones((20, 3, 1))], axis=2))
    face, attr = rasterize(tri, 32, attrs)
    ii, jj = np.nonzero(face >= 0)
    expect = np.stack([jj + 0.5, ii + 0.5, np.ones(len(ii))], axis=1) @ coef.T
    assert np.abs(attr[ii, jj] - expect).max() < 1e-4


def test_reduced_raster_equals_full_raster_then_block_mean():
    rng = np.random.default_rng(5)
    # a fan of triangles sharing edges, as in a mesh
    centre = np.array([64.3, 60.7])
    ang = np.sort(rng.uniform(0, 2 * np.pi, 13))
    ring = centre + 40 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    tri = np.stack([np.broadcast_to(centre, ring.shape), ring, np.roll(ring, -1, axis=0)], axis=1)
    vals = rng.normal(size=(len(ring) + 1, 3))  # per-vertex values: continuous across shared edges
    k = np.arange(len(ring))
    attrs = np.stack([np.broadcast_to(vals[-1], (len(ring), 3)), vals[k], vals[(k + 1) % len(ring)]], axis=1)
    face, attr = rasterize(tri, 128, attrs)
    mean, cov = block_reduce(attr, face >= 0, 4)
    mask, mean2, cov2, face_w = rasterize_reduced(tri, 128, 4, attrs, want_mask=True)
    assert (mask == (face >= 0)).all()
    assert np.array_equal(cov, cov2)  # shared edges are not counted twice
    assert np.abs(mean - mean2)[cov > 0].max() < 1e-5
    assert ((face_w >= 0) == (cov > 0)).all()


def test_shared_edges_through_pixel_centres_are_covered_once():
    # two triangles of a square whose diagonal and sides run through pixel centres
    sq = np.array([[2.5, 2.5], [10.5, 2.5], [10.5, 10.5], [2.5, 10.5]])
    tri = np.stack([sq[[0, 1, 2]], sq[[0, 2, 3]]])
    attrs = np.ones((2, 3, 1))
    mask, mean, cov, _ = rasterize_reduced(tri, 16, 4, attrs, want_mask=True)
    face, _ = rasterize(tri, 16)
    assert (mask == (face >= 0)).all() and mask.sum() == 64  # [2.5, 10.5) x [2.5, 10.5)
    assert cov.sum() * 16 == 64 and np.allclose(mean[cov > 0], 1.0)


def test_barycentric_coefficients_reproduce_corners():
    tri = np.array([[[1.0, 2.0], [5.0, 2.5], [2.0, 7.0]]])
    coef, valid = barycentric_coefficients(tri)
    assert valid.all()
    w = np.einsum("fkd,fcd->fck", coef, np.concatenate([tri, np.ones((1, 3, 1))], axis=2))
    assert np.allclose(w[0], np.eye(3))


def test_dilation_extends_planes_and_fills_everything():
    # one big triangle mapping canvas (x, y) to 3D (x, y, 0) * 0.01
    tri_px = np.array([[[8.0, 8.0], [120.0, 8.0], [8.0, 120.0]]])
    tri_pos = np.array([[[0.08, 0.08, 0.0], [1.2, 0.08, 0.0], [0.08, 1.2, 0.0]]])
    mask, mean, cov, face_w = rasterize_reduced(tri_px, 128, 4, tri_pos)
    coef, _ = barycentric_coefficients(tri_px)
    out = dilate(mean, cov, face_w, coef, tri_pos, 4, max_extrapolate=2.0)
    assert np.isfinite(out).all()
    ii, jj = np.mgrid[:32, :32]
    centre = np.stack([(jj + 0.5) * 4 * 0.01, (ii + 0.5) * 4 * 0.01], axis=-1)
    from scipy import ndimage

    dist = ndimage.distance_transform_edt(cov == 0)
    near = (cov < 1) & (dist <= 2)
    # near the edge: the plane's linear extension, exactly
    assert np.abs(out[near][:, :2] - centre[near]).max() < 1e-5
    # far away: a copy of some filled pixel (nearest fill), so inside the extended region
    far = dist > 3
    assert np.abs(out[far][:, 2]).max() == 0
