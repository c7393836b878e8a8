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
from diffgi.garment.designs.hoods import with_hood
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


def _hood(pattern: Pattern, front: str, back: str) -> Pattern:
    """``pattern`` with a two-piece hood sewn to the neck edges (edge 4) of ``front`` and ``back``."""
    return replace(with_hood(pattern, ((front, 4, (0.0, 0.5)), (front, 4, (0.5, 1.0))), (back, 4)),
                   name=f"hooded {pattern.name}")


def hoodie(body: T.Body = T.Body()) -> Pattern:
    """The tee with a two-piece hood (8 panels), no placements."""
    return _unplaced(replace(_hood(T.make("tee", body), "front", "back"), name="hoodie"))


def _lengthened(panel: Panel, cm: float) -> Panel:
    """``panel`` with its hem (the points on its lowest line) moved ``cm`` lower; the control points of the edges
    that end there move half as far."""
    low = min(y for _, y in panel.vertices)
    moved = [abs(y - low) < 1e-6 for _, y in panel.vertices]
    points = tuple((x, y - cm) if m else (x, y) for (x, y), m in zip(panel.vertices, moved, strict=True))
    n = len(points)
    edges = tuple(replace(e, controls=tuple((x, y - cm * (moved[k] + moved[(k + 1) % n]) / 2) for x, y in e.controls))
                  for k, e in enumerate(panel.edges))
    return replace(panel, vertices=points, edges=edges)


# The dress template's bodice is as long as the body's shoulder-to-waist height, and rides up over the bust:
# draped alone its waist seam sits 7 cm above the natural waist (where the trousers' waist sits).
JUMPSUIT_BODICE_DROP_CM = 7.0


def jumpsuit(body: T.Body = T.Body()) -> Pattern:
    """12 panels: the dress bodice (lengthened by :data:`JUMPSUIT_BODICE_DROP_CM` to reach the trousers' waist),
    the tee's sleeves, the trousers sewn to the bodice's waist, a two-piece hood; no placements."""
    tee, dress, trousers = T.make("tee", body), T.make("dress", body), T.make("trousers", body)
    rename = {"front": "bodice_front", "back": "bodice_back"}
    sleeves = tuple(p for p in tee.panels if "sleeve" in p.name)
    sleeve_seams = tuple(replace(s, panel_a=rename.get(s.panel_a, s.panel_a), panel_b=rename.get(s.panel_b, s.panel_b))
                         for s in tee.seams if "sleeve" in s.panel_a or "sleeve" in s.panel_b)
    bodice = tuple(_lengthened(p, JUMPSUIT_BODICE_DROP_CM) for p in dress.panels if p.name.startswith("bodice"))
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
