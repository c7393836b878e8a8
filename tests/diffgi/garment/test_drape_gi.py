"""A garment mesh with pattern UVs as a geometry image, and its re-laid-out (rotated panels) variants."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import distance_to_mesh

from diffgi.dms import extract
from diffgi.garment import templates
from diffgi.garment.drape_gi import drape_to_gi
from diffgi.garment.layout import flat_mesh


@pytest.fixture(scope="module")
def skirt_pattern():
    return templates.sample(seed=3, family="skirt")[3]


def test_rotated_layout_is_the_same_garment(skirt_pattern):
    mesh = flat_mesh(skirt_pattern, max_area=20.0)
    n = len(skirt_pattern.panels)
    plain = drape_to_gi(mesh, skirt_pattern, 64, 256)
    turns = np.arange(1, n + 1) % 4
    turned = drape_to_gi(mesh, skirt_pattern, 64, 256, rotations=turns)
    assert [c.rotation for c in turned.meta.layout.charts] == list(turns)
    assert [c.rotation for c in plain.meta.layout.charts] == [0] * n
    assert not np.array_equal(plain.tsdf > 0, turned.tsdf > 0)
    # the surface of the re-laid-out image is the same garment, within a fraction of a (coarser) pixel
    a = extract(turned.tsdf, turned.position)
    px = 1.0 / turned.meta.layout.px_per_uv * turned.meta.layout.resolution / 64 / 100  # metres per pixel
    d = distance_to_mesh(a.verts_v3.double().numpy(), mesh)
    assert np.percentile(d, 99) < 1.0 * px
    # every chart keeps its panel
    assert sorted(set(np.unique(turned.chart)) - {-1}) == list(range(n))
