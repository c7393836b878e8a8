"""The pattern canvas's draw and sew tools: the state of a panel being drawn or a seam being picked.

:class:`~app.ui.canvas.PatternCanvas` owns one :class:`DrawTool` and one :class:`SewTool` and hands them its
mouse and key events (positions in viewport pixels, as the canvas gets them) while that tool is current. A tool
keeps a reference to its canvas and works through it: it snaps and picks with the canvas's helpers, puts its
preview items in the canvas's scene and emits edits, hints and errors through the canvas's signals, so, like the
canvas, it never changes a project itself.

``draw``: click points, drag while clicking to curve the edge into the point, close on the first point, with a
double-click or Enter; Escape cancels. ``sew``: click two edges (the same edge again, or empty space, drops the
first pick; Escape too).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QPointF, Qt

from app.model import edits
from app.model.project import Project
from app.ui.canvas_items import draw_preview, edge_highlight
from diffgi.garment.pattern import Pattern

if TYPE_CHECKING:
    from app.ui.canvas import PatternCanvas

CLOSE_PX = 8.0  # a draw click this near the first point closes the panel
DRAG_PX = 3.0  # a press becomes a drag past this many pixels
_ENTER = (Qt.Key.Key_Return, Qt.Key.Key_Enter)
_FINISH_KEYS = (*_ENTER, Qt.Key.Key_Escape)


@dataclass
class _Press:
    """A mouse press of the draw tool: on a new point (``index``) or on the first point to close the panel."""

    kind: str  # point | close
    press_px: QPointF
    index: int = -1
    moved: bool = False


class DrawTool:
    """Draws a new panel point by point; closing it emits ``edits.add_panel`` (and selects the new panel)."""

    HINT = "Draw: click to add points (drag to curve the edge), click the first point or press Enter to close"

    def __init__(self, canvas: PatternCanvas) -> None:
        self.canvas = canvas
        self.points: list[tuple[float, float]] = []  # the panel being drawn (canvas cm)
        self.controls: dict[int, tuple[float, float]] = {}  # edge -> quadratic control (canvas cm)
        self.cursor_cm: tuple[float, float] | None = None  # the canvas keeps it up to date, whatever the tool
        self._press: _Press | None = None
        self._preview: list = []

    # -- events ----------------------------------------------------------------------------------------------
    def on_press(self, pos: QPointF, cm: np.ndarray) -> None:
        if len(self.points) >= 3 and self._near_first(pos):
            self._press = _Press("close", pos)
            return
        p = tuple(float(v) for v in self.canvas._snap(cm))
        if not self.points or np.hypot(*(np.subtract(p, self.points[-1]))) > 1e-9:
            self.points.append(p)
        self._press = _Press("point", pos, index=len(self.points) - 1)
        if len(self.points) == 1:
            self.canvas.status.emit("Draw: click the next point; drag while clicking to curve the edge into it")
        self._update_preview()

    def on_move(self, pos: QPointF, cm: np.ndarray) -> None:
        press = self._press
        if press is not None and not press.moved:
            d = pos - press.press_px
            press.moved = np.hypot(d.x(), d.y()) >= DRAG_PX
        if press is not None and press.moved:
            edge = press.index - 1 if press.kind == "point" else len(self.points) - 1
            if edge >= 0:
                self.controls[edge] = tuple(self.canvas._snap(cm))
        self._update_preview()

    def on_release(self) -> None:
        press, self._press = self._press, None
        if press is not None and press.kind == "close":
            self.close()

    def on_double_click(self, pos: QPointF) -> None:
        # a real double-click pressed (and added the point) first; a synthetic one did not
        self._press = None
        p = tuple(float(v) for v in self.canvas._snap(self.canvas.view_to_cm(pos)))
        if self.points and np.hypot(*np.subtract(p, self.points[-1])) > 1e-9 and not self._near_first(pos):
            self.points.append(p)
        self.close()

    def wants_key(self, key: int) -> bool:
        return key in _FINISH_KEYS and bool(self.points)

    def on_key(self, key: int) -> bool:
        """Enter closes the panel, Escape drops it; returns whether the key was used."""
        if key in _ENTER:
            self.close()
            return True
        if key == Qt.Key.Key_Escape and self.points:
            self.cancel()
            self.canvas.status.emit("Drawing cancelled")
            return True
        return False

    # -- the drawing -----------------------------------------------------------------------------------------
    def close(self) -> None:
        """Emit the drawn panel (named ``panel N``, the first free ``N``) and start over."""
        if len(self.points) < 3:
            self.canvas.status.emit("A panel needs at least three points")
            return
        canvas = self.canvas
        project = canvas.project if canvas.project is not None else Project(Pattern("pattern", ()))
        taken = set(project.pattern.panel_names)
        name = next(f"panel {n}" for n in itertools.count(1) if f"panel {n}" not in taken)
        points = list(self.points)
        offset = tuple(float(v) for v in np.min(points, axis=0))
        controls = {k: (c,) for k, c in self.controls.items()}
        self.cancel()
        canvas._emit_and_select(lambda: edits.add_panel(project, name, points, offset=offset, controls=controls),
                                f"Draw {name}", name, None)

    def cancel(self) -> None:
        """Drop the panel being drawn."""
        self.points, self.controls = [], {}
        self._press = None
        self._update_preview()

    def _near_first(self, pos: QPointF) -> bool:
        """Whether viewport pixel ``pos`` lies within ``CLOSE_PX`` of the first point drawn."""
        if not self.points:
            return False
        first = self.canvas.cm_to_view(*self.points[0])
        return bool(np.hypot(pos.x() - first.x(), pos.y() - first.y()) <= CLOSE_PX)

    def _update_preview(self) -> None:
        """Redraw the rubber band: the edges so far and the one to the cursor (or the closing edge)."""
        scene = self.canvas.scene
        for item in self._preview:
            scene.removeItem(item)
        closing = self._press is not None and self._press.kind == "close"
        dragging = self._press is not None and self._press.moved
        cursor = None if dragging else self.cursor_cm
        self._preview = draw_preview(self.points, self.controls, cursor, closing)
        for item in self._preview:
            scene.addItem(item)


class SewTool:
    """Picks two edges and emits ``edits.add_seam`` between them; the picks are highlighted."""

    HINT = "Sew: pick an edge"

    def __init__(self, canvas: PatternCanvas) -> None:
        self.canvas = canvas
        self.first: tuple[str, int] | None = None  # the first picked edge (panel, k)
        self._pick_items: list = []

    def on_press(self, pos: QPointF) -> None:
        canvas = self.canvas
        edge = canvas._edge_at(pos)
        if edge is None or canvas.project is None:
            if self.first is not None:
                self._restart()
            return
        name, k = edge
        if self.first is None:
            if edge in edits.sewn_edges(canvas.project.pattern):
                canvas.status.emit(f"Edge {name}:{k} is sewn already; pick another edge (or remove its seam)")
                return
            self.first = edge
            self.show_picks(edge)
            canvas.status.emit("Sew: pick an edge on another panel (or another edge of this one)")
            return
        first = self.first
        if edge == first:
            self._restart()
            return
        self.cancel()
        canvas._emit(lambda: edits.add_seam(canvas.project, first, edge), f"Sew {first[0]}:{first[1]} to {name}:{k}")

    def on_move(self, pos: QPointF) -> None:
        self.show_picks(self.canvas._edge_at(pos))

    def wants_key(self, key: int) -> bool:
        return key in _FINISH_KEYS and self.first is not None

    def on_key(self, key: int) -> bool:
        """Escape drops the first pick; returns whether the key was used."""
        if key == Qt.Key.Key_Escape and self.first is not None:
            self._restart()
            return True
        return False

    def panels_changed(self, names) -> None:
        """The canvas shows the panels ``names`` now: a first pick on a panel that is gone is dropped."""
        if self.first is not None and self.first[0] not in names:
            self.cancel()

    def cancel(self) -> None:
        """Drop the first pick."""
        self.first = None
        self.show_picks(None)

    def _restart(self) -> None:
        self.cancel()
        self.canvas.status.emit(self.HINT)

    def show_picks(self, hover: tuple[str, int] | None) -> None:
        """Highlight the first picked edge (and the edge under the cursor, lighter)."""
        canvas = self.canvas
        for item in self._pick_items:
            canvas.scene.removeItem(item)
        self._pick_items = []
        for edge, alpha in ((self.first, 200), (hover, 110)):
            if edge is None or edge[0] not in canvas._items or (alpha < 200 and edge == self.first):
                continue
            item = edge_highlight(canvas.panel_item(edge[0]).edges_cm[edge[1]], alpha)
            canvas.scene.addItem(item)
            self._pick_items.append(item)
