"""Sewing patterns: panels with curved edges, seams, 3D placements.

Units are centimetres, 2D pattern coordinates have ``y`` up. A panel's
outline is its vertices joined in order by its edges (edge ``k`` runs from
vertex ``k`` to vertex ``k + 1``, the last one closes the loop). A seam sews
an edge (or a range of it) of one panel to an edge of another; ``reverse``
says the two edges run against each other, as sewn edges of two outlines
that are both counter-clockwise usually do.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field

import numpy as np

from diffgi.garment import curves

SAMPLE_STEP_CM = 0.5  # curve sampling step for outlines


@dataclass(frozen=True)
class Edge:
    """One edge of a panel outline.

    Attributes:
        kind: ``"line"``, ``"quadratic"``, ``"cubic"``, ``"arc"`` or ``"polyline"``.
        controls: absolute control points (cm): 1 for quadratic, 2 for cubic,
            the interior points for a polyline, none otherwise.
        arc: ``(radius_cm, large_arc, right)`` for an arc.
    """

    kind: str = "line"
    controls: tuple[tuple[float, float], ...] = ()
    arc: tuple[float, bool, bool] | None = None


@dataclass(frozen=True)
class Wrap:
    """How a placed panel is bent around a body part: about an axis in the panel's plane, ``radius`` cm behind it.

    The panel's points are rolled onto the cylinder of that radius whose axis runs parallel to the line through
    ``through`` at ``angle`` degrees (from the panel's ``+x``, in its own 2D frame), on the inner side of the
    panel (its ``-z``, towards the body); points on that line stay where the flat placement puts them. The
    bend is isometric: lengths along the panel are kept.

    With ``cone`` (``sin`` of a cone's half angle, in ``(0, 1]``) the panel is rolled onto a cone instead, the
    start of a ring sector (a circle skirt's piece): ``through`` is the ring's centre (the cone's apex) and
    ``angle`` the direction from it along the piece's middle (``-90``: down). The cone's axis runs that way,
    ``radius`` cm behind the point ``radius / cone`` cm from the apex on that middle line, which stays put; a
    ring about the apex becomes a circle about the axis (``cone`` times as wide: ``1`` lays it flat). Also
    isometric.

    Attributes:
        radius: cm; negative bends the panel towards its ``+z`` instead (a panel placed seen from inside).
        through: ``(x, y)`` cm, a point of the panel's 2D frame on the line that stays put (a cone: its apex).
        angle: degrees; 90 bends the panel's ``x`` around a vertical (``y``) axis.
        cone: ``0`` for a cylinder, else the sine of the cone's half angle.
    """

    radius: float
    through: tuple[float, float] = (0.0, 0.0)
    angle: float = 90.0
    cone: float = 0.0

    def bend(self, uv_n2: np.ndarray) -> np.ndarray:
        """``(N, 3)`` the bent positions (cm, the panel's own 3D frame: ``z = 0`` is the flat panel) of ``(N, 2)``
        pattern points."""
        if self.cone > 0:
            return self._cone(np.asarray(uv_n2, dtype=np.float64))
        a = np.radians(self.angle)
        axis, across = np.array([np.cos(a), np.sin(a)]), np.array([np.sin(a), -np.cos(a)])
        q = np.asarray(uv_n2, dtype=np.float64) - self.through
        t, s = q @ axis, q @ across
        phi = s / self.radius
        flat = self.through + t[:, None] * axis + (self.radius * np.sin(phi))[:, None] * across
        return np.c_[flat, -self.radius * (1.0 - np.cos(phi))]

    def _cone(self, uv: np.ndarray) -> np.ndarray:
        a = np.radians(self.angle)
        d, e = np.array([np.cos(a), np.sin(a)]), np.array([np.sin(a), -np.cos(a)])
        s, sign, r = min(float(self.cone), 1.0), float(np.sign(self.radius) or 1.0), abs(self.radius)
        c = float(np.sqrt(max(1.0 - s * s, 0.0)))
        rho0 = r / s
        q = uv - self.through
        rho = np.linalg.norm(q, axis=1)
        phi = np.arctan2(q @ e, q @ d) / s  # the angle about the apex, spread round the axis
        along = rho0 * (1.0 - c) + rho * c  # along d from the apex
        out_ = rho * s * np.cos(phi) - rho0 * s  # towards +z from the panel (0 on the middle line's fixed point)
        flat = np.asarray(self.through) + along[:, None] * d + (rho * s * np.sin(phi))[:, None] * e
        return np.c_[flat, sign * out_]


@dataclass(frozen=True)
class Panel:
    """A pattern piece.

    Attributes:
        name: unique within the pattern.
        vertices: outline corners ``(x, y)`` in cm.
        edges: one :class:`Edge` per vertex.
        translation: ``(x, y, z)`` cm of the panel's origin at the start of a drape.
        rotation: XYZ Euler angles in degrees of that placement.
        grain_line: optional ``((x0, y0), (x1, y1))``.
        notches: ``(edge index, fraction along it)`` pairs.
        internal_lines: polylines inside the panel (darts, placement marks).
        label: free text (cut instructions).
        drill_holes: punch marks ``(x, y)`` cm inside the panel.
        mirror_line: ``((x0, y0), (x1, y1))``, the fold line of a piece cut on the fold (the panel is the whole,
            unfolded piece, symmetric about this line), or ``None``.
        quantity: how many of this piece are cut (a mirrored copy counts as one).
        mirror_of: for the mirrored copy of a piece cut as a pair, the name of the piece it mirrors; ``""``
            otherwise.
        annotation: the piece's other annotation lines as a CAD file gives them (``"Category: SHELL"``, ...).
        wrap: how the placed panel is bent around the body (:class:`Wrap`), or ``None`` (flat).
    """

    name: str
    vertices: tuple[tuple[float, float], ...]
    edges: tuple[Edge, ...]
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    grain_line: tuple[tuple[float, float], tuple[float, float]] | None = None
    notches: tuple[tuple[int, float], ...] = ()
    internal_lines: tuple[tuple[tuple[float, float], ...], ...] = ()
    label: str = ""
    drill_holes: tuple[tuple[float, float], ...] = ()
    mirror_line: tuple[tuple[float, float], tuple[float, float]] | None = None
    quantity: int = 1
    mirror_of: str = ""
    annotation: tuple[str, ...] = ()
    wrap: Wrap | None = None

    def edge_points(self, k: int, step: float = SAMPLE_STEP_CM) -> np.ndarray:
        """``(n, 2)`` points along edge ``k``, both ends included."""
        n = len(self.vertices)
        e = self.edges[k]
        return curves.sample(e.kind, self.vertices[k], self.vertices[(k + 1) % n], e.controls, e.arc, step)

    def outline(self, step: float = SAMPLE_STEP_CM) -> np.ndarray:
        """``(N, 2)`` closed outline (first point not repeated), in the panel's own orientation."""
        return np.concatenate([self.edge_points(k, step)[:-1] for k in range(len(self.edges))])

    def edge_length(self, k: int) -> float:
        """Length of edge ``k`` in cm."""
        return curves.polyline_length(self.edge_points(k, 0.1))

    def problem(self) -> str | None:
        """Why this panel cannot be cut (too few vertices, bad curves, a self-intersecting or empty
        outline), or ``None`` when it is fine (remembered per panel: panels are immutable)."""
        return _panel_problem(self)


@functools.lru_cache(maxsize=4096)
def _panel_problem(panel: Panel) -> str | None:
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity

    if len(panel.vertices) < 3:
        return f"an outline needs at least three vertices, got {len(panel.vertices)}"
    if len(panel.edges) != len(panel.vertices):
        return f"{len(panel.edges)} edges for {len(panel.vertices)} vertices"
    try:
        outline = panel.outline()
    except ValueError as exc:
        return str(exc)
    poly = Polygon(outline)
    if not poly.is_valid:
        return f"the outline is not simple ({explain_validity(poly)})"
    if poly.area <= 0:
        return "the outline has no area"
    return None


@dataclass(frozen=True)
class Seam:
    """Edge ``edge_a`` of ``panel_a`` sewn to ``edge_b`` of ``panel_b``.

    ``range_a``/``range_b`` are fractions of each edge (default the whole
    edge); ``reverse`` pairs the start of one with the end of the other.
    """

    panel_a: str
    edge_a: int
    panel_b: str
    edge_b: int
    reverse: bool = True
    range_a: tuple[float, float] = (0.0, 1.0)
    range_b: tuple[float, float] = (0.0, 1.0)

    def to_meta(self) -> dict:
        """The seam as stored in geometry-image metadata."""
        return {"a": [self.panel_a, self.edge_a, *self.range_a], "b": [self.panel_b, self.edge_b, *self.range_b],
                "reverse": self.reverse}


@dataclass(frozen=True)
class Pattern:
    """Panels and the seams between them."""

    name: str
    panels: tuple[Panel, ...]
    seams: tuple[Seam, ...] = ()
    labels: tuple[str, ...] = field(default=())

    def panel(self, name: str) -> Panel:
        """The panel called ``name``; ``ValueError`` if there is none."""
        for p in self.panels:
            if p.name == name:
                return p
        raise ValueError(f"pattern '{self.name}' has no panel '{name}'")

    @property
    def panel_names(self) -> list[str]:
        """Panel names in order."""
        return [p.name for p in self.panels]

    def validate(self, seam_tolerance_cm: float = 1.0) -> list[str]:
        """Check the pattern; returns warnings, raises ``ValueError`` on errors.

        Errors: no panels, duplicate names, fewer than three vertices, edge
        counts that do not match, bad curve controls, a self-intersecting
        outline, a seam naming a missing panel or edge. Warnings (also issued
        with :mod:`warnings`): sewn lengths that differ by more than
        ``seam_tolerance_cm``.
        """
        if not self.panels:
            raise ValueError(f"pattern '{self.name}' has no panels")
        names = self.panel_names
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"pattern '{self.name}': duplicate panel name(s) {', '.join(sorted(dup))}")
        for p in self.panels:
            problem = p.problem()
            if problem is not None:
                raise ValueError(f"panel '{p.name}': {problem}")
        found = []
        for s in self.seams:
            for pname, k in ((s.panel_a, s.edge_a), (s.panel_b, s.edge_b)):
                if pname not in names:
                    raise ValueError(f"seam {pname}:{k}: no panel '{pname}'")
                n = len(self.panel(pname).edges)
                if not 0 <= k < n:
                    raise ValueError(f"seam {pname}:{k}: panel '{pname}' has edges 0..{n - 1}")
            la = self.panel(s.panel_a).edge_length(s.edge_a) * (s.range_a[1] - s.range_a[0])
            lb = self.panel(s.panel_b).edge_length(s.edge_b) * (s.range_b[1] - s.range_b[0])
            if abs(la - lb) > seam_tolerance_cm:
                found.append(f"seam {s.panel_a}:{s.edge_a} - {s.panel_b}:{s.edge_b}: lengths differ "
                             f"({la:.1f} cm vs {lb:.1f} cm)")
        for w in found:
            warnings.warn(w, stacklevel=2)
        return found

    def without_problems(self) -> tuple[Pattern, dict[str, str]]:
        """The pattern less every panel with a :meth:`Panel.problem` (and the seams that name one,
        or an edge it lacks); and ``{panel name: problem}`` of what was left out."""
        from dataclasses import replace

        skipped = {p.name: q for p in self.panels if (q := p.problem()) is not None}
        panels = tuple(p for p in self.panels if p.name not in skipped)
        kept = {p.name: len(p.edges) for p in panels}
        seams = tuple(s for s in self.seams if s.panel_a in kept and s.panel_b in kept
                      and 0 <= s.edge_a < kept[s.panel_a] and 0 <= s.edge_b < kept[s.panel_b])
        return replace(self, panels=panels, seams=seams), skipped

    def counter_clockwise(self) -> Pattern:
        """The same pattern with every outline counter-clockwise (edge indices renumbered, seams kept)."""
        from dataclasses import replace

        panels, remap = [], {}
        for p in self.panels:
            x, y = p.outline().T
            if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) >= 0:
                panels.append(p)
                continue
            n = len(p.vertices)
            # reversed loop: new vertex i = old vertex (n - i) % n; new edge j = old edge n - 1 - j, flipped
            verts = tuple(p.vertices[(n - i) % n] for i in range(n))
            edges = []
            for j in range(n):
                e = p.edges[n - 1 - j]
                ctrl = tuple(reversed(e.controls))
                arc = None if e.arc is None else (e.arc[0], e.arc[1], not e.arc[2])
                edges.append(Edge(e.kind, ctrl, arc))
            remap[p.name] = n
            notches = tuple((n - 1 - k, 1.0 - t) for k, t in p.notches)
            panels.append(replace(p, vertices=verts, edges=tuple(edges), notches=notches))
        seams = []
        for s in self.seams:
            a, ra, b, rb, rev = s.edge_a, s.range_a, s.edge_b, s.range_b, s.reverse
            if s.panel_a in remap:
                a, ra, rev = remap[s.panel_a] - 1 - a, (1 - ra[1], 1 - ra[0]), not rev
            if s.panel_b in remap:
                b, rb, rev = remap[s.panel_b] - 1 - b, (1 - rb[1], 1 - rb[0]), not rev
            seams.append(Seam(s.panel_a, a, s.panel_b, b, rev, ra, rb))
        return replace(self, panels=tuple(panels), seams=tuple(seams))
