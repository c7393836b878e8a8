"""The side panels of the window: the panel list, a panel's properties, and the seam list.

Each dock shows the current project (``show(project)``) and asks for edits by
signal; the window turns those into undo commands.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor, QIcon, QPixmap
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QHeaderView,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.model.project import Project
from app.ui.colours import PROBLEM_RGB, panel_rgb, seam_rgb


def swatch(rgb: tuple[int, int, int], size: int = 12) -> QIcon:
    """A square icon of one colour."""
    pix = QPixmap(size, size)
    pix.fill(QColor(*rgb))
    return QIcon(pix)


class PanelList(QListWidget):
    """The panels in pattern order with their colours; a panel that cannot be cut is marked."""

    selected = Signal(str)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.currentTextChanged.connect(lambda text: self.selected.emit(text.split("  ")[0] if text else ""))

    def show_project(self, project: Project, current: str | None) -> None:
        key = (tuple((p.name, p.problem()) for p in project.pattern.panels), project.wrong_side)
        if key == getattr(self, "_shown", None):  # a shape edit: only the selection may have changed
            self._select(current)
            return
        self._shown = key
        self.blockSignals(True)
        self.clear()
        for k, panel in enumerate(project.pattern.panels):
            problem = panel.problem()
            notes = ([f"not cut: {problem}"] if problem else []) + (["wrong side out"] if panel.name in
                                                                       project.wrong_side else [])
            item = QListWidgetItem(swatch(PROBLEM_RGB if problem else panel_rgb(k)),
                                   panel.name + (f"  ({'; '.join(notes)})" if notes else ""))
            item.setData(Qt.ItemDataRole.UserRole, panel.name)
            self.addItem(item)
            if panel.name == current:
                self.setCurrentItem(item)
        self.blockSignals(False)

    def _select(self, name: str | None) -> None:
        self.blockSignals(True)
        for i in range(self.count()):
            if self.item(i).data(Qt.ItemDataRole.UserRole) == name:
                self.setCurrentRow(i)
                break
        else:
            self.setCurrentRow(-1)
        self.blockSignals(False)

    def current_name(self) -> str | None:
        item = self.currentItem()
        return None if item is None else item.data(Qt.ItemDataRole.UserRole)


class PanelProperties(QWidget):
    """Name, grain line angle, label (cut instructions, fabric side) and symmetric editing of one panel."""

    renamed = Signal(str, str)  # old, new
    grain_changed = Signal(str, float)  # panel, degrees from the panel's y axis
    label_changed = Signal(str, str)
    symmetric_changed = Signal(str, bool)
    side_changed = Signal(str, bool)  # panel, wrong side out

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.panel: str | None = None
        self.name = QLineEdit()
        self.grain = QDoubleSpinBox()
        self.grain.setRange(-180.0, 180.0)
        self.grain.setSuffix(" deg")
        self.grain.setKeyboardTracking(False)
        self.label = QLineEdit()
        self.label.setPlaceholderText("e.g. cut 2, fabric right side up")
        self.symmetric = QCheckBox("Edit both halves (mirror about the centre line)")
        self.side = QComboBox()
        self.side.addItems(["Right side out", "Wrong side out"])
        form = QFormLayout(self)
        form.addRow("Name", self.name)
        form.addRow("Grain line", self.grain)
        form.addRow("Fabric side", self.side)
        form.addRow("Label", self.label)
        form.addRow(self.symmetric)
        self.name.editingFinished.connect(self._rename)
        self.grain.valueChanged.connect(lambda v: self.panel and self.grain_changed.emit(self.panel, float(v)))
        self.label.editingFinished.connect(lambda: self.panel and self.label_changed.emit(self.panel,
                                                                                           self.label.text()))
        self.symmetric.toggled.connect(lambda on: self.panel and self.symmetric_changed.emit(self.panel, bool(on)))
        self.side.currentIndexChanged.connect(lambda i: self.panel and self.side_changed.emit(self.panel, i == 1))
        self.setEnabled(False)

    def _rename(self) -> None:
        if self.panel and self.name.text().strip() and self.name.text().strip() != self.panel:
            self.renamed.emit(self.panel, self.name.text().strip())

    def show_panel(self, project: Project, name: str | None) -> None:
        widgets = (self.name, self.grain, self.label, self.symmetric, self.side)
        for w in widgets:
            w.blockSignals(True)
        try:
            if name is None or name not in project.pattern.panel_names:
                self.panel = None
                self.setEnabled(False)
                self.name.clear()
                self.label.clear()
                return
            panel = project.pattern.panel(name)
            self.panel = name
            self.setEnabled(True)
            self.name.setText(name)
            self.label.setText(panel.label)
            self.grain.setValue(grain_angle(panel.grain_line))
            self.symmetric.setChecked(name in project.symmetric)
            self.side.setCurrentIndex(1 if name in project.wrong_side else 0)
        finally:
            for w in widgets:
                w.blockSignals(False)


def grain_angle(grain) -> float:
    """Degrees of a grain line from the panel's ``+y`` axis (0 when none is set)."""
    if grain is None:
        return 0.0
    (x0, y0), (x1, y1) = grain
    return float(np.degrees(np.arctan2(-(x1 - x0), y1 - y0)))


def grain_line(panel, degrees: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """A grain line through the panel's centre, ``degrees`` from its ``+y`` axis, 60% of its height long."""
    v = np.asarray(panel.outline())
    c, h = v.mean(axis=0), 0.3 * (v[:, 1].max() - v[:, 1].min())
    d = np.array([-np.sin(np.radians(degrees)), np.cos(np.radians(degrees))]) * h
    return (tuple(map(float, c - d)), tuple(map(float, c + d)))  # type: ignore[return-value]


class SeamList(QWidget):
    """The seams (colour, the two sewn edges, which way round) with Remove and Flip."""

    remove = Signal(int)
    flip = Signal(int)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.table = QTableWidget(0, 3)
        self.table.setHorizontalHeaderLabels(["Edge", "sewn to", "ends"])
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QTableWidget.SelectionBehavior.SelectRows)
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        remove, flip = QPushButton("Remove"), QPushButton("Flip ends")
        remove.clicked.connect(lambda: self._row() is not None and self.remove.emit(self._row()))
        flip.clicked.connect(lambda: self._row() is not None and self.flip.emit(self._row()))
        buttons = QHBoxLayout()
        buttons.addWidget(remove)
        buttons.addWidget(flip)
        layout = QVBoxLayout(self)
        layout.addWidget(self.table)
        layout.addLayout(buttons)

    def _row(self) -> int | None:
        rows = self.table.selectionModel().selectedRows()
        return rows[0].row() if rows else None

    def show_project(self, project: Project) -> None:
        if project.pattern.seams == getattr(self, "_shown", None):
            return
        self._shown = project.pattern.seams
        self.table.setRowCount(len(project.pattern.seams))
        for k, s in enumerate(project.pattern.seams):
            a = QTableWidgetItem(swatch(seam_rgb(k)), f"{k + 1}: {s.panel_a} edge {s.edge_a + 1}")
            b = QTableWidgetItem(f"{s.panel_b} edge {s.edge_b + 1}")
            c = QTableWidgetItem("reversed" if s.reverse else "same way")
            for col, item in enumerate((a, b, c)):
                self.table.setItem(k, col, item)
