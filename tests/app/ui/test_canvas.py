"""The 2D pattern canvas under a real X server (pytest-xvfb), driven by simulated mouse and key events."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("PySide6")

from PySide6.QtCore import QEvent, QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtGui import QImage, QKeyEvent, QWheelEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from app.model import edits  # noqa: E402
from app.model.project import Project, from_template  # noqa: E402
from app.ui.canvas import PatternCanvas  # noqa: E402
from app.ui.colours import PROBLEM_RGB, seam_rgb  # noqa: E402
from app.ui.rulers import tick_steps  # noqa: E402
from diffgi.garment.pattern import Pattern  # noqa: E402

LEFT = Qt.MouseButton.LeftButton


class Owner:
    """What the main window does with the canvas: take every edit as the new truth and show it."""

    def __init__(self, canvas: PatternCanvas, project: Project) -> None:
        self.canvas, self.edits, self.messages = canvas, [], []
        canvas.edited.connect(self._take)
        canvas.status.connect(self.messages.append)
        canvas.set_project(project)
        canvas.fit()

    def _take(self, project: Project, text: str, key) -> None:
        self.edits.append((project, text, key))
        self.canvas.set_project(project)

    @property
    def project(self) -> Project:
        return self.canvas.project


@pytest.fixture
def canvas(qtbot):
    c = PatternCanvas()
    qtbot.addWidget(c)
    c.resize(900, 600)
    c.show()
    qtbot.waitExposed(c)
    return c


@pytest.fixture(scope="module")
def tee() -> Project:
    return from_template("tee")


def _vp(canvas):
    return canvas.view.viewport()


def _drag(qtbot, canvas, a: QPoint, b: QPoint, steps: int = 4) -> None:
    qtbot.mousePress(_vp(canvas), LEFT, pos=a)
    for s in range(1, steps + 1):
        qtbot.mouseMove(_vp(canvas), QPoint(round(a.x() + (b.x() - a.x()) * s / steps),
                                            round(a.y() + (b.y() - a.y()) * s / steps)))
    qtbot.mouseRelease(_vp(canvas), LEFT, pos=b)


def _blank() -> Project:
    return Project(Pattern("blank", ()))


def test_draw_a_panel_by_clicks(qtbot, canvas):
    owner = Owner(canvas, _blank())
    canvas.set_tool("draw")
    pts = [(10, 10), (30, 10), (30, 25), (10, 25)]
    for x, y in pts:
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(x, y))
    assert owner.edits == []
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(10.2, 10.1))  # near the first point: close
    assert len(owner.edits) == 1
    project, text, key = owner.edits[0]
    assert project.pattern.panel_names == ["panel 1"] and text == "Draw panel 1" and key is None
    panel = project.pattern.panel("panel 1")
    drawn = np.asarray(panel.vertices) + np.asarray(project.offsets["panel 1"])
    assert np.abs(drawn - np.asarray(pts, float)).max() < 0.05  # clicked counter-clockwise: order kept
    assert [e.kind for e in panel.edges] == ["line"] * 4
    assert canvas.selected_panel() == "panel 1"  # the new panel gets selected
    # the next drawing gets the next free name
    for x, y in [(50, 10), (60, 10), (55, 20)]:
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(x, y))
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        qtbot.keyClick(canvas.view, Qt.Key.Key_Return)
    assert owner.project.pattern.panel_names == ["panel 1", "panel 2"]


def test_drawing_escape_cancels_and_two_points_do_not_close(qtbot, canvas):
    owner = Owner(canvas, _blank())
    canvas.set_tool("draw")
    for x, y in [(10, 10), (30, 10)]:
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(x, y))
    qtbot.keyClick(canvas.view, Qt.Key.Key_Return)
    assert owner.edits == [] and "three points" in owner.messages[-1]
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(20, 30))
    qtbot.keyClick(canvas.view, Qt.Key.Key_Escape)
    qtbot.keyClick(canvas.view, Qt.Key.Key_Return)
    assert owner.edits == []


def test_draw_with_a_drag_makes_a_curve(qtbot, canvas):
    owner = Owner(canvas, _blank())
    canvas.set_tool("draw")
    for x, y in [(10, 10), (30, 10)]:
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(x, y))
    _drag(qtbot, canvas, canvas.cm_to_view(30, 25), canvas.cm_to_view(40, 18))  # edge 1 into (30, 25) curves
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        qtbot.mouseDClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(10, 25))  # adds (10, 25) and closes
    project = owner.edits[-1][0]
    panel = project.pattern.panel("panel 1")
    off = np.asarray(project.offsets["panel 1"])
    assert np.abs(np.asarray(panel.vertices) + off - [(10, 10), (30, 10), (30, 25), (10, 25)]).max() < 0.05
    assert [e.kind for e in panel.edges] == ["line", "quadratic", "line", "line"]
    assert np.allclose(np.asarray(panel.edges[1].controls[0]) + off, (40, 18), atol=0.05)


def test_drag_a_vertex_with_and_without_symmetry(qtbot, canvas, tee):
    owner = Owner(canvas, tee)
    canvas.snapping = False
    s = canvas.view.px_per_cm()
    a = canvas.vertex_view_pos("front", 3)
    _drag(qtbot, canvas, a, a + QPoint(30, -20))
    assert len(owner.edits) >= 2 and {key for _, _, key in owner.edits} == {owner.edits[0][2]} != {None}
    assert owner.edits[0][1] == "Move point 3 of front"
    front = owner.project.pattern.panel("front")
    assert np.allclose(front.vertices[3], (20 + 30 / s, 62 + 20 / s), atol=1e-6)
    assert front.vertices[6] == tee.pattern.panel("front").vertices[6]  # free editing: the mirror stays
    assert owner.project.offsets == tee.offsets
    # symmetric editing (through the context menu) of the template's front: the mirror vertex follows
    canvas.set_project(tee)
    menu = canvas.context_menu(canvas.cm_to_view(*(np.asarray(tee.offsets["front"]) + (0, 30))))
    action = next(a for a in menu.actions() if a.text() == "Symmetric editing")
    assert not action.isChecked()
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        action.trigger()
    assert owner.project.symmetric == {"front"}
    first_key = owner.edits[0][2]
    n = len(owner.edits)
    canvas.snapping = True
    a = canvas.vertex_view_pos("front", 3)
    _drag(qtbot, canvas, a, a + QPoint(-25, 15))
    keys = {key for _, _, key in owner.edits[n:]}
    assert len(keys) == 1 and keys != {first_key}
    front = owner.project.pattern.panel("front")
    ox = owner.project.offsets["front"][0]
    assert np.allclose(np.asarray(front.vertices[3]) + (ox, 0), np.round(np.asarray(front.vertices[3]) + (ox, 0)))
    assert np.allclose(front.vertices[6], (-front.vertices[3][0], front.vertices[3][1]))  # the mirror follows


def test_a_click_without_motion_edits_nothing(qtbot, canvas, tee):
    owner = Owner(canvas, tee)
    with qtbot.assertNotEmitted(canvas.edited):
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.vertex_view_pos("back", 2))
        qtbot.keyClick(canvas.view, Qt.Key.Key_Escape)
    assert canvas.selected_panel() == "back" and canvas.selected_vertex() == 2
    assert owner.edits == []


def test_insert_a_vertex_by_double_click_and_delete_it(qtbot, canvas, tee):
    owner = Owner(canvas, tee)
    s = canvas.view.px_per_cm()
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        qtbot.mouseDClick(_vp(canvas), LEFT, pos=canvas.edge_view_pos("front", 0, 0.25))
    front = owner.project.pattern.panel("front")
    assert len(front.vertices) == 9
    assert np.allclose(front.vertices[1], (-13.5, 0.0), atol=1.0 / s)
    assert len(owner.project.pattern.seams) == len(tee.pattern.seams)
    # Delete with only the panel selected does nothing
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(*(np.asarray(tee.offsets["front"]) + (0, 30))))
    assert canvas.selected_panel() == "front" and canvas.selected_vertex() is None
    with qtbot.assertNotEmitted(canvas.edited):
        qtbot.keyClick(canvas.view, Qt.Key.Key_Delete)
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.vertex_view_pos("front", 1))
    assert canvas.selected_vertex() == 1
    with qtbot.waitSignal(canvas.edited, timeout=2000) as blocker:
        qtbot.keyClick(canvas.view, Qt.Key.Key_Delete)
    assert blocker.args[1] == "Delete point 1 of front"
    assert owner.project.pattern == tee.pattern


def test_deleting_below_three_vertices_is_a_status_message(qtbot, canvas):
    owner = Owner(canvas, edits.add_panel(_blank(), "tri", [(0, 0), (10, 0), (5, 8)]))
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.vertex_view_pos("tri", 2))
    with qtbot.assertNotEmitted(canvas.edited):
        qtbot.keyClick(canvas.view, Qt.Key.Key_Backspace)
    assert "at least three" in owner.messages[-1]


def test_sew_two_edges_and_refuse_a_sewn_one(qtbot, canvas, tee):
    owner = Owner(canvas, tee)
    canvas.set_tool("sew")
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.edge_view_pos("front", 0, 0.4))
    assert owner.messages[-1].startswith("Sew: pick an edge on another panel")
    with qtbot.waitSignal(canvas.edited, timeout=2000) as blocker:
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.edge_view_pos("back", 0, 0.6))
    assert blocker.args[1] == "Sew front:0 to back:0"
    seam = owner.project.pattern.seams[-1]
    assert (seam.panel_a, seam.edge_a, seam.panel_b, seam.edge_b) == ("front", 0, "back", 0)
    assert len(owner.project.pattern.seams) == len(tee.pattern.seams) + 1
    with qtbot.assertNotEmitted(canvas.edited):
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.edge_view_pos("front", 1))  # sewn to the back already
        assert "sewn already" in owner.messages[-1]
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.edge_view_pos("front", 4))  # the neck is free
        qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.edge_view_pos("back", 0))  # just sewn: add_seam refuses
        assert "sewn already" in owner.messages[-1]
    assert len(owner.edits) == 1


def test_a_self_intersecting_panel_is_flagged(qtbot, canvas, tee):
    front = tee.pattern.panel("front")
    v = list(front.vertices)
    v[2], v[3] = v[3], v[2]
    from dataclasses import replace

    bad = edits.replace_panel(tee, replace(front, vertices=tuple(v)))
    owner = Owner(canvas, bad)
    item = canvas.panel_item("front")
    assert "not simple" in item.toolTip() and item.problem is not None
    assert item.pen().color().getRgb()[:3] == PROBLEM_RGB
    assert item.brush().style() == Qt.BrushStyle.BDiagPattern
    assert canvas.panel_item("back").problem is None
    canvas.set_project(bad, {"back": "too small to drape"})
    assert "too small to drape" in canvas.panel_item("back").toolTip()
    a = canvas.vertex_view_pos("front", 2)  # editing a flagged panel works
    _drag(qtbot, canvas, a, a + QPoint(10, 10))
    assert owner.edits and owner.edits[-1][1] == "Move point 2 of front"


def test_drag_a_panel_moves_only_its_offset(qtbot, canvas, tee):
    owner = Owner(canvas, tee)
    canvas.snapping = False
    s = canvas.view.px_per_cm()
    a = canvas.cm_to_view(*(np.asarray(tee.offsets["back"]) + (0, 30)))
    with qtbot.waitSignal(canvas.selection_changed, timeout=2000) as blocker:
        _drag(qtbot, canvas, a, a + QPoint(40, 10))
    assert blocker.args == ["back"]
    assert owner.project.pattern == tee.pattern
    assert {key for _, _, key in owner.edits} == {owner.edits[0][2]} != {None} and owner.edits[0][1] == "Move back"
    assert np.allclose(owner.project.offsets["back"], np.asarray(tee.offsets["back"]) + (40 / s, -10 / s))
    assert {n: xy for n, xy in owner.project.offsets.items() if n != "back"} == \
        {n: xy for n, xy in tee.offsets.items() if n != "back"}


def test_context_menu_rotates_mirrors_and_curves(qtbot, canvas, tee):
    owner = Owner(canvas, edits.add_panel(_blank(), "box", [(0, 0), (20, 0), (20, 10), (0, 10)]))
    menu = canvas.context_menu(canvas.edge_view_pos("box", 0))
    texts = [a.text() for a in menu.actions()]
    assert texts == ["Rotate 90°", "Mirror", "Make edge curved", "Symmetric editing"]
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        menu.actions()[2].trigger()
    assert owner.project.pattern.panel("box").edges[0].kind == "quadratic"
    menu = canvas.context_menu(canvas.edge_view_pos("box", 0))
    assert menu.actions()[2].text() == "Make edge straight"
    with qtbot.waitSignal(canvas.edited, timeout=2000):
        menu.actions()[0].trigger()
    v = np.asarray(owner.project.pattern.panel("box").vertices)
    assert np.allclose(np.ptp(v, axis=0), (10, 20))  # turned 90 degrees
    assert canvas.context_menu(canvas.cm_to_view(-50, -50)) is None  # off the panels


def test_wheel_zooms_about_the_cursor_and_middle_drag_pans(qtbot, canvas, tee):
    Owner(canvas, tee)
    pos = QPointF(300, 200)
    before, s0 = canvas.view_to_cm(pos), canvas.view.px_per_cm()
    ev = QWheelEvent(pos, canvas.view.viewport().mapToGlobal(pos), QPoint(), QPoint(0, 240), Qt.MouseButton.NoButton,
                     Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase, False)
    QApplication.sendEvent(canvas.view.viewport(), ev)
    assert canvas.view.px_per_cm() == pytest.approx(s0 * 1.44)
    assert np.allclose(canvas.view_to_cm(pos), before, atol=1.0 / canvas.view.px_per_cm())
    a = canvas.cm_to_view(0, 0)
    qtbot.mousePress(_vp(canvas), Qt.MouseButton.MiddleButton, pos=QPoint(400, 300))
    qtbot.mouseMove(_vp(canvas), QPoint(430, 280))
    qtbot.mouseRelease(_vp(canvas), Qt.MouseButton.MiddleButton, pos=QPoint(430, 280))
    assert canvas.cm_to_view(0, 0) - a == QPoint(30, -20)


def test_space_drag_pans(qtbot, canvas, tee):
    owner = Owner(canvas, tee)
    a = canvas.cm_to_view(0, 0)
    qtbot.keyPress(canvas.view, Qt.Key.Key_Space)
    _drag(qtbot, canvas, canvas.vertex_view_pos("front", 3), canvas.vertex_view_pos("front", 3) + QPoint(-40, 25))
    qtbot.keyRelease(canvas.view, Qt.Key.Key_Space)
    assert canvas.cm_to_view(0, 0) - a == QPoint(-40, 25) and owner.edits == []  # panned, nothing edited


def _claims(widget, key) -> bool:
    """Whether ``widget`` claims ``key`` before window shortcuts (accepts the ShortcutOverride event)."""
    ev = QKeyEvent(QEvent.Type.ShortcutOverride, key, Qt.KeyboardModifier.NoModifier)
    ev.ignore()
    QApplication.sendEvent(widget, ev)
    return ev.isAccepted()


def test_the_canvas_claims_its_keys_over_window_shortcuts_only_when_it_uses_them(qtbot, canvas, tee):
    Owner(canvas, tee)
    assert not _claims(canvas.view, Qt.Key.Key_Delete)  # nothing selected: a window's Delete action may run
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.vertex_view_pos("front", 4))
    assert _claims(canvas.view, Qt.Key.Key_Delete) and _claims(canvas.view, Qt.Key.Key_Backspace)
    assert not _claims(canvas.view, Qt.Key.Key_Return)
    canvas.set_tool("draw")
    assert not _claims(canvas.view, Qt.Key.Key_Delete) and not _claims(canvas.view, Qt.Key.Key_Escape)
    qtbot.mouseClick(_vp(canvas), LEFT, pos=canvas.cm_to_view(-40, -40))
    assert _claims(canvas.view, Qt.Key.Key_Escape) and _claims(canvas.view, Qt.Key.Key_Return)


def test_ruler_steps():
    assert tick_steps(4.0) == (20.0, 2.0)  # numbered every 20 cm (80 px), ticks every 2 cm
    assert tick_steps(60.0) == (1.0, 0.1)
    assert tick_steps(0.5) == (200.0, 20.0)


def test_screenshot_shows_a_pattern(qtbot, canvas, tee, tmp_path):
    Owner(canvas, tee)
    canvas.select_panel("front")
    path = tmp_path / "canvas.png"
    assert canvas.grab().save(str(path))
    img = QImage(str(path)).convertToFormat(QImage.Format.Format_RGB888)
    a = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())[:, :img.width() * 3]
    a = a.reshape(img.height(), img.width(), 3).astype(int)
    assert a.std() > 20  # not blank
    for k in range(3):  # every seam colour shows up (thick lines of their own colour)
        assert (np.abs(a - seam_rgb(k)).max(axis=2) < 12).sum() > 30
    assert (a.min(axis=2) > 250).mean() > 0.3  # white paper around the panels


def test_moving_a_point_redraws_only_the_seams_on_its_two_edges(canvas, tee):
    canvas.set_project(tee)
    before = {key: made for key, (_, made) in canvas._seam_items.items()}
    front = tee.pattern.panel("front")
    i = front.vertices.index((20.0, 62.0))
    moved = edits.move_vertex(tee, "front", i, (21.0, 62.5))
    canvas.set_project(moved)
    touched = {(i - 1) % len(front.vertices), i}  # the edges ending and starting at the point
    on_them = {k for k, s in enumerate(tee.pattern.seams)
               if (s.panel_a == "front" and s.edge_a in touched) or (s.panel_b == "front" and s.edge_b in touched)}
    assert on_them and len(on_them) < len(tee.pattern.seams)
    for (k, seam), (sides, made) in canvas._seam_items.items():
        if k in on_them:
            assert all(a is not b for a, b in zip(made, before[(k, seam)], strict=True))  # redrawn
            side = sides[0] if seam.panel_a == "front" else sides[1]
            offset = np.asarray(moved.offsets.get("front", (0.0, 0.0)))
            assert np.isclose(np.linalg.norm(side - (np.array([21.0, 62.5]) + offset), axis=1).min(), 0.0)
        else:
            assert made == before[(k, seam)]  # the very same items
