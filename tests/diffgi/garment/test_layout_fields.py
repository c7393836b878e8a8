"""The pattern's TSDF, chart map and placement made panel by panel, and kept per panel between edits."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from diffgi.garment import layout as lay
from diffgi.garment import templates
from diffgi.garment.io.garmentcode import load_garmentcode
from diffgi.garment.layout import chart_map, outline_segments, pattern_fields, pattern_layout, placement_map
from diffgi.tsdf import exact_tsdf, polygon_mask


def _all_at_once(pattern, layout, resolution, truncation=15.0):
    """The TSDF of every outline segment in one field, and the chart map by panel masks (the definition)."""
    factor = layout.resolution / resolution
    seg, _ = outline_segments(pattern, layout, resolution)
    tsdf = exact_tsdf(seg, polygon_mask(seg, resolution), truncation / factor) * np.float32(factor)
    return tsdf, np.where(tsdf > 0, chart_map(pattern, layout, resolution), -1)


@pytest.mark.parametrize("family", templates.FAMILIES)
def test_panel_by_panel_is_the_whole_patterns_field(family):
    pattern = templates.make(family)
    layout = pattern_layout(pattern, 1024)
    lay._panel_tsdf.cache_clear()
    tsdf, chart = pattern_fields(pattern, layout, 256)
    want_tsdf, want_chart = _all_at_once(pattern, layout, 256)
    assert np.abs(tsdf - want_tsdf).max() <= 1e-5 and (chart == want_chart).all()
    assert (tsdf > 0).sum() > 1000 and tsdf.dtype == np.float32 and chart.dtype == np.int32


def test_garmentcode_patterns_too(garmentcode_dir):
    for path in sorted(garmentcode_dir.glob("*.json")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # their seam-length notes
            pattern = load_garmentcode(path)
        layout = pattern_layout(pattern, 1024)
        tsdf, chart = pattern_fields(pattern, layout, 256)
        want_tsdf, want_chart = _all_at_once(pattern, layout, 256)
        assert np.abs(tsdf - want_tsdf).max() <= 1e-5 and (chart == want_chart).all(), path.name


def test_an_edit_of_one_panel_recomputes_that_panel_alone():
    pattern = templates.make("tee")
    layout = pattern_layout(pattern, 1024)
    lay._panel_tsdf.cache_clear()
    lay._panel_placement.cache_clear()
    _, chart = pattern_fields(pattern, layout, 256)
    placement_map(pattern, layout, chart)
    k = pattern.panel_names.index("front")
    front = pattern.panels[k]
    vertices = list(front.vertices)
    vertices[1] = (vertices[1][0] + 0.7, vertices[1][1] - 0.4)  # a small move: it still fits the same layout
    edited = replace(pattern, panels=tuple(replace(p, vertices=tuple(vertices)) if p is front else p
                                           for p in pattern.panels))
    misses = lay._panel_tsdf.cache_info().misses, lay._panel_placement.cache_info().misses
    tsdf, chart = pattern_fields(edited, layout, 256)
    place = placement_map(edited, layout, chart)
    assert lay._panel_tsdf.cache_info().misses == misses[0] + 1
    assert lay._panel_placement.cache_info().misses == misses[1] + 1
    want_tsdf, want_chart = _all_at_once(edited, layout, 256)
    assert np.abs(tsdf - want_tsdf).max() <= 1e-5 and (chart == want_chart).all()
    lay._panel_placement.cache_clear()  # the placement computed afresh is the same
    assert np.array_equal(place, placement_map(edited, layout, chart))
