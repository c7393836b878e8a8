"""The marks a CAD piece carries, drawn on its panel: internal lines (dashed), the grain line (with arrow heads),
the mirror line of a piece cut on the fold (dash-dot), notches (short ticks into the panel) and drill holes
(small circled crosses). All are children of the panel's item, in panel centimetres."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QRectF, Qt
from PySide6.QtWidgets import QGraphicsEllipseItem, QGraphicsItem, QGraphicsLineItem, QGraphicsPathItem

from app.ui.canvas_items import cosmetic_pen, polyline_path, scene_point
from diffgi.garment import curves
from diffgi.garment.pattern import Panel

MARK_RGB = (70, 70, 70)
NOTCH_CM, HOLE_CM, ARROW_CM = 1.0, 0.4, 1.2


def _line(a, b, pen, parent) -> QGraphicsLineItem:
    pa, pb = scene_point(*a), scene_point(*b)
    item = QGraphicsLineItem(pa.x(), pa.y(), pb.x(), pb.y(), parent)
    item.setPen(pen)
    return item


def mark_items(panel: Panel, edges_cm: list[np.ndarray], offset, parent: QGraphicsItem) -> dict[str, list]:
    """The panel's marks as child items of ``parent``; ``{"internal", "grain", "mirror", "notch", "hole"}`` lists.

    Args:
        panel: the panel (its marks in panel cm).
        edges_cm: per edge, canvas cm points along it (for the notches); ``offset`` is subtracted.
        offset: canvas cm of the panel's origin.
        parent: the panel's item (its local coordinates are the panel's, y flipped).
    """
    off = np.asarray(offset, dtype=np.float64)
    out: dict[str, list] = {"internal": [], "grain": [], "mirror": [], "notch": [], "hole": []}
    dash = cosmetic_pen(MARK_RGB, 1.0, Qt.PenStyle.DashLine)
    solid = cosmetic_pen(MARK_RGB, 1.2)
    for line in panel.internal_lines:
        item = QGraphicsPathItem(polyline_path(np.asarray(line, dtype=np.float64)), parent)
        item.setPen(dash)
        out["internal"].append(item)
    if panel.grain_line is not None:
        a, b = (np.asarray(p, dtype=np.float64) for p in panel.grain_line)
        d = b - a
        length = float(np.linalg.norm(d))
        out["grain"].append(_line(a, b, solid, parent))
        if length > 0:
            u, n = d / length, np.array([-d[1], d[0]]) / length
            for tip, back in ((b, -u), (a, u)):  # a head at each end: the grain runs both ways
                for side in (1.0, -1.0):
                    out["grain"].append(_line(tip, tip + ARROW_CM * (back + 0.5 * side * n), solid, parent))
    if panel.mirror_line is not None:
        out["mirror"].append(_line(*panel.mirror_line, cosmetic_pen(MARK_RGB, 1.0, Qt.PenStyle.DashDotLine), parent))
    for k, t in panel.notches:
        if not 0 <= k < len(edges_cm):
            continue
        pts = edges_cm[k] - off
        if len(pts) < 2:
            continue
        q = curves.resample(pts, np.array([max(t - 0.01, 0.0), t, min(t + 0.01, 1.0)]))
        d = q[2] - q[0]
        norm = float(np.linalg.norm(d))
        if norm == 0:
            continue
        inward = np.array([-d[1], d[0]]) / norm  # outlines run counter-clockwise: the inside is on the left
        out["notch"].append(_line(q[1], q[1] + NOTCH_CM * inward, cosmetic_pen(MARK_RGB, 2.0), parent))
    for x, y in panel.drill_holes:
        c = scene_point(x, y)
        ring = QGraphicsEllipseItem(QRectF(c.x() - HOLE_CM, c.y() - HOLE_CM, 2 * HOLE_CM, 2 * HOLE_CM), parent)
        ring.setPen(solid)
        out["hole"] += [ring, _line((x - HOLE_CM, y), (x + HOLE_CM, y), solid, parent),
                        _line((x, y - HOLE_CM), (x, y + HOLE_CM), solid, parent)]
    return out
