"""The shipped example is what the code that made it makes today."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import REPO, distance_to_mesh, sample_surface

from diffgi.obj_io import read_obj
from diffgi.shapes import skirt_mesh


def test_shipped_skirt_matches_its_generator():
    shipped = read_obj(REPO / "resources" / "examples" / "skirt.obj")
    made = skirt_mesh()
    assert shipped.group_names == made.group_names
    # the same surface and UV layout; the exact triangulation is pinned by tests/test_fingerprints.py
    assert len(made.faces_f3) == pytest.approx(len(shipped.faces_f3), rel=0.01)
    for g in range(len(made.group_names)):
        a, b = (_group_area_and_uv_box(m, g) for m in (shipped, made))
        assert b[0] == pytest.approx(a[0], rel=1e-3) and np.abs(b[1] - a[1]).max() < 1e-6, made.group_names[g]
    assert distance_to_mesh(sample_surface(shipped, 5000), made).max() < 1e-6
    assert distance_to_mesh(sample_surface(made, 5000, seed=1), shipped).max() < 1e-6


def _group_area_and_uv_box(mesh, g: int) -> tuple[float, np.ndarray]:
    """Surface area of a group (m^2) and the ``(2, 2)`` box of its UVs."""
    sel = mesh.face_groups_f == g
    tri = mesh.verts_v3[mesh.faces_f3[sel]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    uv = mesh.uvs_t2[mesh.face_uvs_f3[sel]].reshape(-1, 2)
    return float(area), np.stack([uv.min(axis=0), uv.max(axis=0)])


def test_shipped_patterns_match_the_templates():
    from diffgi.garment import templates
    from diffgi.garment.io.native import load_pattern, pattern_to_dict

    for family in templates.FAMILIES:
        shipped = load_pattern(REPO / "resources" / "examples" / "patterns" / f"{family}.json")
        assert pattern_to_dict(shipped) == pattern_to_dict(templates.make(family)), family


def test_the_docs_screenshot_shows_a_draped_template():
    """docs/studio-window.png is made by ``diffgi-studio resources/examples/patterns/tee.json --screenshot ...``."""
    from PIL import Image

    from app.ui.colours import panel_rgb

    img = np.asarray(Image.open(REPO / "docs" / "studio-window.png").convert("RGB")).astype(int)
    assert img.shape[0] >= 600 and img.shape[1] >= 1000
    assert img.reshape(-1, 3).std(axis=0).min() > 20  # not blank
    for k in range(6):  # the tee's six panel colours, on the canvas and on the garment
        assert (np.abs(img - np.asarray(panel_rgb(k))).sum(axis=2) < 30).sum() > 100, k
