"""Dialogs: a new project from a template (body measurements and design parameters) or from the design space
(a family and a variation, on a body), and the sleeve tool."""

from __future__ import annotations

from dataclasses import fields

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from diffgi.garment import templates
from diffgi.garment.templates import Body, Design

# what each template family reads of the design (the others are hidden for it)
DESIGN_FIELDS = {
    "tee": ("body_length", "sleeve_length", "sleeve_width", "cuff_width", "cap_height", "neck_width", "neck_depth",
            "ease"),
    "shirt": ("body_length", "sleeve_length", "sleeve_width", "cuff_width", "cap_height", "neck_width", "neck_depth",
              "ease"),
    "dress": ("dress_length", "neck_width", "neck_depth", "ease", "flare"),
    "skirt": ("skirt_length", "ease", "flare"),
    "trousers": ("ease", "trouser_hem"),
}
RANGES = {"arm_angle": (10.0, 80.0), "flare": (1.0, 3.0), "ease": (0.0, 40.0)}  # others: 1..250 cm


def _label(name: str) -> str:
    return name.replace("_", " ").capitalize()


def _spin(value: float, lo: float, hi: float, suffix: str = " cm", step: float = 0.5) -> QDoubleSpinBox:
    box = QDoubleSpinBox()
    box.setRange(lo, hi)
    box.setDecimals(1)
    box.setSingleStep(step)
    box.setSuffix(suffix)
    box.setValue(value)
    return box


def _body_box(body: Body) -> tuple[QGroupBox, dict[str, QDoubleSpinBox]]:
    box, boxes = QGroupBox("Body measurements"), {}
    form = QFormLayout(box)
    for f in fields(Body):
        lo, hi = RANGES.get(f.name, (1.0, 250.0))
        boxes[f.name] = _spin(getattr(body, f.name), lo, hi, " deg" if f.name == "arm_angle" else " cm")
        form.addRow(_label(f.name), boxes[f.name])
    return box, boxes


class TemplateDialog(QDialog):
    """Pick a template family, the body measurements and the design parameters."""

    def __init__(self, parent: QWidget | None = None, family: str = "tee", body: Body = Body(),
                 design: Design = Design()) -> None:
        super().__init__(parent)
        self.setWindowTitle("New from template")
        self.family = QComboBox()
        self.family.addItems(list(templates.FAMILIES))
        self.family.setCurrentText(family)
        self.design_boxes: dict[str, QDoubleSpinBox] = {}
        body_box, self.body_boxes = _body_box(body)
        design_box = QGroupBox("Design")
        self._design_form = QFormLayout(design_box)
        for f in fields(Design):
            lo, hi = RANGES.get(f.name, (1.0, 250.0))
            box = _spin(getattr(design, f.name), lo, hi, "" if f.name == "flare" else " cm",
                        0.05 if f.name == "flare" else 0.5)
            self.design_boxes[f.name] = box
            design_form_label = QLabel(_label(f.name))
            self._design_form.addRow(design_form_label, box)
        row = QHBoxLayout()
        row.addWidget(body_box)
        row.addWidget(design_box)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        form = QFormLayout()
        form.addRow("Garment", self.family)
        layout.addLayout(form)
        layout.addLayout(row)
        layout.addWidget(buttons)
        self.family.currentTextChanged.connect(self._show_fields)
        self._show_fields(family)

    def _show_fields(self, family: str) -> None:
        wanted = DESIGN_FIELDS.get(family, ())
        for name, box in self.design_boxes.items():
            self._design_form.setRowVisible(box, name in wanted)

    def values(self) -> tuple[str, Body, Design]:
        """The chosen ``(family, body, design)``."""
        body = Body(**{k: b.value() for k, b in self.body_boxes.items()})
        design = Design(**{k: b.value() for k, b in self.design_boxes.items()})
        return self.family.currentText(), body, design


class DesignDialog(QDialog):
    """Pick a family of the design space (:mod:`diffgi.garment.designs`), a variation of it and the body."""

    def __init__(self, parent: QWidget | None = None, family: str = "top", variation: int = 0,
                 body: Body = Body()) -> None:
        from diffgi.garment.designs import FAMILIES

        super().__init__(parent)
        self.setWindowTitle("New from the design space")
        self.family = QComboBox()
        self.family.addItems(list(FAMILIES))
        self.family.setCurrentText(family)
        self.variation = QSpinBox()
        self.variation.setRange(0, 999_999)
        self.variation.setValue(variation)
        self.variation.setToolTip("Each number is another design of the family: necklines, sleeves, skirt kinds, "
                                  "lengths and widths drawn at random")
        body_box, self.body_boxes = _body_box(body)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form = QFormLayout()
        form.addRow("Garment", self.family)
        form.addRow("Variation", self.variation)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(body_box)
        layout.addWidget(buttons)

    def values(self) -> tuple[str, int, Body]:
        """The chosen ``(family, variation, body)``."""
        return (self.family.currentText(), self.variation.value(),
                Body(**{k: b.value() for k, b in self.body_boxes.items()}))


class SleeveDialog(QDialog):
    """Sleeve length, width and cap height; every change is applied at once (``changed``) for a live re-drape."""

    changed = Signal(float, float, float)  # sleeve length, sleeve width, cap height (cm)

    def __init__(self, design: Design, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Sleeve")
        self.length = _spin(design.sleeve_length, 2.0, 80.0)
        self.width = _spin(design.sleeve_width, 20.0, 60.0)
        self.cap = _spin(design.cap_height, 2.0, 20.0)
        form = QFormLayout(self)
        form.addRow("Sleeve length", self.length)
        form.addRow("Sleeve width", self.width)
        form.addRow("Cap height", self.cap)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.accept)
        form.addRow(buttons)
        for box in (self.length, self.width, self.cap):
            box.valueChanged.connect(self._emit)

    def _emit(self) -> None:
        self.changed.emit(self.length.value(), self.width.value(), self.cap.value())

    def set_design(self, design: Design) -> None:
        """Show a design's sleeve values without emitting ``changed``."""
        for box, v in ((self.length, design.sleeve_length), (self.width, design.sleeve_width),
                       (self.cap, design.cap_height)):
            box.blockSignals(True)
            box.setValue(v)
            box.blockSignals(False)

