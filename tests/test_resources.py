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
