"""The shipped example is what the code that made it makes today."""

from __future__ import annotations

import numpy as np
from helpers import REPO

from diffgi.obj_io import read_obj
from diffgi.shapes import skirt_mesh


def test_shipped_skirt_matches_its_generator():
    shipped = read_obj(REPO / "resources" / "examples" / "skirt.obj")
    made = skirt_mesh()
    assert shipped.group_names == made.group_names
    assert np.array_equal(shipped.faces_f3, made.faces_f3)
    assert np.abs(shipped.verts_v3 - made.verts_v3).max() < 1e-6
    assert np.abs(shipped.uvs_t2 - made.uvs_t2).max() < 1e-6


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
