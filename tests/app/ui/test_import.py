"""Importing CAD files into the window: a graded DXF asks for its size (the sample size offered), the pieces come
in at their true size, and the status bar says the units and the size."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from helpers import REPO  # noqa: E402

sys.path.insert(0, str(REPO / "tests" / "diffgi" / "garment"))
import dxf_corpus  # noqa: E402


@pytest.fixture(scope="module")
def graded(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("corpus")
    return dxf_corpus.build(folder)["graded_blocks"][0]


def _scene_size_cm(w, name: str) -> np.ndarray:
    item = w.canvas.panel_item(name)
    rect = item.mapRectToScene(item.path().boundingRect())  # the outline itself, without pen and labels
    return np.array([rect.width(), rect.height()])


def test_a_graded_dxf_asks_for_its_size_and_opens_it_at_true_size(qtbot, window, graded):
    asked = []

    def choose(sizes, default, name):
        asked.append((sizes, default, name))
        return "42"

    window.choose_size = choose
    assert window.open_path(graded)
    assert asked == [(["34", "36", "38", "40", "42"], "38", graded.name)]
    assert sorted(window.project.pattern.panel_names) == ["BACK", "FACING", "FRONT", "POCKET"]
    front = window.project.pattern.panel("FRONT")
    true = np.ptp(dxf_corpus.skirt_truth(), axis=0) * 1.06  # size 42: 6% over the sample size
    assert np.abs(np.ptp(front.outline(), axis=0) - true).max() < 0.01
    # on the canvas (1 scene unit = 1 cm)
    assert np.abs(_scene_size_cm(window, "FRONT") - true).max() < 0.01
    message = window.statusBar().currentMessage()
    assert "units mm" in message and "size 42 of 5" in message
    assert window.import_report.size == "42"


def test_cancelling_the_size_choice_opens_nothing(qtbot, window, graded):
    window.new_from_template("skirt")
    before = window.project
    window.choose_size = lambda sizes, default, name: None
    assert not window.open_path(graded)
    assert window.project == before


def test_a_size_given_up_front_is_not_asked_for(qtbot, window, graded):
    window.choose_size = lambda *a: pytest.fail("asked")
    assert window.open_path(graded, size="34")
    assert window.import_report.size == "34"


def test_the_pieces_marks_are_drawn(qtbot, window, tmp_path):
    path = dxf_corpus.build(tmp_path)["lines_arcs_no_turn_points"][0]
    assert window.open_path(path)
    marks = window.canvas.panel_item("SKIRT").marks
    assert len(marks["notch"]) == 1 and len(marks["hole"]) == 3 and len(marks["grain"]) == 5
    tick = marks["notch"][0].line()
    assert (tick.x1(), -tick.y1()) == pytest.approx((25.0, 0.0), abs=1e-6)  # on the hem, mid-way
    assert -tick.y2() == pytest.approx(1.0)  # into the panel
