"""Naming a free garment's charts after the panels of its class (the panel atlas, panels.json)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from diffgi.panel_names import PanelAtlas, PanelPlace, chart_centers, name_charts

SKIRT = (PanelPlace("front", (0.0, 0.9, 0.12), 0.5, 1.0), PanelPlace("back", (0.0, 0.9, -0.12), 0.5, 1.0))
TOP = (PanelPlace("front", (0.0, 1.3, 0.12), 0.4, 1.0), PanelPlace("back", (0.0, 1.3, -0.12), 0.4, 1.0),
       PanelPlace("sleeve_l", (0.35, 1.35, 0.0), 0.1, 0.9), PanelPlace("sleeve_r", (-0.35, 1.35, 0.0), 0.1, 0.9))
ATLAS = PanelAtlas({"skirt": SKIRT, "top": TOP})


def test_charts_take_the_names_of_the_nearest_panels_once_each():
    centers = np.array([[0.0, 0.88, -0.1], [0.02, 0.91, 0.1], [1.0, 0.0, 0.0]])  # back, front, far away
    assert name_charts(centers, SKIRT) == ["back", "front", "chart_2"]
    two_fronts = np.array([[0.0, 0.9, 0.11], [0.0, 0.9, 0.13]])
    names = name_charts(two_fronts, SKIRT)  # each name once; the back is 0.23-0.25 m away, out of reach
    assert sorted(names) in (["chart_1", "front"], ["chart_0", "front"])
    assert name_charts(two_fronts, SKIRT, max_distance=0.3) == ["back", "front"]  # least total: 0.23 + 0.01 m
    assert ATLAS.names("dress", centers) == ["chart_0", "chart_1", "chart_2"]  # a class it does not know


def test_the_best_fitting_class_names_an_image_garment():
    top = np.array([[0.0, 1.31, 0.11], [0.0, 1.29, -0.12], [0.36, 1.34, 0.0], [-0.34, 1.36, 0.0]])
    assert ATLAS.best_class(top, np.array([0.4, 0.4, 0.1, 0.1])) == "top"
    assert ATLAS.best_class(top[:2] - [0, 0.4, 0], np.array([0.5, 0.5])) == "skirt"
    assert ATLAS.best_class(top[:0], np.zeros(0)) is None and PanelAtlas({}).best_class(top, np.ones(4)) is None


def test_chart_centers_and_shares():
    pos = np.zeros((3, 4, 4))
    pos[1] = np.arange(16).reshape(4, 4)
    chart = -np.ones((4, 4), int)
    chart[0, :2], chart[3, :] = 0, 1
    centers, shares = chart_centers(pos, chart, 3)
    assert centers[:, 1].tolist() == [0.5, 13.5, 0.0] and shares.tolist() == [1 / 3, 2 / 3, 0.0]


def test_the_atlas_round_trips_and_bad_files_are_named(tmp_path):
    back = PanelAtlas.from_json(ATLAS.to_json())
    assert back.classes["top"][2] == TOP[2] and list(back.classes) == ["skirt", "top"]
    (tmp_path / "panels.json").write_text(ATLAS.to_json())
    assert PanelAtlas.load(tmp_path) == back and PanelAtlas.load(tmp_path / "none") is None
    for text, needle in [("[", "not valid JSON"), ("[]", "expected"), ('{"classes": {"a": 1}}', "list of panels"),
                         (json.dumps({"classes": {"a": [{"name": "x", "center": [0, 1]}]}}), "three numbers"),
                         (json.dumps({"classes": {"a": [{"name": "x", "center": [0, 1, 2], "share": 2}]}}),
                          r"in \[0, 1\]"), (json.dumps({"classes": {"a": [{"center": [0, 1, 2]}]}}), "name")]:
        with pytest.raises(ValueError, match=needle):
            PanelAtlas.from_json(text, "p.json")
