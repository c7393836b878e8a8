"""Arranging in the window: the Place dock, arrange all, suggested seams, the arrangement in 3D and the
plausibility check of each drape; every edit undoable and saved."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import garment_builders as G
import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from app.model.project import Project, load_project, save_project  # noqa: E402
from diffgi.garment import templates as T  # noqa: E402

TIMEOUT = 60_000


def _drawn(pattern) -> Project:
    from app.model.project import arrange

    return Project(pattern, arrange(pattern))


def _click_panel(qtbot, canvas, corners) -> None:
    from PySide6.QtCore import Qt

    canvas.set_tool("draw")
    for x, y in corners:
        qtbot.mouseClick(canvas.view.viewport(), Qt.MouseButton.LeftButton, pos=canvas.cm_to_view(x, y))
    with qtbot.waitSignal(canvas.edited, timeout=TIMEOUT):
        x, y = corners[0]
        qtbot.mouseClick(canvas.view.viewport(), Qt.MouseButton.LeftButton, pos=canvas.cm_to_view(x + 0.2, y + 0.1))


def _click_seam(qtbot, canvas, a: tuple[str, int], b: tuple[str, int]) -> None:
    from PySide6.QtCore import Qt

    canvas.set_tool("sew")
    qtbot.mouseClick(canvas.view.viewport(), Qt.MouseButton.LeftButton, pos=canvas.edge_view_pos(*a, 0.5))
    with qtbot.waitSignal(canvas.edited, timeout=TIMEOUT):
        qtbot.mouseClick(canvas.view.viewport(), Qt.MouseButton.LeftButton, pos=canvas.edge_view_pos(*b, 0.5))


def test_a_tube_skirt_drawn_in_the_canvas_is_arranged_and_drapes_plausibly(window, qtbot):
    """Drawn from scratch by clicks: two rectangles, sewn up both sides, arranged with no placement given, then
    draped by the physics (coarse cloth)."""
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.layout import panel_positions

    window.set_project(Project(replace(G.tube_skirt(), panels=(), seams=())))
    window.canvas.resize(900, 600)
    window.canvas.fit()
    w = G.tube_skirt().panels[0].vertices[1][0]
    _click_panel(qtbot, window.canvas, [(0, 0), (w, 0), (w, 60), (0, 60)])
    _click_panel(qtbot, window.canvas, [(w + 10, 0), (2 * w + 10, 0), (2 * w + 10, 60), (w + 10, 60)])
    _click_seam(qtbot, window.canvas, ("panel 1", 1), ("panel 2", 3))
    _click_seam(qtbot, window.canvas, ("panel 1", 3), ("panel 2", 1))
    drawn = window.project.pattern
    assert drawn.panel_names == ["panel 1", "panel 2"] and len(drawn.seams) == 2
    window.arrange_all()
    arranged = window.project.pattern
    built = auto_arrange(G.tube_skirt()).pattern  # the same garment, built in code
    for a, b in zip(arranged.panels, built.panels, strict=True):
        corners = np.asarray(a.vertices) - np.asarray(a.vertices).min(axis=0)
        start = panel_positions(a, np.asarray(a.vertices))
        assert np.abs(start - panel_positions(b, corners + np.asarray(b.vertices).min(axis=0))).max() < 0.01
    pytest.importorskip("newton")
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import DrapeSettings, drape
    from diffgi.garment.quality import plausibility

    body = mannequin()
    result = drape(arranged, body, DrapeSettings(max_area_cm2=15.0, spacing_cm=4.0, settle_frames=60))
    report = plausibility(result.to_uvmesh(), body, result.seam_gap)
    assert report.plausible, report.problems


def test_a_design_from_the_design_space_arrives_arranged_on_its_body(window, qtbot):
    body = T.Body(height=180.0, bust=96.0)
    before = window.project
    with qtbot.waitSignal(window.drape_done, timeout=TIMEOUT):
        window.new_from_design("hoodie", 3, body)
    p = window.project.pattern
    assert {"hood_left", "hood_right"} <= set(p.panel_names)
    assert all(q.wrap is not None or any(q.translation) for q in p.panels)  # every panel placed
    assert window.project.body_measurements == body
    assert np.ptp(window.viewport.body.verts_v3[:, 1]) == pytest.approx(1.80, abs=0.005)  # the mannequin is it
    window.undo.undo()
    assert window.project == before


def test_arrange_all_places_every_panel_and_undoes(window, qtbot):
    window.set_project(_drawn(G.tube_skirt()))
    assert all(p.wrap is None for p in window.project.pattern.panels)
    window.arrange_all()
    placed = window.project.pattern
    assert all(p.wrap is not None for p in placed.panels)
    z = [p.translation[2] for p in placed.panels]
    assert z[0] > 0 > z[1]  # the first piece at the front, its twin at the back
    window.undo.undo()
    assert all(p.wrap is None for p in window.project.pattern.panels)
    window.undo.redo()
    assert window.project.pattern == placed


def test_the_place_dock_puts_the_selected_panel_at_the_chosen_point(window, qtbot, tmp_path):
    window.set_project(_drawn(G.poncho()))
    window.place_dock.show()
    window.place_dock.raise_()
    qtbot.waitUntil(lambda: window.placement.points.count() > 20, timeout=TIMEOUT)
    window.canvas.select_panel("panel 2")
    window.placement.choose("back_chest")
    window.placement.inside.setChecked(False)
    window.placement.place.click()
    p = window.project.pattern.panel("panel 2")
    assert p.translation[2] < 0 and p.wrap is not None and p.wrap.radius > 0
    assert abs(p.rotation[1]) == pytest.approx(180.0, abs=1e-6) or abs(p.rotation[0]) == pytest.approx(180.0)
    window.placement.inside.setChecked(True)
    window.placement.wrap.setChecked(False)
    window.placement.place.click()
    q = window.project.pattern.panel("panel 2")
    assert q.wrap is None and q.translation != p.translation
    save_project(tmp_path / "placed.dgs", window.project)
    assert load_project(tmp_path / "placed.dgs").pattern == window.project.pattern  # saved with the project
    window.undo.undo()
    assert window.project.pattern.panel("panel 2") == p


def test_a_click_on_the_mannequin_chooses_the_nearest_arrangement_point(window, qtbot):
    import vtk

    from diffgi.garment.arrange.auto import body_points

    window.set_project(_drawn(G.tube_skirt()))
    window.place_dock.show()
    points = body_points(window.project.body_measurements)
    assert window.pick_point_at(points["left_shoulder"].position / 100) == "left_shoulder"
    assert window.placement.points.currentData() == "left_shoulder"
    # a real click: the front hip point seen from the front, projected to the 3D view's pixels
    window.viewport.camera("front")
    window.placement.pick.setChecked(True)
    target = points["front_hip"].position / 100
    c = vtk.vtkCoordinate()
    c.SetCoordinateSystemToWorld()
    c.SetValue(*target)
    x, y = c.GetComputedDisplayValue(window.viewport.plotter.renderer)
    window.viewport.plotter.iren._mouse_left_button_click(int(x), int(y))
    assert window.placement.points.currentData() in ("front_hip", "front_waist")  # the body under the click
    window.placement.pick.setChecked(False)
    window.viewport.plotter.iren._mouse_left_button_click(int(x), int(y) + 80)
    assert window.placement.points.currentData() in ("front_hip", "front_waist")  # picking off: no change


def test_suggested_seams_are_sewn_when_accepted(window):
    dress = T.make("dress")
    window.set_project(_drawn(replace(dress, seams=())))
    assert window.suggest_seams_dialog(accept=False) == [] and window.project.pattern.seams == ()
    sewn = window.suggest_seams_dialog(accept=True)
    assert sewn and window.project.pattern.seams == tuple(sewn)
    truth = {frozenset([(s.panel_a, s.edge_a), (s.panel_b, s.edge_b)]) for s in dress.seams}
    got = {frozenset([(s.panel_a, s.edge_a), (s.panel_b, s.edge_b)]) for s in sewn}
    assert truth <= got
    window.undo.undo()
    assert window.project.pattern.seams == ()


def test_suggestions_are_drawn_dashed_on_the_canvas_while_the_dialog_is_open(window, qtbot):
    from PySide6.QtCore import Qt, QTimer
    from PySide6.QtWidgets import QApplication

    from app.ui.colours import SUGGESTION_RGB

    window.set_project(_drawn(replace(T.make("skirt"), seams=())))
    window.canvas.fit()
    seen = {}

    def look_then_accept():
        dialog = QApplication.activeModalWidget()
        seen["ticked"] = sum(dialog.list.item(i).checkState() == Qt.CheckState.Checked
                             for i in range(dialog.list.count()))
        seen["drawn"] = window.canvas.suggestion_count
        img = window.canvas.view.viewport().grab().toImage()
        seen["magenta"] = sum(max(abs(a - b) for a, b in zip(img.pixelColor(x, y).getRgb()[:3], SUGGESTION_RGB,
                                                              strict=True)) < 60
                              for x in range(0, img.width(), 2) for y in range(0, img.height(), 2))
        dialog.list.item(0).setCheckState(Qt.CheckState.Unchecked)
        seen["after_untick"] = window.canvas.suggestion_count
        dialog.accept()

    QTimer.singleShot(0, look_then_accept)
    sewn = window.suggest_seams_dialog()
    assert seen["ticked"] >= 2 and seen["drawn"] == 3 * seen["ticked"]  # both edges and a link, per seam
    assert seen["magenta"] > 20
    assert seen["after_untick"] == seen["drawn"] - 3
    assert len(sewn) == seen["ticked"] - 1
    assert window.canvas.suggestion_count == 0  # gone with the dialog


def test_the_arrangement_is_shown_in_3d_and_each_drape_checked(window, qtbot):
    window.set_project(_drawn(G.tube_skirt()))
    with qtbot.waitSignal(window.arrangement_shown, timeout=TIMEOUT) as shown:
        window.placement.show_arrangement.setChecked(True)
    before = shown.args[0].verts_v3.copy()
    with qtbot.waitSignal(window.arrangement_shown, timeout=TIMEOUT) as shown:
        window.arrange_all()
    after = shown.args[0].verts_v3
    assert before.shape == after.shape and not np.allclose(before, after)  # the 3D view follows the edit
    assert np.linalg.norm(after[:, [0, 2]], axis=1).max() < 0.5  # round the body, metres
    window.placement.show_arrangement.setChecked(False)
    with qtbot.waitSignal(window.plausibility_checked, timeout=TIMEOUT) as checked:
        window.request_drape()
    report = checked.args[0]
    assert report is window.last_result.report
    assert report.area_ratio and np.isfinite(report.inside_body)
    assert ("implausible" in window.plausibility_label.text()) == (not report.plausible)


def test_the_mannequin_is_the_projects_body(window, qtbot, tmp_path):
    from app.model.project import from_template
    from diffgi.garment.body import average_measurements

    tall = T.Body(height=186, inseam=86)
    with qtbot.waitSignal(window.drape_done, timeout=TIMEOUT) as done:
        window.set_project(from_template("skirt", tall))
    assert np.ptp(window.viewport.body.verts_v3[:, 1]) == pytest.approx(1.86, abs=0.005)
    hem = done.args[0].mesh.verts_v3[:, 1].max()
    assert hem > tall.waist_height / 100 - 0.25  # hangs from the tall body's waist
    fixtures = Path(__file__).resolve().parents[3].parent / "shared" / "fixtures" / "garmentcode"
    if fixtures.is_dir():
        assert window.open_path(fixtures / "shirt_mean_specification.json")
        assert window.project.body == average_measurements()
        assert np.ptp(window.viewport.body.verts_v3[:, 1]) == pytest.approx(1.72, abs=0.005)
        save_project(tmp_path / "gc.dgs", window.project)
        assert load_project(tmp_path / "gc.dgs").body == average_measurements()
