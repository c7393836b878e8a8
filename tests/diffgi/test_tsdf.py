"""TSDF zero levels against the true outlines (the issue's subpixel criteria)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from skimage.measure import find_contours

from diffgi.tsdf import (
    downsample,
    edt_tsdf,
    exact_tsdf,
    grid_crossings,
    point_segment_distance,
    polygon_mask,
    subdivide_segments,
)


def _segments(points: np.ndarray) -> np.ndarray:
    return np.stack([points, np.roll(points, -1, axis=0)], axis=1)


def _circle(n=96, r=70.0, c=(120.2, 130.7)):
    t = np.arange(n) * 2 * np.pi / n
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


def _quad():
    return np.array([[60.2, 50.7], [200.1, 70.3], [190.6, 210.2], [40.3, 190.9]])


def _star(n=7, r0=90.0, r1=50.0, c=(128.3, 127.6), rot=0.3):
    t = np.arange(2 * n) * np.pi / n + rot
    r = np.where(np.arange(2 * n) % 2 == 0, r0, r1)
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


def _turning_angles(poly):
    d_in = poly - np.roll(poly, 1, axis=0)
    d_out = np.roll(poly, -1, axis=0) - poly
    cos = (d_in * d_out).sum(1) / np.linalg.norm(d_in, axis=1) / np.linalg.norm(d_out, axis=1)
    return np.arccos(np.clip(cos, -1, 1))


def _zero_level_error(field, seg, scale=1.0):
    """Distance of every marching-squares contour vertex to the outline (pixels of the outline)."""
    pts = (np.concatenate(find_contours(field, 0))[:, ::-1] + 0.5) * scale
    return point_segment_distance(pts, np.broadcast_to(seg[None], (len(pts),) + seg.shape)).min(axis=1), pts


@pytest.mark.parametrize("shape", [_circle, _quad])
def test_exact_zero_level_within_a_hundredth_of_a_pixel(shape):
    seg = _segments(shape())
    inside = polygon_mask(seg, 256)
    tsdf = exact_tsdf(seg, inside, truncation=15 / 4)
    err, _ = _zero_level_error(tsdf, seg)
    assert err.max() < 0.01


def test_exact_zero_level_on_an_acute_star():
    seg = _segments(_star())
    tsdf = exact_tsdf(seg, polygon_mask(seg, 256), truncation=15 / 4)
    err, _ = _zero_level_error(tsdf, seg)
    assert err.max() < 0.05  # the sharp tips over-constrain a one-channel field
    assert np.percentile(err, 99) < 0.01


def test_snapping_fixes_corners_that_plain_distances_round():
    seg = _segments(_quad())
    inside = polygon_mask(seg, 256)
    plain, _ = _zero_level_error(exact_tsdf(seg, inside, 15 / 4, snap=False), seg)
    snapped, _ = _zero_level_error(exact_tsdf(seg, inside, 15 / 4), seg)
    assert plain.max() > 0.1 > 0.01 > snapped.max()


def test_exact_values_are_distances_away_from_the_outline():
    seg = _segments(_circle())
    inside = polygon_mask(seg, 256)
    tsdf = exact_tsdf(seg, inside, truncation=10.0)
    ii, jj = np.mgrid[:256, :256]
    r = np.hypot(jj + 0.5 - 120.2, ii + 0.5 - 130.7)
    # a 96-gon lies within 70 (1 - cos(pi/96)) = 0.037 px of its circle
    truth = np.clip(70.0 - r, -10, 10)
    band = (np.abs(truth) > 2) & (np.abs(truth) < 9.5)
    assert np.abs(tsdf[band] - truth[band]).max() < 0.04
    assert (tsdf[np.abs(truth) > 10.5] == np.sign(truth[np.abs(truth) > 10.5]) * 10).all()
    assert ((tsdf > 0) == inside).all()


@pytest.mark.parametrize("shape", [_circle, _quad, _star])
def test_edt_zero_level_within_half_a_base_pixel(shape):
    poly = shape() * 4
    seg = _segments(poly)
    tsdf_base = edt_tsdf(polygon_mask(seg, 1024), 15.0)
    err, _ = _zero_level_error(tsdf_base, seg)
    assert err.max() <= 0.5 + 1e-6
    # after box downsampling to 256 the edges stay within half a base pixel
    # (corners are rounded by the staircase; they are left out here)
    err, pts = _zero_level_error(downsample(tsdf_base, 4), seg, scale=4.0)
    corners = poly[_turning_angles(poly) > np.radians(20)]
    far = np.ones(len(pts), bool)
    if len(corners):
        far = np.linalg.norm(pts[:, None] - corners[None], axis=2).min(axis=1) > 12
    assert err[far].max() <= 0.5
    assert np.percentile(err, 99) <= 0.5


def test_edt_of_degenerate_masks():
    assert (edt_tsdf(np.zeros((8, 8), bool), 3.0) == -3).all()
    assert (edt_tsdf(np.ones((8, 8), bool), 3.0) == 3).all()
    m = np.zeros((9, 9), bool)
    m[:, :4] = True
    t = edt_tsdf(m, 15.0)
    assert t[4, 3] == 0.5 and t[4, 4] == -0.5 and t[4, 0] == 3.5


def test_polygon_mask_matches_ndimage_fill():
    seg = _segments(_star())
    mask = polygon_mask(seg, 256)
    from skimage.draw import polygon

    rr, cc = polygon(_star()[:, 1] - 0.5, _star()[:, 0] - 0.5, shape=(256, 256))
    ref = np.zeros((256, 256), bool)
    ref[rr, cc] = True
    # skimage's rasteriser differs only on pixels whose centre is within 1e-9 of an edge
    assert (mask != ref).sum() <= 3
    assert ndimage.label(mask, structure=np.ones((3, 3)))[1] == 1


def test_grid_crossings_match_analytic_line():
    # a vertical edge at x = 10.3 crosses the horizontal grid edge 9.5 -> 10.5 at t = 0.8
    seg = _segments(np.array([[10.3, 2.0], [30.0, 2.0], [30.0, 20.0], [10.3, 20.0]]))
    inside = polygon_mask(seg, 32)
    a, b, t = grid_crossings(seg, inside)
    row = (a // 32 == 10) & (a % 32 == 9) & (b == a + 1)
    assert row.sum() == 1 and t[row][0] == pytest.approx(0.8)


def test_subdivide_keeps_the_outline():
    seg = np.array([[[0.0, 0.0], [3.5, 0.0]]])
    sub = subdivide_segments(seg, 1.0)
    assert len(sub) == 4
    assert np.allclose(sub[0, 0], [0, 0]) and np.allclose(sub[-1, 1], [3.5, 0])
    assert np.allclose(sub[1:, 0], sub[:-1, 1])
