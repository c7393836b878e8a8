"""The graphics items of the pattern canvas: panels with their handles, seams, labels; and the edge geometry
the canvas hit-tests with.

Scene coordinates are ``(cm_x, -cm_y)``: pattern centimetres with ``y`` flipped so that ``y`` goes up on
screen. Items are passive pictures: every mouse interaction is decided by the canvas from the geometry kept
here (``PanelItem.vertices_cm``, ``PanelItem.edges_cm``), so items can be rebuilt in the middle of a drag.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QBrush, QColor, QFont, QFontMetricsF, QPainter, QPainterPath, QPen, QPolygonF
from PySide6.QtWidgets import (
    QGraphicsEllipseItem,
    QGraphicsItem,
    QGraphicsLineItem,
    QGraphicsPathItem,
    QGraphicsRectItem,
    QGraphicsScene,
)

from app.ui.colours import PROBLEM_RGB
from diffgi.garment import curves
from diffgi.garment.pattern import Panel, Seam

HANDLE_PX = 7.0  # side of a vertex handle, diameter of a control handle
FILL_ALPHA = 90  # ~35 % of 255
Z_PANEL, Z_SEAM, Z_SEAM_LABEL, Z_HANDLES, Z_PICK, Z_PREVIEW = 0.0, 2.0, 3.0, 4.0, 5.0, 6.0


def scene_point(x: float, y: float) -> QPointF:
    """The scene point of pattern cm ``(x, y)`` (``y`` up)."""
    return QPointF(float(x), -float(y))


def polyline_path(points_n2: np.ndarray, closed: bool = False) -> QPainterPath:
    """A painter path through ``(n, 2)`` cm points (in scene orientation)."""
    path = QPainterPath()
    if len(points_n2) == 0:
        return path
    path.addPolygon(QPolygonF([QPointF(x, -y) for x, y in np.asarray(points_n2, float).tolist()]))
    if closed:
        path.closeSubpath()
    return path


def cosmetic_pen(rgb, width: float = 1.0, style: Qt.PenStyle = Qt.PenStyle.SolidLine, alpha: int = 255) -> QPen:
    """A pen whose width is in pixels whatever the zoom."""
    pen = QPen(QColor(*rgb, alpha), width, style)
    pen.setCosmetic(True)
    pen.setCapStyle(Qt.PenCapStyle.RoundCap)
    pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
    return pen


# -- edge geometry ---------------------------------------------------------------------------------------------
def nearest_on_polyline(points_n2: np.ndarray, p) -> tuple[float, int, float]:
    """``(distance, segment index, fraction along that segment)`` of the point of the polyline nearest ``p``."""
    a, b = points_n2[:-1], points_n2[1:]
    d = b - a
    length2 = np.maximum((d * d).sum(axis=1), 1e-18)
    u = np.clip(((np.asarray(p, float) - a) * d).sum(axis=1) / length2, 0.0, 1.0)
    dist = np.linalg.norm(a + u[:, None] * d - np.asarray(p, float), axis=1)
    i = int(np.argmin(dist))
    return float(dist[i]), i, float(u[i])


def area_centroid(points_n2: np.ndarray) -> np.ndarray:
    """The centroid of the polygon ``points_n2`` (the mean of its points when it has no area)."""
    if len(points_n2) == 0:
        return np.zeros(2)
    x, y = points_n2[:, 0], points_n2[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = cross.sum() / 2
    if abs(area) < 1e-9:
        return points_n2.mean(axis=0)
    return np.array([((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]) / (6 * area)


def _bezier_controls(panel: Panel, k: int) -> np.ndarray | None:
    e, n = panel.edges[k], len(panel.vertices)
    if e.kind not in ("quadratic", "cubic"):
        return None
    return np.asarray([panel.vertices[k], *e.controls, panel.vertices[(k + 1) % n]], float)


def edge_parameter(panel: Panel, k: int, xy) -> float:
    """The parameter ``t`` (0..1, as :func:`app.model.edits.insert_vertex` takes it) of the point of edge ``k``
    nearest ``xy`` (panel cm): the curve parameter of a Bezier edge, the length fraction of any other."""
    ctrl = _bezier_controls(panel, k)
    if ctrl is not None:
        steps = 400
        _, i, u = nearest_on_polyline(curves.bezier(ctrl, np.linspace(0.0, 1.0, steps + 1)), xy)
        return (i + u) / steps
    pts = panel.edge_points(k, 0.1)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    _, i, u = nearest_on_polyline(pts, xy)
    return float((seg[:i].sum() + u * seg[i]) / max(seg.sum(), 1e-12))


def edge_point(panel: Panel, k: int, t: float) -> np.ndarray:
    """The point (panel cm) at parameter ``t`` of edge ``k`` (the inverse of :func:`edge_parameter`)."""
    ctrl = _bezier_controls(panel, k)
    if ctrl is not None:
        return curves.bezier(ctrl, np.array([float(t)]))[0]
    return curves.resample(panel.edge_points(k, 0.1), np.array([float(t)]))[0]


def _safe_edge_points(panel: Panel, k: int, step: float) -> np.ndarray:
    try:
        return panel.edge_points(k, step)
    except ValueError:  # a malformed curve: show the chord (the panel is flagged anyway)
        n = len(panel.vertices)
        return np.asarray([panel.vertices[k], panel.vertices[(k + 1) % n]], float)


EDGE_STEP_CM = 0.6  # curve sampling of the drawn outlines: smooth at any usual zoom, cheap to stroke


# -- items -----------------------------------------------------------------------------------------------------
class Label(QGraphicsItem):
    """Text of constant pixel size centred on its position; on a round badge when ``badge`` is given."""

    def __init__(self, text: str, parent: QGraphicsItem | None = None, colour=(30, 30, 30), badge=None,
                 point_size: float = 9.0, bold: bool = False) -> None:
        super().__init__(parent)
        self.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations)
        self.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)  # text is costly: draw it once
        self.text, self._colour, self._badge = text, QColor(*colour), None if badge is None else QColor(*badge)
        self._font = QFont()
        self._font.setPointSizeF(point_size)
        self._font.setBold(bold)
        fm = QFontMetricsF(self._font)
        w, h = fm.horizontalAdvance(text) + 6.0, fm.height() + 2.0
        if badge is not None:
            w = h = max(w, h)
        self._rect = QRectF(-w / 2, -h / 2, w, h)

    def boundingRect(self) -> QRectF:
        return self._rect

    def paint(self, painter: QPainter, option, widget=None) -> None:
        painter.setRenderHint(QPainter.RenderHint.Antialiasing)
        painter.setPen(Qt.PenStyle.NoPen)
        if self._badge is not None:
            painter.setBrush(self._badge)
            painter.drawEllipse(self._rect)
        else:
            painter.setBrush(QColor(255, 255, 255, 170))
            painter.drawRoundedRect(self._rect, 3, 3)
        painter.setFont(self._font)
        painter.setPen(self._colour)
        painter.drawText(self._rect, Qt.AlignmentFlag.AlignCenter, self.text)


class _Layer(QGraphicsItem):
    """An item that draws nothing: a parent for handles, stacked above the seams."""

    def __init__(self) -> None:
        super().__init__()
        self.setFlag(QGraphicsItem.GraphicsItemFlag.ItemHasNoContents)

    def boundingRect(self) -> QRectF:
        return QRectF()

    def paint(self, painter, option, widget=None) -> None:
        pass


def handle(xy, rgb, parent: QGraphicsItem | None = None, round_: bool = False) -> QGraphicsItem:
    """A small handle of constant pixel size at panel cm ``xy``: a square (vertex) or a circle (control)."""
    s = HANDLE_PX
    item = (QGraphicsEllipseItem if round_ else QGraphicsRectItem)(-s / 2, -s / 2, s, s, parent)
    item.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations)
    item.setPos(scene_point(*xy))
    item.setPen(cosmetic_pen(rgb, 1.2))
    item.setBrush(QColor(255, 255, 255))
    return item


class PanelItem(QGraphicsPathItem):
    """One panel: filled outline in its colour (hatched red when it has a problem), and on a layer above the
    seams its name, its vertex handles and (when selected) its curve controls.

    Attributes:
        panel, offset: what it shows (panel cm; canvas cm of the panel's origin).
        problem: why the panel cannot be cut, or ``None``.
        vertices_cm: ``(n, 2)`` vertices in canvas cm.
        edges_cm: per edge, ``(m, 2)`` canvas cm points along it.
        controls_cm: ``{(edge, j): (x, y)}`` curve controls in canvas cm.
        layer: the item holding the handles (add it to the scene with :meth:`add_to`).
        marks: the CAD marks drawn on it (see :func:`app.ui.canvas_marks.mark_items`).
    """

    def __init__(self, panel: Panel, offset, rgb, problem: str | None) -> None:
        super().__init__()
        self.panel, self.offset, self.problem, self.rgb = panel, (float(offset[0]), float(offset[1])), problem, rgb
        off = np.asarray(self.offset)
        self.vertices_cm = np.asarray(panel.vertices, float).reshape(-1, 2) + off
        self.edges_cm = [_safe_edge_points(panel, k, EDGE_STEP_CM) + off for k in range(len(panel.edges))]
        n = len(panel.vertices)
        self.controls_cm = {(k, j): tuple(np.asarray(c, float) + off) for k, e in enumerate(panel.edges)
                            if e.kind in ("quadratic", "cubic") for j, c in enumerate(e.controls)}
        outline = (np.concatenate([pts[:-1] for pts in self.edges_cm]) - off) if self.edges_cm else np.zeros((0, 2))
        self.setPath(polyline_path(outline, closed=True))
        self.setPos(scene_point(*self.offset))
        self.setZValue(Z_PANEL)
        colour = QColor(*(rgb if problem is None else PROBLEM_RGB))
        self._colour = colour
        if problem is None:
            self.setBrush(QColor(colour.red(), colour.green(), colour.blue(), FILL_ALPHA))
            self.setToolTip(panel.name)
        else:
            self.setBrush(QBrush(QColor(colour.red(), colour.green(), colour.blue(), 200),
                                 Qt.BrushStyle.BDiagPattern))
            self.setToolTip(f"{panel.name}: {problem}")
        centre = area_centroid(outline)
        self.layer = _Layer()
        self.layer.setPos(self.pos())
        self.layer.setZValue(Z_HANDLES)
        self.label = Label(panel.name, self.layer, colour=(20, 20, 20), point_size=8.0, bold=True)  # over seams
        self.label.setPos(scene_point(*centre))
        hrgb = (colour.red(), colour.green(), colour.blue())
        self.vertex_handles = [handle(v, hrgb, self.layer) for v in panel.vertices]
        self._controls: list[QGraphicsItem] = []
        dash = cosmetic_pen((90, 90, 90), 1.0, Qt.PenStyle.DashLine)
        for k, e in enumerate(panel.edges):
            if e.kind not in ("quadratic", "cubic"):
                continue
            a, b = panel.vertices[k], panel.vertices[(k + 1) % n]
            ends = (a, b) if e.kind == "cubic" else None
            for j, c in enumerate(e.controls):
                for end in ((a, b) if ends is None else (ends[j],)):
                    line = QGraphicsLineItem(scene_point(*c).x(), scene_point(*c).y(), scene_point(*end).x(),
                                             scene_point(*end).y(), self.layer)
                    line.setPen(dash)
                    self._controls.append(line)
                self._controls.append(handle(c, (60, 60, 60), self.layer, round_=True))
        from app.ui.canvas_marks import mark_items

        self.marks = mark_items(panel, self.edges_cm, self.offset, self)
        self._selected_vertex: int | None = None
        self.set_selected(False)

    def add_to(self, scene: QGraphicsScene) -> None:
        scene.addItem(self)
        scene.addItem(self.layer)

    def remove(self) -> None:
        scene = self.scene()
        if scene is not None:
            scene.removeItem(self.layer)
            scene.removeItem(self)

    def set_selected(self, on: bool) -> None:
        """Thicker outline and visible curve controls for the selected panel."""
        self.selected = on
        pen = QPen(self._colour, 3.0 if on else 1.5)
        pen.setCosmetic(True)
        pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
        self.setPen(pen)
        for item in self._controls:
            item.setVisible(on)
        self.setZValue(Z_PANEL + (0.5 if on else 0.0))
        self.layer.setZValue(Z_HANDLES + (0.5 if on else 0.0))

    def set_selected_vertex(self, i: int | None) -> None:
        """Fill the handle of vertex ``i`` (``None``: no vertex selected)."""
        for k, h in enumerate(self.vertex_handles):
            h.setBrush(self._colour if k == i else QColor(255, 255, 255))
        self._selected_vertex = i

    def contains_cm(self, x: float, y: float) -> bool:
        """Whether canvas cm ``(x, y)`` lies inside the outline."""
        return self.path().contains(QPointF(x - self.offset[0], -(y - self.offset[1])))


def sewn_edges(seam: Seam, items: dict[str, PanelItem]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The canvas cm points ``(m, 2)`` along both sewn edges of ``seam`` as ``items`` draw them (``None`` for a side
    naming a panel or edge that is not there)."""
    return tuple(items[name].edges_cm[e] if name in items and 0 <= e < len(items[name].edges_cm) else None
                 for name, e in ((seam.panel_a, seam.edge_a), (seam.panel_b, seam.edge_b)))


def same_points(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Whether two point arrays (or ``None``) are the same points."""
    if a is None or b is None:
        return a is b
    return a is b or (a.shape == b.shape and bool(np.array_equal(a, b)))


def seam_items(k: int, seam: Seam, items: dict[str, PanelItem], rgb) -> list[QGraphicsItem]:
    """Both sewn edges of seam ``k`` (on the panels drawn by ``items``) as thick lines in ``rgb``, each with a
    badge ``k + 1`` at its middle; nothing for a side naming a panel or edge that is not there."""
    out: list[QGraphicsItem] = []
    tip = f"Seam {k + 1}: {seam.panel_a}:{seam.edge_a} - {seam.panel_b}:{seam.edge_b}"
    for pts, (r0, r1) in zip(sewn_edges(seam, items), (seam.range_a, seam.range_b), strict=True):
        if pts is None:
            continue
        if (r0, r1) != (0.0, 1.0):
            pts = curves.resample(pts, np.linspace(r0, r1, max(2, int(len(pts) * max(r1 - r0, 0.0)) + 2)))
        line = QGraphicsPathItem(polyline_path(pts))
        line.setPen(cosmetic_pen(rgb, 3.0))
        line.setZValue(Z_SEAM)
        line.setToolTip(tip)
        badge = Label(str(k + 1), colour=(255, 255, 255), badge=rgb, point_size=7.0, bold=True)
        badge.setPos(scene_point(*curves.resample(pts, np.array([0.5]))[0]))
        badge.setZValue(Z_SEAM_LABEL)
        badge.setToolTip(tip)
        out += [line, badge]
    return out


# -- hit testing and snapping (canvas cm; the canvas converts its pixel tolerances) -----------------------------
def ordered(items: dict[str, PanelItem], selected: str | None) -> list[tuple[str, PanelItem]]:
    """Panels topmost first: the selected one, then the others in reverse drawing order."""
    out = list(reversed(items.items()))
    return sorted(out, key=lambda p: p[0] != selected)


def edge_at(items: dict[str, PanelItem], selected: str | None, p, tol: float,
            only: str | None = None) -> tuple[str, int] | None:
    """The edge ``(panel, k)`` nearest canvas cm ``p`` within ``tol`` cm (of panel ``only`` if given)."""
    best, found = tol, None
    for name, item in ordered(items, selected):
        if only is not None and name != only:
            continue
        for k, pts in enumerate(item.edges_cm):
            d = nearest_on_polyline(pts, p)[0] if len(pts) > 1 else np.inf
            if d < best - 1e-9:
                best, found = d, (name, k)
    return found


def hit_test(items: dict[str, PanelItem], selected: str | None, p, tol: float) -> tuple | None:
    """What lies at canvas cm ``p`` (``tol`` cm for handles and edges), first match of:
    ``("control", panel, edge, j)`` (selected panel only), ``("vertex", panel, i)``, ``("edge", panel, k)``,
    ``("body", panel)``; ``None`` for empty paper."""
    p = np.asarray(p, float)
    if selected in items:
        for (k, j), c in items[selected].controls_cm.items():
            if np.hypot(*(np.asarray(c) - p)) <= tol:
                return ("control", selected, k, j)
    for name, item in ordered(items, selected):
        if len(item.vertices_cm):
            d = np.linalg.norm(item.vertices_cm - p, axis=1)
            if d.min() <= tol:
                return ("vertex", name, int(np.argmin(d)))
    edge = edge_at(items, selected, p, tol)
    if edge is not None:
        return ("edge", *edge)
    for name, item in ordered(items, selected):
        if item.contains_cm(*p):
            return ("body", name)
    return None


def snap_point(items: dict[str, PanelItem], xy, vertex_cm: float, exclude: tuple[str, int] | None = None) -> np.ndarray:
    """Canvas cm ``xy`` snapped to the nearest vertex within ``vertex_cm`` (not ``exclude = (panel, i)``),
    else to the 1 cm grid."""
    xy = np.asarray(xy, float)
    best, out = vertex_cm, None
    for name, item in items.items():
        if len(item.vertices_cm) == 0:
            continue
        d = np.linalg.norm(item.vertices_cm - xy, axis=1)
        if exclude is not None and exclude[0] == name:
            d[exclude[1]] = np.inf
        i = int(np.argmin(d))
        if d[i] <= best:
            best, out = d[i], item.vertices_cm[i]
    return np.array(out, float) if out is not None else np.round(xy)


# -- tool feedback -----------------------------------------------------------------------------------------------
def _quadratic(a, c, b) -> np.ndarray:
    return curves.bezier(np.asarray([a, c, b], float), np.linspace(0.0, 1.0, 24))


def draw_preview(points: list, controls: dict, cursor, closing: bool) -> list[QGraphicsItem]:
    """The panel being drawn: its edges so far (curved where ``controls[edge]`` is set), a dashed rubber band
    to ``cursor`` (or the closing edge when ``closing``), and a handle per point (the first one orange)."""
    if not points:
        return []
    line = [np.asarray(points[:1], float)]
    for i in range(1, len(points)):
        c = controls.get(i - 1)
        line.append(np.asarray([points[i]], float) if c is None else _quadratic(points[i - 1], c, points[i])[1:])
    solid = QGraphicsPathItem(polyline_path(np.concatenate(line)))
    solid.setPen(cosmetic_pen((20, 20, 20), 1.5))
    out: list[QGraphicsItem] = [solid]
    end = points[0] if closing else cursor
    if end is not None:
        c = controls.get(len(points) - 1) if closing else None
        band = QGraphicsPathItem(polyline_path(np.asarray([points[-1], end], float) if c is None
                                               else _quadratic(points[-1], c, end)))
        band.setPen(cosmetic_pen((20, 20, 20), 1.0, Qt.PenStyle.DashLine))
        out.append(band)
    out += [handle(p, (230, 90, 0) if i == 0 else (20, 20, 20)) for i, p in enumerate(points)]
    for item in out:
        item.setZValue(Z_PREVIEW)
    return out


def edge_highlight(points_cm: np.ndarray, alpha: int) -> QGraphicsItem:
    """A wide orange stroke over an edge (the sew tool's pick, lighter for the edge under the cursor)."""
    item = QGraphicsPathItem(polyline_path(points_cm))
    item.setPen(cosmetic_pen((255, 160, 0), 7.0, alpha=alpha))
    item.setZValue(Z_PICK)
    return item
