"""The canvas's drawing surface: a graphics view on cm paper that zooms and pans, and the cm rulers along
its top and left that follow it.

Scene coordinates are ``(cm_x, -cm_y)`` (pattern ``y`` up is screen up).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from PySide6.QtCore import QEvent, QPoint, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QKeyEvent, QMouseEvent, QPainter, QPen
from PySide6.QtWidgets import QFrame, QGraphicsScene, QGraphicsView, QMenu, QWidget

RULER_PX = 22  # thickness
LABEL_SPACING_PX = 60  # numbered ticks at least this far apart
ZOOM_RANGE = (0.3, 400.0)  # pixels per cm
SCENE_CM = 5000.0  # the scene spans +-this, so there is always room to pan


class ViewHandler(Protocol):
    """What the view hands mouse and key events to (positions are viewport pixels)."""

    def on_press(self, pos: QPointF) -> None: ...
    def on_move(self, pos: QPointF) -> None: ...
    def on_release(self, pos: QPointF) -> None: ...
    def on_double_click(self, pos: QPointF) -> None: ...
    def context_menu(self, pos: QPoint) -> QMenu | None: ...
    def wants_key(self, key: int) -> bool: ...
    def on_key(self, key: int) -> bool: ...
    def update_cursor(self) -> None: ...


class CanvasView(QGraphicsView):
    """The graphics view of the canvas: white paper with a cm grid (a line every 1 cm once they are 6 px apart,
    a darker one every 10 cm), wheel zoom about the cursor, middle-drag and space+drag panning. Other mouse
    buttons, the context menu and keys go to ``handler``."""

    transformed = Signal()  # the view panned, zoomed or resized (the rulers repaint)

    def __init__(self, scene: QGraphicsScene, handler: ViewHandler) -> None:
        super().__init__(scene)
        self._handler = handler
        self._pan_from: QPointF | None = None
        self.space_held = False
        self.setFrameShape(QFrame.Shape.NoFrame)
        self.setRenderHint(QPainter.RenderHint.Antialiasing)
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.SmartViewportUpdate)  # only what changed
        self.setCacheMode(QGraphicsView.CacheModeFlag.CacheBackground)  # the grid is drawn once per view change
        self.setOptimizationFlags(QGraphicsView.OptimizationFlag.DontSavePainterState)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.NoAnchor)
        self.setResizeAnchor(QGraphicsView.ViewportAnchor.AnchorViewCenter)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setSceneRect(QRectF(-SCENE_CM, -SCENE_CM, 2 * SCENE_CM, 2 * SCENE_CM))

    def px_per_cm(self) -> float:
        return self.transform().m11()

    def drawBackground(self, painter: QPainter, rect: QRectF) -> None:
        painter.fillRect(rect, QColor(255, 255, 255))
        s = self.px_per_cm()
        for step, rgb in ((1.0, (236, 236, 236)), (10.0, (200, 205, 215))):
            if step * s < 6:  # too dense to be useful
                continue
            pen = QPen(QColor(*rgb), 0)
            painter.setPen(pen)
            x0, x1 = np.floor(rect.left() / step) * step, rect.right()
            y0, y1 = np.floor(rect.top() / step) * step, rect.bottom()
            for x in np.arange(x0, x1 + step, step):
                painter.drawLine(QPointF(x, rect.top()), QPointF(x, rect.bottom()))
            for y in np.arange(y0, y1 + step, step):
                painter.drawLine(QPointF(rect.left(), y), QPointF(rect.right(), y))

    def zoom(self, factor: float, anchor: QPointF) -> None:
        """Zoom by ``factor`` keeping the scene point under viewport pixel ``anchor`` where it is."""
        s = self.px_per_cm()
        factor = float(np.clip(s * factor, *ZOOM_RANGE)) / s
        fixed = self.viewportTransform().inverted()[0].map(anchor)
        self.scale(factor, factor)
        moved = self.viewportTransform().map(fixed) - anchor
        self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() + round(moved.x()))
        self.verticalScrollBar().setValue(self.verticalScrollBar().value() + round(moved.y()))
        self.transformed.emit()

    def wheelEvent(self, event) -> None:
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom(1.2**steps, event.position())
        event.accept()

    def scrollContentsBy(self, dx: int, dy: int) -> None:
        super().scrollContentsBy(dx, dy)
        self.transformed.emit()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self.transformed.emit()

    def mousePressEvent(self, event: QMouseEvent) -> None:
        b = event.button()
        if b == Qt.MouseButton.MiddleButton or (b == Qt.MouseButton.LeftButton and self.space_held):
            self._pan_from = event.position()
            self.viewport().setCursor(Qt.CursorShape.ClosedHandCursor)
        elif b == Qt.MouseButton.LeftButton:
            self._handler.on_press(event.position())
        event.accept()

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        if self._pan_from is not None:
            d = event.position() - self._pan_from
            self._pan_from = event.position()
            self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() - round(d.x()))
            self.verticalScrollBar().setValue(self.verticalScrollBar().value() - round(d.y()))
        else:
            self._handler.on_move(event.position())
        event.accept()

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        if self._pan_from is not None:
            self._pan_from = None
            self._handler.update_cursor()
        elif event.button() == Qt.MouseButton.LeftButton:
            self._handler.on_release(event.position())
        event.accept()

    def mouseDoubleClickEvent(self, event: QMouseEvent) -> None:
        if event.button() == Qt.MouseButton.LeftButton:
            self._handler.on_double_click(event.position())
        event.accept()

    def contextMenuEvent(self, event) -> None:
        menu = self._handler.context_menu(event.pos())
        if menu is not None:
            menu.exec(event.globalPos())

    def event(self, event: QEvent) -> bool:
        # keys the canvas uses win over window shortcuts while it has something to use them on
        if event.type() == QEvent.Type.ShortcutOverride and self._handler.wants_key(event.key()):
            event.accept()
            return True
        return super().event(event)

    def keyPressEvent(self, event: QKeyEvent) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self.space_held = True
            self.viewport().setCursor(Qt.CursorShape.OpenHandCursor)
        elif not self._handler.on_key(event.key()):
            super().keyPressEvent(event)

    def keyReleaseEvent(self, event: QKeyEvent) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self.space_held = False
            self._handler.update_cursor()
        else:
            super().keyReleaseEvent(event)



def tick_steps(px_per_cm: float) -> tuple[float, float]:
    """``(numbered step, minor step)`` in cm for a zoom of ``px_per_cm``: 1, 2 or 5 times a power of ten,
    numbered ticks at least ``LABEL_SPACING_PX`` apart and minor ticks at least 5 px apart."""
    raw = LABEL_SPACING_PX / max(px_per_cm, 1e-9)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 5, 10) if m * power >= raw)
    for div in (10, 5, 2, 1):
        if step / div * px_per_cm >= 5:
            return step, step / div
    return step, step


class Ruler(QWidget):
    """A ruler for ``view`` (scene = ``(cm_x, -cm_y)``), horizontal (x cm) or vertical (y cm, up)."""

    def __init__(self, view: QGraphicsView, orientation: Qt.Orientation, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.view, self.orientation = view, orientation
        self.marker: float | None = None  # the cursor position (cm), drawn as a red tick
        if orientation == Qt.Orientation.Horizontal:
            self.setFixedHeight(RULER_PX)
        else:
            self.setFixedWidth(RULER_PX)
        self._font = QFont()
        self._font.setPointSizeF(7.0)

    def set_marker(self, value_cm: float | None) -> None:
        self.marker = value_cm
        self.update()

    def _to_px(self, value_cm: float) -> float:
        """Pixel along the ruler of ``value_cm`` (the ruler is aligned with the view's viewport)."""
        t = self.view.viewportTransform()
        if self.orientation == Qt.Orientation.Horizontal:
            return t.map(QPointF(value_cm, 0.0)).x()
        return t.map(QPointF(0.0, -value_cm)).y()

    def visible_range(self) -> tuple[float, float]:
        """The cm range the viewport shows along this ruler, low to high."""
        inv = self.view.viewportTransform().inverted()[0]
        vp = self.view.viewport()
        a, b = inv.map(QPointF(0, 0)), inv.map(QPointF(vp.width(), vp.height()))
        if self.orientation == Qt.Orientation.Horizontal:
            return a.x(), b.x()
        return -b.y(), -a.y()

    def paintEvent(self, event) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), QColor(244, 244, 240))
        p.setFont(self._font)
        horizontal = self.orientation == Qt.Orientation.Horizontal
        size = self.height() if horizontal else self.width()
        step, minor = tick_steps(self.view.transform().m11())
        lo, hi = self.visible_range()
        p.setPen(QPen(QColor(90, 90, 90), 1))
        first = math.floor(lo / minor)
        for n in range(first, math.ceil(hi / minor) + 1):
            value = n * minor
            px = self._to_px(value)
            numbered = abs(value / step - round(value / step)) < 1e-6
            half = not numbered and abs(2 * value / step - round(2 * value / step)) < 1e-6
            length = size * (0.6 if numbered else 0.4 if half else 0.22)
            if horizontal:
                p.drawLine(QPointF(px, size), QPointF(px, size - length))
            else:
                p.drawLine(QPointF(size, px), QPointF(size - length, px))
            if numbered:
                text = f"{value:g}"
                if horizontal:
                    p.drawText(QRectF(px + 2, 0, 60, size * 0.55), Qt.AlignmentFlag.AlignLeft, text)
                else:
                    p.save()
                    p.translate(2, px - 2)
                    p.rotate(-90)
                    p.drawText(QRectF(0, 0, 60, size * 0.55), Qt.AlignmentFlag.AlignLeft, text)
                    p.restore()
        p.setPen(QPen(QColor(170, 170, 170), 1))
        if horizontal:
            p.drawLine(0, size - 1, self.width(), size - 1)
        else:
            p.drawLine(size - 1, 0, size - 1, self.height())
        if self.marker is not None:
            px = self._to_px(self.marker)
            p.setPen(QPen(QColor(220, 0, 0), 1))
            if horizontal:
                p.drawLine(QPointF(px, 0), QPointF(px, size))
            else:
                p.drawLine(QPointF(0, px), QPointF(size, px))
        p.end()
