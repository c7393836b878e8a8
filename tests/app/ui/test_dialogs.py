"""The template dialog (body measurements, design parameters), the design-space dialog and the sleeve dialog."""

from __future__ import annotations

import pytest

pytest.importorskip("PySide6")

from app.ui.dialogs import DESIGN_FIELDS, DesignDialog, SleeveDialog, TemplateDialog  # noqa: E402
from diffgi.garment import templates  # noqa: E402
from diffgi.garment.templates import Body, Design  # noqa: E402


def test_template_dialog_gives_the_chosen_family_body_and_design(qtbot):
    d = TemplateDialog(family="skirt")
    qtbot.addWidget(d)
    d.show()
    assert d.values() == ("skirt", Body(), Design())
    d.family.setCurrentText("trousers")
    d.body_boxes["hip"].setValue(104.0)
    d.design_boxes["trouser_hem"].setValue(38.0)
    family, body, design = d.values()
    assert family == "trousers" and body.hip == 104.0 and design.trouser_hem == 38.0
    # only what the family reads is shown
    for name, box in d.design_boxes.items():
        assert d._design_form.isRowVisible(box) == (name in DESIGN_FIELDS["trousers"]), name
    assert templates.make(family, body, design).panel_names  # the values make a pattern
    assert set(DESIGN_FIELDS) == set(templates.FAMILIES)


def test_design_dialog_gives_a_family_a_variation_and_a_body(qtbot):
    from diffgi.garment.designs import FAMILIES

    d = DesignDialog(family="dress", variation=4, body=Body(height=180.0))
    qtbot.addWidget(d)
    d.show()
    assert [d.family.itemText(k) for k in range(d.family.count())] == list(FAMILIES)
    assert d.values() == ("dress", 4, Body(height=180.0))
    d.family.setCurrentText("jumpsuit")
    d.variation.setValue(17)
    d.body_boxes["waist"].setValue(70.0)
    assert d.values() == ("jumpsuit", 17, Body(height=180.0, waist=70.0))


def test_sleeve_dialog_emits_every_change(qtbot):
    d = SleeveDialog(Design())
    qtbot.addWidget(d)
    with qtbot.waitSignal(d.changed) as got:
        d.length.setValue(15.0)
    assert got.args == [15.0, Design().sleeve_width, Design().cap_height]
    d.set_design(Design(sleeve_length=30.0))  # shown without emitting
    assert d.length.value() == 30.0
