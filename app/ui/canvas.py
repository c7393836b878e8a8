"""The 2D pattern canvas: panels on a centimetre grid, edited with the mouse.

The canvas shows a :class:`~app.model.project.Project` and never keeps an edited copy of its own: every
edit is computed with :mod:`app.model.edits` and emitted as ``edited(new project, description, merge key)``;
the owner (the main window, with its undo stack) makes it current and calls :meth:`PatternCanvas.set_project`
back. A drag emits on every mouse move with one merge key, so the undo stack folds it into one step.

Scene coordinates are ``(cm_x, -cm_y)`` (pattern ``y`` up is screen up). Tools: ``select``, here (click a
panel, drag vertices, curve controls and panels, double-click an edge to add a point, Delete removes the
selected point, context menu), and ``draw`` and ``sew``, in :mod:`app.ui.canvas_tools`, which the canvas hands
its mouse and key events while they are current. The wheel zooms about the cursor; middle-drag or space+drag
pans (:mod:`app.ui.rulers`).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from PySide6.QtCore import QPoint, QPointF, QRectF, Qt, Signal
from PySide6.QtWidgets import QGraphicsPathItem, QGraphicsScene, QGridLayout, QMenu, QWidget

from app.model import edits
from app.model.project import Project
from app.ui.canvas_items import (
    Z_PREVIEW,
    PanelItem,
    cosmetic_pen,
    edge_at,
    edge_parameter,
    edge_point,
    hit_test,
    polyline_path,
    same_points,
    seam_items,
    sewn_edges,
    snap_point,
)
from app.ui.canvas_tools import DRAG_PX, DrawTool, SewTool
from app.ui.colours import SUGGESTION_RGB, panel_rgb, seam_rgb
from app.ui.rulers import RULER_PX, ZOOM_RANGE, CanvasView, Ruler

TOOLS = ("select", "draw", "sew")
PICK_PX = 6.0  # a handle or an edge is under the cursor within this many pixels
SNAP_VERTEX_CM = 0.6
HINTS = {
    "select": "Select: drag points, curve handles or panels; double-click an edge to add a point",
    "draw": DrawTool.HINT,
    "sew": SewTool.HINT,
}


@dataclass
class _Drag:
    kind: str  # vertex | control | panel
    press_px: QPointF
    press_cm: np.ndarray
    panel: str = ""
    index: int = -1
    j: int = -1
    start: np.ndarray = field(default_factory=lambda: np.zeros(2))  # canvas cm of what is dragged, at the press
    key: tuple | None = None
    moved: bool = False
    last: tuple | None = None  # the last emitted target


class PatternCanvas(QWidget):
    """The pattern editor: a :class:`CanvasView` (``view``) with cm rulers along its top and left."""

    edited = Signal(object, str, object)  # (new Project, description, merge key or None)
    selection_changed = Signal(str)  # selected panel name, "" for none
    status = Signal(str)  # a hint or an error for the status bar

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.scene = QGraphicsScene(self)
        self._suggestions: list[QGraphicsPathItem] = []
        self.view = CanvasView(self.scene, self)
        self.hruler = Ruler(self.view, Qt.Orientation.Horizontal)
        self.vruler = Ruler(self.view, Qt.Orientation.Vertical)
        corner = QWidget()
        corner.setFixedSize(RULER_PX, RULER_PX)
        corner.setStyleSheet("background: rgb(244, 244, 240);")
        grid = QGridLayout(self)
        grid.setContentsMargins(0, 0, 0, 0)
        grid.setSpacing(0)
        grid.addWidget(corner, 0, 0)
        grid.addWidget(self.hruler, 0, 1)
        grid.addWidget(self.vruler, 1, 0)
        grid.addWidget(self.view, 1, 1)
        self.view.transformed.connect(self.hruler.update)
        self.view.transformed.connect(self.vruler.update)
        self.view.scale(4.0, 4.0)
        self.snapping = True
        self.project: Project | None = None
        self._tool = "select"
        self._items: dict[str, tuple[tuple, PanelItem]] = {}
        self._seam_items: dict[tuple, tuple[tuple, list]] = {}  # (k, seam) -> (its sewn edges' points, items)
        self._selected: str | None = None
        self._vertex: int | None = None  # selected vertex of the selected panel
        self._pending: tuple[str, int | None] | None = None  # select this (panel, vertex) once it exists
        self._drag: _Drag | None = None
        self._drag_ids = itertools.count(1)
        self._draw = DrawTool(self)
        self._sew = SewTool(self)
        self._fit_pending = False
        self.update_cursor()

    # -- public API ----------------------------------------------------------------------------------------------
    def set_project(self, project: Project, flagged: dict[str, str] | None = None) -> None:
        """Show ``project``; panels in ``flagged`` (name -> problem) or with a :meth:`Panel.problem` are drawn
        flagged. The selection is kept while its panel exists."""
        first = self.project is None
        if self.project is not None and project.pattern.panels != self.project.pattern.panels:
            self.clear_suggestions()  # drawn on the panels as they were
        self.project = project
        flagged = flagged or {}
        names = project.pattern.panel_names
        for name in [n for n in self._items if n not in names]:
            self._items.pop(name)[1].remove()
        for k, panel in enumerate(project.pattern.panels):
            offset = tuple(project.offsets.get(panel.name, (0.0, 0.0)))
            key = (panel, offset, k, flagged.get(panel.name))
            old = self._items.get(panel.name)
            if old is not None and old[0] == key:
                continue
            if old is not None:
                old[1].remove()
            item = PanelItem(panel, offset, panel_rgb(k), flagged.get(panel.name) or panel.problem())
            item.add_to(self.scene)
            self._items[panel.name] = (key, item)
        self._items = {n: self._items[n] for n in names}  # drawing order = pattern order
        self._show_seams(project)
        selected, vertex = self._selected, self._vertex
        if self._pending is not None and self._pending[0] in names:
            selected, vertex = self._pending
            self._pending = None
        if selected not in names:
            selected, vertex = None, None
        if vertex is not None and vertex >= len(project.pattern.panel(selected).vertices):
            vertex = None
        self._select(selected, vertex, force=True)
        self._sew.panels_changed(names)
        if first and self.project.pattern.panels:
            if self.isVisible():
                self.fit()
            else:
                self._fit_pending = True

    def _show_seams(self, project: Project) -> None:
        """Seam lines and badges, rebuilt only for seams that changed or whose sewn edges moved."""
        by_name = self._items_by_name()
        kept = {}
        for k, seam in enumerate(project.pattern.seams):
            sides = sewn_edges(seam, by_name)
            old = self._seam_items.pop((k, seam), None)
            if old is not None and all(same_points(a, b) for a, b in zip(old[0], sides, strict=True)):
                kept[(k, seam)] = old
                continue
            if old is not None:
                for item in old[1]:
                    self.scene.removeItem(item)
            made = seam_items(k, seam, by_name, seam_rgb(k))
            for item in made:
                self.scene.addItem(item)
            kept[(k, seam)] = (sides, made)
        for _, made in self._seam_items.values():
            for item in made:
                self.scene.removeItem(item)
        self._seam_items = kept

    @property
    def tool(self) -> str:
        """The current tool: ``select``, ``draw`` or ``sew``."""
        return self._tool

    def set_tool(self, name: str) -> None:
        """Switch tool (an unfinished drawing or sewing pick is dropped)."""
        if name not in TOOLS:
            raise ValueError(f"unknown tool {name!r}; choose one of {', '.join(TOOLS)}")
        self._draw.cancel()
        self._sew.cancel()
        self._drag = None
        self._tool = name
        self.update_cursor()
        self.status.emit(HINTS[name])

    def selected_panel(self) -> str | None:
        """The selected panel's name, or ``None``."""
        return self._selected

    def select_panel(self, name: str | None) -> None:
        """Select panel ``name`` (``None`` or ``""``: nothing; a name not on the canvas is ignored)."""
        if name and name not in self._items:
            return
        self._select(name or None, self._vertex if name == self._selected else None)

    def selected_vertex(self) -> int | None:
        """The selected vertex (of the selected panel), or ``None``."""
        return self._vertex

    def panel_item(self, name: str) -> PanelItem:
        """The graphics item showing panel ``name``."""
        return self._items[name][1]

    def cm_to_view(self, x: float, y: float) -> QPoint:
        """Viewport pixel of canvas cm ``(x, y)``."""
        return self.view.viewportTransform().map(QPointF(x, -y)).toPoint()

    def view_to_cm(self, pos: QPointF | QPoint) -> tuple[float, float]:
        """Canvas cm of viewport pixel ``pos``."""
        p = self.view.viewportTransform().inverted()[0].map(QPointF(pos))
        return float(p.x()), float(-p.y())

    def vertex_view_pos(self, panel: str, i: int) -> QPoint:
        """Viewport pixel of vertex ``i`` of ``panel``."""
        return self.cm_to_view(*self.panel_item(panel).vertices_cm[i])

    def edge_view_pos(self, panel: str, k: int, t: float = 0.5) -> QPoint:
        """Viewport pixel of the point at parameter ``t`` of edge ``k`` of ``panel`` (the ``t`` that
        :func:`app.model.edits.insert_vertex` takes)."""
        item = self.panel_item(panel)
        return self.cm_to_view(*(edge_point(item.panel, k, t) + np.asarray(item.offset)))

    def show_suggestions(self, seams) -> None:
        """Draw suggested seams (:class:`~diffgi.garment.pattern.Seam`) dashed: both edges, and a line between
        their middles, until :meth:`clear_suggestions` (a new pattern clears them too)."""
        self.clear_suggestions()
        pen = cosmetic_pen(SUGGESTION_RGB, 2.5, Qt.PenStyle.DashLine)
        for s in seams:
            middles = []
            for name, k in ((s.panel_a, s.edge_a), (s.panel_b, s.edge_b)):
                if name not in self._items or not 0 <= k < len(self.panel_item(name).edges_cm):
                    break
                edge = self.panel_item(name).edges_cm[k]
                self._suggestions.append(QGraphicsPathItem(polyline_path(edge)))
                middles.append(edge[len(edge) // 2])
            if len(middles) == 2:
                self._suggestions.append(QGraphicsPathItem(polyline_path(np.asarray(middles))))
        for item in self._suggestions:
            item.setPen(pen)
            item.setZValue(Z_PREVIEW)
            self.scene.addItem(item)

    def clear_suggestions(self) -> None:
        """Remove the suggested seams drawn by :meth:`show_suggestions`."""
        for item in self._suggestions:
            self.scene.removeItem(item)
        self._suggestions = []

    @property
    def suggestion_count(self) -> int:
        """How many dashed items show suggested seams."""
        return len(self._suggestions)

    def fit(self) -> None:
        """Zoom to show every panel with a margin."""
        pts = [item.vertices_cm for _, item in self._items.values()]
        pts += [pts_ for _, item in self._items.values() for pts_ in item.edges_cm]
        if pts:
            xy = np.concatenate(pts)
            (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
        else:
            x0, y0, x1, y1 = 0.0, 0.0, 100.0, 100.0
        m = 0.06 * max(x1 - x0, y1 - y0) + 3.0
        self.view.fitInView(QRectF(x0 - m, -y1 - m, x1 - x0 + 2 * m, y1 - y0 + 2 * m),
                            Qt.AspectRatioMode.KeepAspectRatio)
        s = self.view.px_per_cm()
        clamped = float(np.clip(s, *ZOOM_RANGE))
        if clamped != s:
            self.view.scale(clamped / s, clamped / s)
        self.view.centerOn(QPointF((x0 + x1) / 2, -(y0 + y1) / 2))
        self.view.transformed.emit()

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if self._fit_pending:
            self._fit_pending = False
            self.fit()

    # -- helpers ---------------------------------------------------------------------------------------------
    def _emit(self, make: Callable[[], Project], text: str, key=None) -> bool:
        """Compute an edit and emit it; a ``ValueError`` becomes a status message. Returns success."""
        try:
            project = make()
        except ValueError as exc:
            self.status.emit(str(exc))
            return False
        self.edited.emit(project, text, key)
        return True

    def _emit_and_select(self, make: Callable[[], Project], text: str, name: str, vertex: int | None) -> None:
        """:meth:`_emit` an edit that adds panel ``name`` or its ``vertex``, which gets selected once shown."""
        self._pending = (name, vertex)
        if not self._emit(make, text):
            self._pending = None

    def _select(self, name: str | None, vertex: int | None, force: bool = False) -> None:
        changed = name != self._selected
        self._selected, self._vertex = name, vertex if name else None
        for n, (_, item) in self._items.items():
            if item.selected != (n == name) or force:
                item.set_selected(n == name)
            item.set_selected_vertex(self._vertex if n == name else None)
        if changed:
            self.selection_changed.emit(name or "")

    def update_cursor(self) -> None:
        shape = {"select": Qt.CursorShape.ArrowCursor, "draw": Qt.CursorShape.CrossCursor,
                 "sew": Qt.CursorShape.PointingHandCursor}[self._tool]
        self.view.viewport().setCursor(shape)

    def _items_by_name(self) -> dict[str, PanelItem]:
        return {n: item for n, (_, item) in self._items.items()}

    def _hit(self, pos: QPointF) -> tuple | None:
        """What is under viewport pixel ``pos`` (see :func:`~app.ui.canvas_items.hit_test`)."""
        return hit_test(self._items_by_name(), self._selected, self.view_to_cm(pos), PICK_PX / self.view.px_per_cm())

    def _edge_at(self, pos: QPointF, only: str | None = None) -> tuple[str, int] | None:
        """The edge ``(panel, k)`` within ``PICK_PX`` of viewport pixel ``pos``."""
        return edge_at(self._items_by_name(), self._selected, self.view_to_cm(pos), PICK_PX / self.view.px_per_cm(),
                       only)

    def _snap(self, xy, exclude: tuple[str, int] | None = None) -> np.ndarray:
        """``xy`` (canvas cm) snapped to a vertex within ``SNAP_VERTEX_CM``, else to the 1 cm grid (if snapping)."""
        if not self.snapping:
            return np.asarray(xy, float)
        return snap_point(self._items_by_name(), xy, SNAP_VERTEX_CM, exclude)

    # -- mouse (called by the view, positions in viewport pixels) ------------------------------------------------
    def on_press(self, pos: QPointF) -> None:
        self.view.setFocus()
        cm = np.asarray(self.view_to_cm(pos))
        if self._tool == "draw":
            self._draw.on_press(pos, cm)
        elif self._tool == "sew":
            self._sew.on_press(pos)
        else:
            self._select_press(pos, cm)

    def _select_press(self, pos: QPointF, cm: np.ndarray) -> None:
        hit = self._hit(pos)
        if hit is None or self.project is None:
            self._select(None, None)
            return
        kind, name = hit[0], hit[1]
        drag_id = next(self._drag_ids)
        item = self.panel_item(name)
        if kind == "vertex":
            self._select(name, self._vertex if name == self._selected else None)
            self._drag = _Drag("vertex", pos, cm, name, hit[2], start=item.vertices_cm[hit[2]].copy(),
                               key=("move-vertex", name, hit[2], drag_id))
        elif kind == "control":
            k, j = hit[2], hit[3]
            self._select(name, self._vertex)
            self._drag = _Drag("control", pos, cm, name, k, j, start=np.asarray(item.controls_cm[(k, j)]),
                               key=("move-control", name, k, j, drag_id))
        else:
            self._select(name, None)
            self._drag = _Drag("panel", pos, cm, name, start=np.asarray(self.project.offsets[name], float),
                               key=("move-panel", name, drag_id))

    def on_move(self, pos: QPointF) -> None:
        cm = np.asarray(self.view_to_cm(pos))
        self._draw.cursor_cm = (float(cm[0]), float(cm[1]))
        self.hruler.set_marker(cm[0])
        self.vruler.set_marker(cm[1])
        if self._tool == "draw":
            self._draw.on_move(pos, cm)
            return
        if self._tool == "sew":
            self._sew.on_move(pos)
            return
        drag = self._drag
        if drag is not None and not drag.moved:
            d = pos - drag.press_px
            drag.moved = np.hypot(d.x(), d.y()) >= DRAG_PX
        if drag is None or not drag.moved or self.project is None or drag.panel not in self.project.offsets:
            return
        offset = np.asarray(self.project.offsets[drag.panel], float)
        delta = cm - drag.press_cm
        if drag.kind == "panel":
            target = tuple(drag.start + (np.round(delta) if self.snapping else delta))
            if target != drag.last and target != tuple(offset):
                drag.last = target
                self._emit(lambda: edits.move_panel(self.project, drag.panel, *(np.asarray(target) - offset)),
                           f"Move {drag.panel}", drag.key)
            return
        exclude = (drag.panel, drag.index) if drag.kind == "vertex" else None
        target = tuple(float(v) for v in self._snap(drag.start + delta, exclude) - offset)
        if target == drag.last:
            return
        drag.last = target
        if drag.kind == "vertex":
            self._vertex = drag.index
            self._emit(lambda: edits.move_vertex(self.project, drag.panel, drag.index, target),
                       f"Move point {drag.index} of {drag.panel}", drag.key)
        else:
            self._emit(lambda: edits.move_control(self.project, drag.panel, drag.index, drag.j, target),
                       f"Move curve handle of edge {drag.index} of {drag.panel}", drag.key)

    def on_release(self, pos: QPointF) -> None:
        if self._tool == "draw":
            self._draw.on_release()
            return
        drag, self._drag = self._drag, None
        if drag is not None and drag.kind == "vertex" and not drag.moved:
            self._select(drag.panel, drag.index)
            self.status.emit(f"Point {drag.index} of {drag.panel} selected: Delete removes it")

    def on_double_click(self, pos: QPointF) -> None:
        self._drag = None
        if self._tool == "draw":
            self._draw.on_double_click(pos)
            return
        if self._tool != "select" or self.project is None:
            return
        hit = self._hit(pos)
        if hit is None or hit[0] != "edge":
            return
        name, k = hit[1], hit[2]
        item = self.panel_item(name)
        local = np.asarray(self.view_to_cm(pos)) - np.asarray(item.offset)
        t = float(np.clip(edge_parameter(item.panel, k, local), 0.01, 0.99))
        self._emit_and_select(lambda: edits.insert_vertex(self.project, name, k, t),
                              f"Add a point on edge {k} of {name}", name, k + 1)

    def context_menu(self, pos: QPoint) -> QMenu | None:
        """The context menu for viewport pixel ``pos`` (a panel's: rotate, mirror, curve or straighten the edge
        under the cursor, symmetric editing), or ``None`` off the panels. The panel gets selected."""
        hit = self._hit(QPointF(pos)) if self._tool == "select" else None
        if hit is None or self.project is None:
            return None
        name = hit[1]
        self._select(name, self._vertex if name == self._selected else None)
        menu = QMenu(self.view)
        menu.addAction("Rotate 90°").triggered.connect(
            lambda: self._emit(lambda: edits.rotate_panel(self.project, name, 90.0), f"Rotate {name}"))
        menu.addAction("Mirror").triggered.connect(
            lambda: self._emit(lambda: edits.mirror_panel(self.project, name), f"Mirror {name}"))
        edge = self._edge_at(QPointF(pos), only=name)
        if edge is None:
            act = menu.addAction("Make edge curved")
            act.setEnabled(False)
        else:
            k = edge[1]
            straight = self.project.pattern.panel(name).edges[k].kind == "line"
            kind = "quadratic" if straight else "line"
            text = "Make edge curved" if straight else "Make edge straight"
            menu.addAction(text).triggered.connect(lambda: self._emit(
                lambda: edits.set_edge_kind(self.project, name, k, kind), f"{text[:-5]}{k} of {name}"))
        sym = menu.addAction("Symmetric editing")
        sym.setCheckable(True)
        sym.setChecked(name in self.project.symmetric)
        sym.toggled.connect(lambda on: self._emit(lambda: edits.set_panel_properties(self.project, name, symmetric=on),
                                                  f"{'Symmetric' if on else 'Free'} editing of {name}"))
        return menu

    # -- keys ------------------------------------------------------------------------------------------------
    def wants_key(self, key: int) -> bool:
        if self._tool != "select":
            return (self._draw if self._tool == "draw" else self._sew).wants_key(key)
        return key in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace) and self._vertex is not None

    def on_key(self, key: int) -> bool:
        """Handle a key press; returns whether it was used."""
        if self._tool != "select":
            return (self._draw if self._tool == "draw" else self._sew).on_key(key)
        if key in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace):
            if self._vertex is None or self._selected is None or self.project is None:
                return False
            name, i = self._selected, self._vertex
            if self._emit(lambda: edits.delete_vertex(self.project, name, i), f"Delete point {i} of {name}"):
                self._select(name, None)
            return True
        return False
