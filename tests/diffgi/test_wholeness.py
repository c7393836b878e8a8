"""Wholeness of a generated surface: panels that meet make one piece; specks and strays count against it."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi.wholeness import WHOLE_STRAY, area_spread, layered_share, wholeness


def _square(x0: float, y0: float, size: float, n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A flat ``n`` x ``n`` grid of quads (two triangles each) in the z = 0 plane, metres."""
    g = np.linspace(0.0, size, n + 1)
    xx, yy = np.meshgrid(g + x0, g + y0)
    verts = np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)
    faces = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return verts, np.asarray(faces)


def _surface(*squares):
    verts, faces, charts = [], [], []
    offset = 0
    for k, (v, f) in enumerate(squares):
        verts.append(v)
        faces.append(f + offset)
        charts.append(np.full(len(f), k))
        offset += len(v)
    return np.concatenate(verts), np.concatenate(faces), np.concatenate(charts)


def test_panels_that_meet_along_a_seam_are_one_piece():
    # two 20 cm panels 1 cm apart (a decoded seam left open) and a third 10 cm away from both
    w = wholeness(*_surface(_square(0, 0, 0.2), _square(0.21, 0, 0.2)))
    assert (w.charts, w.panels, w.specks, w.pieces) == (2, 2, 0, 1) and w.stray_share == 0 and w.whole
    w = wholeness(*_surface(_square(0, 0, 0.2), _square(0.21, 0, 0.2), _square(0.6, 0, 0.2)))
    assert w.pieces == 2 and w.stray_share == pytest.approx(1 / 3) and not w.whole
    assert wholeness(*_surface(_square(0, 0, 0.2), _square(0.21, 0, 0.2)), reach=0.005).pieces == 2


def test_specks_are_counted_and_weighed_by_area():
    # a 1 cm speck far from a 30 cm panel: 0.1% of the area, within the allowance
    w = wholeness(*_surface(_square(0, 0, 0.3), _square(1.0, 1.0, 0.01, n=1)))
    assert (w.panels, w.specks, w.pieces) == (1, 1, 1)
    assert w.speck_share == pytest.approx(1e-4 / (0.09 + 1e-4)) and w.whole
    many = [_square(1.0 + 0.1 * k, 1.0, 0.04, n=1) for k in range(8)]  # 8 specks of 16 cm^2: 1.6% each, 12% in all
    w = wholeness(*_surface(_square(0, 0, 0.3), *many), min_share=0.02)
    assert w.specks == 8 and w.speck_share == pytest.approx(0.0128 / 0.1028) and w.speck_share > WHOLE_STRAY
    assert w.pieces == 1 and not w.whole
    assert w.to_dict()["whole"] is False and w.to_dict()["pieces"] == 1


def test_a_crumpled_or_folded_surface_is_not_whole_though_in_one_piece():
    v, f, c = _surface(_square(0, 0, 0.3, n=30))
    canvas = v[:, :2].copy()  # a flat sheet's canvas is the sheet itself
    w = wholeness(v, f, c, canvas)
    assert w.folds == 0.0 and w.spread == pytest.approx(1.0) and w.layered == 0.0 and w.whole
    rng = np.random.default_rng(0)
    crumpled = v + rng.normal(0.0, 0.01, v.shape)  # 1 cm of noise on 1 cm pixels
    w = wholeness(crumpled, f, c, canvas)
    assert w.pieces == 1 and w.stray_share == 0 and (w.folds > 0.03 or w.spread > 1.5) and not w.whole
    folded = v.copy()
    right = folded[:, 0] > 0.15
    folded[right, 0] = 0.3 - folded[right, 0]  # the right half folded onto the left, 3 mm above it
    folded[right, 2] = 0.003
    w = wholeness(folded, f, c, canvas)
    assert w.pieces == 1 and w.layered > 0.5 and not w.whole
    assert layered_share(folded, f, c, None) == 0.0  # without the canvas only other charts count
    assert area_spread(folded, f) == pytest.approx(1.0)


def test_bad_surfaces():
    v, f = _square(0, 0, 0.1)
    with pytest.raises(ValueError, match="at least one"):
        wholeness(v, f[:0], np.zeros(0))
    with pytest.raises(ValueError, match="charts"):
        wholeness(v, f, np.zeros(3))
    with pytest.raises(ValueError, match="reach"):
        wholeness(v, f, np.zeros(len(f)), reach=-1.0)
    with pytest.raises(ValueError, match="no area"):
        wholeness(np.zeros_like(v), f, np.zeros(len(f)))
