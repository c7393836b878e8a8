"""The Place dock and the seam-suggestion dialog: where each panel starts its drape, and seams for patterns that
come without them.

The dock lists the arrangement points of the project's body (chest, waist, hip front and back, shoulders, upper
arms, forearms, thighs, shins, neck, head), or takes the one nearest a click on the mannequin; "Place panel" puts
the selected panel at the chosen point, "Seen from inside" turns it to face the body (front/back flipped), "Wrap"
bends it round the body part; "Arrange all" places every panel from the seams, names and shapes. The window turns
each request into one undoable edit.
"""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from diffgi.garment.arrange.seam_suggest import SeamSuggestion
from diffgi.garment.pattern import Seam


class PlacementPanel(QWidget):
    """The Place dock's widget; it edits nothing itself, it asks (signals)."""

    place_requested = Signal(str, str, bool, bool)  # panel, point, inside, wrap
    arrange_requested = Signal()
    suggest_requested = Signal()
    arrangement_toggled = Signal(bool)
    picking_toggled = Signal(bool)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._panel: str | None = None
        self.where = QLabel("No panel selected")
        self.where.setWordWrap(True)
        self.points = QComboBox()
        self.pick = QCheckBox("Pick the point on the mannequin (click it in the 3D view)")
        self.pick.toggled.connect(self.picking_toggled.emit)
        self.inside = QCheckBox("Seen from inside (flip front/back)")
        self.wrap = QCheckBox("Wrap around the body")
        self.wrap.setChecked(True)
        self.place = QPushButton("Place panel", clicked=self._place)
        self.arrange = QPushButton("Arrange all panels", clicked=self.arrange_requested.emit)
        self.suggest = QPushButton("Suggest seams...", clicked=self.suggest_requested.emit)
        self.show_arrangement = QCheckBox("Show the arrangement in 3D (not the drape)")
        self.show_arrangement.toggled.connect(self.arrangement_toggled.emit)
        lay = QVBoxLayout(self)
        for w in (self.where, QLabel("Arrangement point:"), self.points, self.pick, self.inside, self.wrap, self.place,
                  self.arrange, self.suggest, self.show_arrangement):
            lay.addWidget(w)
        lay.addStretch(1)
        self.place.setEnabled(False)

    def set_points(self, labels: dict[str, str]) -> None:
        """The arrangement points offered (name -> words), keeping the current choice when it is still there."""
        current = self.points.currentData()
        self.points.blockSignals(True)
        self.points.clear()
        for name, label in labels.items():
            self.points.addItem(label, name)
        k = self.points.findData(current)
        self.points.setCurrentIndex(max(k, 0))
        self.points.blockSignals(False)

    def show_panel(self, name: str | None, point: str | None = None, inside: bool = False,
                   wrapped: bool = True) -> None:
        """Show the selected panel and where it is placed (``point``: its arrangement point, if known)."""
        self._panel = name
        self.place.setEnabled(name is not None)
        if name is None:
            self.where.setText("No panel selected")
            return
        self.where.setText(f"Panel '{name}'" + (f": at {self.points.itemText(self.points.findData(point))}"
                                                if point and self.points.findData(point) >= 0 else ""))
        if point is not None and self.points.findData(point) >= 0:
            self.points.setCurrentIndex(self.points.findData(point))
        self.inside.setChecked(inside)
        self.wrap.setChecked(wrapped)

    def choose(self, point: str) -> None:
        """Pick an arrangement point by name (as a click on the mannequin would)."""
        k = self.points.findData(point)
        if k < 0:
            raise ValueError(f"no arrangement point {point!r}")
        self.points.setCurrentIndex(k)

    def _place(self) -> None:
        if self._panel is not None and self.points.currentData():
            self.place_requested.emit(self._panel, self.points.currentData(), self.inside.isChecked(),
                                      self.wrap.isChecked())


class SeamSuggestionDialog(QDialog):
    """The suggested seams with a check box each (all checked); :meth:`chosen` gives the ticked ones."""

    def __init__(self, suggestions: list[SeamSuggestion], parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Suggested seams")
        self.list = QListWidget()
        for s in suggestions:
            q = s.seam
            item = QListWidgetItem(f"{q.panel_a} edge {q.edge_a}  \u2194  {q.panel_b} edge {q.edge_b}   "
                                   f"({s.reason}; score {s.score:.2f})")
            item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            item.setCheckState(Qt.CheckState.Checked if s.score >= 0.5 else Qt.CheckState.Unchecked)
            item.setData(Qt.ItemDataRole.UserRole, q)
            self.list.addItem(item)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        lay = QVBoxLayout(self)
        lay.addWidget(QLabel(f"{len(suggestions)} seams suggested from edge lengths, notches, shapes and where the "
                             "edges lie on the body. Untick the ones you do not want." if suggestions else
                             "No unsewn edges pair up: every likely seam is sewn already."))
        lay.addWidget(self.list)
        lay.addWidget(buttons)
        self.resize(640, 420)

    def chosen(self) -> list[Seam]:
        """The ticked seams."""
        return [self.list.item(i).data(Qt.ItemDataRole.UserRole) for i in range(self.list.count())
                if self.list.item(i).checkState() == Qt.CheckState.Checked]
