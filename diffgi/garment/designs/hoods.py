"""Hoods: two halves sewn at the back of the head and the crown, their neck edges sewn to a bodice's necklines (cm).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from diffgi.garment.pattern import Edge, Panel, Pattern, Seam

# a neckline to sew a hood half to: (panel, edge index, the range of that edge the half takes)
NeckPart = tuple[str, int, tuple[float, float]]


@dataclass(frozen=True)
class HoodDesign:
    """What shapes a hood: its height above the neck edge and depth from the face to the back of the head (cm)."""

    height: float = 38.0
    depth: float = 28.0

    @classmethod
    def sample(cls, rng: np.random.Generator) -> HoodDesign:
        return cls(height=float(rng.uniform(34.0, 40.0)), depth=float(rng.uniform(25.0, 29.0)))


def hood_half(name: str, front_neck: float, back_neck: float, hood: HoodDesign = HoodDesign()) -> Panel:
    """A hood half seen from its side: the neck edge (front part, back part) along the bottom, the face opening at
    ``x = 0``; edges 0 front neck, 1 back neck, 2 back of the head, 3 crown, 4 face opening."""
    a, b, c = (0.0, 0.0), (front_neck, 0.0), (front_neck + back_neck, 0.0)
    back_top = hood.depth
    d, e = (front_neck + back_neck + 2.0, back_top), (10.0, hood.height)
    return Panel(name, (a, b, c, d, e), (Edge(), Edge(), Edge("quadratic", ((c[0] + 6.0, back_top / 2),)),
                                          Edge("quadratic", ((d[0] - 2.0, hood.height),)), Edge()))


def with_hood(pattern: Pattern, front: tuple[NeckPart, NeckPart], back: tuple[str, int],
              hood: HoodDesign = HoodDesign()) -> Pattern:
    """``pattern`` with a two-piece hood (``hood_left``, ``hood_right``) sewn to its necklines.

    Args:
        front: the front neckline's part on the wearer's left, then on the right. A whole front's neck edge
            (drawn from ``+x``, the wearer's left, to ``-x``) gives ``((front, k, (0, 0.5)), (front, k, (0.5, 1)))``.
        back: the back panel and its neck edge.
    """
    def length(part: NeckPart) -> float:
        name, k, (lo, hi) = part
        return pattern.panel(name).edge_length(k) * (hi - lo)

    bn = pattern.panel(back[0]).edge_length(back[1])
    left = hood_half("hood_left", length(front[0]), bn / 2, hood)
    right = hood_half("hood_right", length(front[1]), bn / 2, hood)
    (fl, kl, rl), (fr, kr, rr) = front
    seams = (
        Seam("hood_left", 2, "hood_right", 2, reverse=False), Seam("hood_left", 3, "hood_right", 3, reverse=False),
        Seam("hood_left", 0, fl, kl, True, (0.0, 1.0), rl),
        Seam("hood_left", 1, back[0], back[1], True, (0.0, 1.0), (0.5, 1.0)),
        Seam("hood_right", 0, fr, kr, False, (0.0, 1.0), rr),
        Seam("hood_right", 1, back[0], back[1], False, (0.0, 1.0), (0.0, 0.5)),
    )
    return replace(pattern, panels=pattern.panels + (left, right), seams=pattern.seams + seams)
