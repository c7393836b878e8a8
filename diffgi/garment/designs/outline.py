"""Panels built from named edges, so that a design's seams name edges ("side", "neck") instead of counting them.

All lengths are centimetres; a panel is drawn as seen from outside the garment.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from diffgi.garment.pattern import Edge, Panel, Pattern, Seam


@dataclass
class Outline:
    """A panel outline under construction: corners with the name and shape of the edge that leaves each."""

    name: str
    corners: list[tuple[float, float]] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    edges: list[Edge] = field(default_factory=list)

    def add(self, corner: tuple[float, float], edge: str, shape: Edge | None = None) -> Outline:
        """Append ``corner`` and the edge ``edge`` that starts there (straight unless ``shape``)."""
        self.corners.append((float(corner[0]), float(corner[1])))
        self.names.append(edge)
        self.edges.append(shape or Edge())
        return self

    def panel(self) -> Panel:
        """The panel as drawn (:meth:`Garment.pattern` turns every outline counter-clockwise)."""
        return Panel(self.name, tuple(self.corners), tuple(self.edges))

    def index(self, edge: str) -> int:
        """The index of the edge named ``edge``."""
        return self.names.index(edge)


class Garment:
    """Panels and seams of a design under construction, with edges found by name."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.outlines: dict[str, Outline] = {}
        self.seams: list[Seam] = []

    def add(self, outline: Outline) -> Outline:
        """Add a panel; returns it."""
        if outline.name in self.outlines:
            raise ValueError(f"two panels named {outline.name!r}")
        self.outlines[outline.name] = outline
        return outline

    def edge(self, panel: str, edge: str) -> int:
        """The index of edge ``edge`` of ``panel``."""
        return self.outlines[panel].index(edge)

    def sew(self, a: tuple[str, str], b: tuple[str, str], reverse: bool = True,
            range_a: tuple[float, float] = (0.0, 1.0), range_b: tuple[float, float] = (0.0, 1.0)) -> None:
        """Sew edge ``a = (panel, edge name)`` to ``b``; ``reverse`` pairs the start of one with the end of the
        other."""
        self.seams.append(Seam(a[0], self.edge(*a), b[0], self.edge(*b), reverse, range_a, range_b))

    def rename(self, names: dict[str, str]) -> None:
        """Rename panels (``{old: new}``), in the seams too."""
        from dataclasses import replace

        self.outlines = {names.get(k, k): o for k, o in self.outlines.items()}
        for o in self.outlines.values():
            o.name = names.get(o.name, o.name)
        self.seams = [replace(s, panel_a=names.get(s.panel_a, s.panel_a), panel_b=names.get(s.panel_b, s.panel_b))
                      for s in self.seams]

    def pattern(self) -> Pattern:
        """The finished pattern, every outline counter-clockwise (seen from outside), with no placements."""
        return Pattern(self.name, tuple(o.panel() for o in self.outlines.values()),
                       tuple(self.seams)).counter_clockwise()


def arc(centre: tuple[float, float], radius: float, a0: float, a1: float, n: int = 12) -> Edge:
    """A polyline edge along a circular arc from angle ``a0`` to ``a1`` (radians; its ``n - 1`` inner points)."""
    t = np.linspace(a0, a1, n + 1)[1:-1]
    pts = np.c_[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)]
    return Edge("polyline", tuple((float(x), float(y)) for x, y in pts))


def polar(centre: tuple[float, float], radius: float, angle: float) -> tuple[float, float]:
    """The point at ``radius`` and ``angle`` (radians) from ``centre``."""
    return (centre[0] + radius * float(np.cos(angle)), centre[1] + radius * float(np.sin(angle)))


def of_pattern(pattern: Pattern) -> Garment:
    """A :class:`Garment` holding ``pattern``'s panels and seams, their edges named ``e0``, ``e1``, ..."""
    g = Garment(pattern.name)
    for p in pattern.panels:
        g.add(Outline(p.name, list(p.vertices), [f"e{k}" for k in range(len(p.edges))], list(p.edges)))
    g.seams = list(pattern.seams)
    return g


def lowest_edge(outline: Outline) -> str:
    """The name of the edge whose ends are lowest (a hem)."""
    y = np.array([c[1] for c in outline.corners])
    ends = y + np.roll(y, -1)
    return outline.names[int(np.argmin(ends))]
