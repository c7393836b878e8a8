"""One chart layout per family: every panel in its slot, whatever the garment's other panels."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi.garment import templates
from diffgi.garment.drape_gi import drape_to_gi
from diffgi.garment.family_layout import build_slots, panel_boxes, slots_from_json, slots_to_json
from diffgi.garment.layout import flat_mesh


@pytest.fixture(scope="module")
def skirts():
    return [flat_mesh(templates.sample(seed=s, family="skirt")[3], max_area=20.0) for s in (1, 3, 7)]


def test_every_panel_of_a_family_sits_in_its_slot(skirts):
    slots = build_slots("skirt", [panel_boxes(m) for m in skirts], resolution=256, padding=4.0)
    names = set().union(*(set(m.group_names) for m in skirts))
    assert set(slots.slots) == names and slots.px_per_uv > 0
    patterns = [templates.sample(seed=s, family="skirt")[3] for s in (1, 3, 7)]
    laid = [drape_to_gi(m, p, 64, 256, layout=slots.mesh_layout(m)) for m, p in zip(skirts, patterns, strict=True)]
    packed = [drape_to_gi(m, p, 64, 256) for m, p in zip(skirts, patterns, strict=True)]
    assert {g.meta.px_per_uv for g in laid} == {slots.px_per_uv}  # one scale for the family
    assert len({g.meta.px_per_uv for g in packed}) > 1  # a garment's own packing scales it to fill the canvas
    for g in laid:
        assert set(np.unique(g.chart[g.chart >= 0])) == set(range(len(g.meta.charts)))  # every panel on the canvas
        for c in g.meta.charts:  # each panel's box is centred on its slot, whatever the garment
            x, y, w, h = slots.slots[c.name]
            size = np.subtract(c.uv_max, c.uv_min)
            centre = np.add(c.offset, size * slots.px_per_uv / 2)
            assert np.allclose(centre, [x + w * slots.px_per_uv / 2, y + h * slots.px_per_uv / 2])
    boxes = [[(*c.offset, *(np.subtract(c.uv_max, c.uv_min) * slots.px_per_uv)) for c in g.meta.charts]
             for g in laid]
    for b in boxes:  # and no two panels of a garment overlap
        for i in range(len(b)):
            for j in range(i + 1, len(b)):
                (x0, y0, w0, h0), (x1, y1, w1, h1) = b[i], b[j]
                assert x0 + w0 <= x1 + 1e-6 or x1 + w1 <= x0 + 1e-6 or y0 + h0 <= y1 + 1e-6 or y1 + h1 <= y0 + 1e-6


def test_slots_round_trip_and_name_their_errors(skirts):
    slots = build_slots("skirt", [panel_boxes(m) for m in skirts], resolution=256, padding=4.0)
    back = slots_from_json(slots_to_json({"skirt": slots}))["skirt"]
    assert back == slots
    tee = flat_mesh(templates.sample(seed=2, family="tee")[3], max_area=20.0)
    with pytest.raises(ValueError, match="has no slot for panel"):
        slots.mesh_layout(tee)
    small = build_slots("skirt", [{k: (w / 2, h / 2) for k, (w, h) in panel_boxes(skirts[0]).items()}], 256, 4.0)
    with pytest.raises(ValueError, match="larger than its skirt slot"):
        small.mesh_layout(skirts[0])
    with pytest.raises(ValueError, match="no garments of family 'coat'"):
        build_slots("coat", [])
    with pytest.raises(ValueError, match="cache: not family layouts"):
        slots_from_json('{"families": {"skirt": {"family": "skirt"}}}', "cache")
    with pytest.raises(ValueError, match="the layout places"):
        drape_to_gi(tee, templates.sample(seed=2, family="tee")[3], 64, 256, layout=slots.mesh_layout(skirts[0]))
