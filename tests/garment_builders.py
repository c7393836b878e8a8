"""Garments beyond the five templates, built as a designer would draw them, without placements (cm).

- :func:`tube_skirt`: two rectangles named "panel 1" and "panel 2", sewn up both sides;
- :func:`poncho`: two rectangles sewn at the shoulders, a neck opening between (wide enough for the head);
- :func:`hoodie`: the tee with a hood of two halves sewn to its neckline;
- :func:`jumpsuit`: 12 panels, the dress bodice with the tee's sleeves, the trousers sewn to its waist and a hood.

Used by the auto-arrangement tests and ``benchmarks/arrange_drapes.py``.
"""

from __future__ import annotations

from dataclasses import replace

from diffgi.garment import templates as T
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam


def _unplaced(pattern: Pattern) -> Pattern:
    return replace(pattern, panels=tuple(replace(p, translation=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0))
                                         for p in pattern.panels))


def _rect(name: str, w: float, h: float) -> Panel:
    return Panel(name, ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h)), (Edge(),) * 4)


def tube_skirt(body: T.Body = T.Body()) -> Pattern:
    """Two rectangles as wide as half the hip plus 1 cm ease, 60 cm long, sewn along both long sides."""
    w = (body.hip + 2.0) / 2
    return Pattern("tube skirt", (_rect("panel 1", w, 60.0), _rect("panel 2", w, 60.0)),
                   (Seam("panel 1", 1, "panel 2", 3), Seam("panel 1", 3, "panel 2", 1)))


def poncho() -> Pattern:
    """Two 80 x 70 cm rectangles sewn along the top on both sides of a 32 cm neck opening (a slit's 64 cm round
    passes a head of about 57 cm)."""
    pts = ((0.0, 0.0), (80.0, 0.0), (80.0, 70.0), (56.0, 70.0), (24.0, 70.0), (0.0, 70.0))
    a, b = Panel("panel 1", pts, (Edge(),) * 6), Panel("panel 2", pts, (Edge(),) * 6)
    return Pattern("poncho", (a, b), (Seam("panel 1", 2, "panel 2", 4), Seam("panel 1", 4, "panel 2", 2)))


def _hood_half(name: str, front_neck: float, back_neck: float) -> Panel:
    """A hood half seen from its side: the neck edge (front part, back part) along the bottom, the face opening at
    ``x = 0``; edges 0 front neck, 1 back neck, 2 back of the head, 3 crown, 4 face opening."""
    a, b, c = (0.0, 0.0), (front_neck, 0.0), (front_neck + back_neck, 0.0)
    d, e = (front_neck + back_neck + 2.0, 28.0), (10.0, 38.0)
    return Panel(name, (a, b, c, d, e), (Edge(), Edge(), Edge("quadratic", ((c[0] + 6.0, 14.0),)),
                                          Edge("quadratic", ((d[0] - 2.0, 38.0),)), Edge()))


def _hood(pattern: Pattern, front: str, back: str) -> Pattern:
    """``pattern`` with a two-piece hood sewn to the neck edges (edge 4) of ``front`` and ``back``."""
    fn, bn = pattern.panel(front).edge_length(4), pattern.panel(back).edge_length(4)
    left, right = _hood_half("hood_left", fn / 2, bn / 2), _hood_half("hood_right", fn / 2, bn / 2)
    seams = (
        Seam("hood_left", 2, "hood_right", 2, reverse=False), Seam("hood_left", 3, "hood_right", 3, reverse=False),
        Seam("hood_left", 0, front, 4, True, (0.0, 1.0), (0.0, 0.5)),
        Seam("hood_left", 1, back, 4, True, (0.0, 1.0), (0.5, 1.0)),
        Seam("hood_right", 0, front, 4, False, (0.0, 1.0), (0.5, 1.0)),
        Seam("hood_right", 1, back, 4, False, (0.0, 1.0), (0.0, 0.5)),
    )
    return replace(pattern, name=f"hooded {pattern.name}", panels=pattern.panels + (left, right),
                   seams=pattern.seams + seams)


def hoodie(body: T.Body = T.Body()) -> Pattern:
    """The tee with a two-piece hood (8 panels), no placements."""
    return _unplaced(replace(_hood(T.make("tee", body), "front", "back"), name="hoodie"))


def jumpsuit(body: T.Body = T.Body()) -> Pattern:
    """12 panels: the dress bodice, the tee's sleeves, the trousers sewn to the bodice's waist, a two-piece hood;
    no placements."""
    tee, dress, trousers = T.make("tee", body), T.make("dress", body), T.make("trousers", body)
    rename = {"front": "bodice_front", "back": "bodice_back"}
    sleeves = tuple(p for p in tee.panels if "sleeve" in p.name)
    sleeve_seams = tuple(replace(s, panel_a=rename.get(s.panel_a, s.panel_a), panel_b=rename.get(s.panel_b, s.panel_b))
                         for s in tee.seams if "sleeve" in s.panel_a or "sleeve" in s.panel_b)
    bodice = tuple(p for p in dress.panels if p.name.startswith("bodice"))
    bodice_seams = tuple(s for s in dress.seams if s.panel_a.startswith("bodice") and s.panel_b.startswith("bodice"))
    waist = (  # bodice hems (edge 0, seen from outside) to the legs' waist edges (edge 2)
        Seam("bodice_front", 0, "right_f", 2, True, (0.0, 0.5), (0.0, 1.0)),
        Seam("bodice_front", 0, "left_f", 2, True, (0.5, 1.0), (0.0, 1.0)),
        Seam("bodice_back", 0, "left_b", 2, True, (0.0, 0.5), (0.0, 1.0)),
        Seam("bodice_back", 0, "right_b", 2, True, (0.5, 1.0), (0.0, 1.0)),
    )
    top = Pattern("jumpsuit", bodice + sleeves + trousers.panels,
                  bodice_seams + sleeve_seams + trousers.seams + waist)
    return _unplaced(replace(_hood(top, "bodice_front", "bodice_back"), name="jumpsuit"))
