"""Pure edits of a :class:`~app.model.project.Project`: each returns a new project, the old one stays.

Panel coordinates are the panel's own (cm, ``y`` up); the canvas shows a
panel at its project offset. Edits that renumber a panel's edges (inserting
or deleting a vertex, mirroring) carry the seams along: a seam on a split
edge is split in two with its partner's range divided at the same length
fraction; a seam on an edge that disappears is dropped.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app.model.project import Project, Template
from diffgi.garment import curves
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam

Point = tuple[float, float]
MIRROR_TOLERANCE_CM = 0.05  # two vertices are mirror partners when they match this closely


def _pt(p) -> Point:
    return (float(p[0]), float(p[1]))


def _set_panel(project: Project, panel: Panel, seams: tuple[Seam, ...] | None = None) -> Project:
    pattern = project.pattern
    panels = tuple(panel if p.name == panel.name else p for p in pattern.panels)
    return project.with_pattern(replace(pattern, panels=panels, seams=pattern.seams if seams is None else seams))


def centre_x(panel: Panel) -> float:
    """The x (cm) of a panel's vertical centre line (the middle of its vertices' x extent)."""
    x = np.asarray(panel.vertices)[:, 0]
    return float((x.min() + x.max()) / 2)


def mirror_partner(panel: Panel, i: int) -> int | None:
    """The vertex mirroring vertex ``i`` about the centre line, or ``None`` (``i`` itself for a vertex on it)."""
    c = centre_x(panel)
    x, y = panel.vertices[i]
    v = np.asarray(panel.vertices)
    d = np.hypot(v[:, 0] - (2 * c - x), v[:, 1] - y)
    j = int(np.argmin(d))
    return j if d[j] <= MIRROR_TOLERANCE_CM else None


def _control_partner(panel: Panel, k: int) -> int | None:
    """The edge mirroring edge ``k`` (its ends are the partners of ``k``'s ends, swapped)."""
    n = len(panel.vertices)
    a, b = mirror_partner(panel, k), mirror_partner(panel, (k + 1) % n)
    if a is None or b is None:
        return None
    for j in range(n):
        if j == b and (j + 1) % n == a:
            return j
    return None


def move_vertex(project: Project, name: str, i: int, xy: Point) -> Project:
    """Move vertex ``i`` of panel ``name`` to ``xy``; its mirror partner follows in a symmetric panel.

    Curve controls of the two edges at the vertex keep their offset from the segment's ends (they
    move by the same share of the vertex's motion as their position along the edge).
    """
    panel = project.pattern.panel(name)
    moves = {i: _pt(xy)}
    if name in project.symmetric:
        j = mirror_partner(panel, i)
        c = centre_x(panel)
        if j is not None and j != i:
            moves[j] = (2 * c - xy[0], xy[1])
        elif j == i:  # a vertex on the centre line stays on it
            moves[i] = (c, float(xy[1]))
    return replace_panel(project, _moved(panel, moves))


def _moved(panel: Panel, moves: dict[int, Point]) -> Panel:
    n = len(panel.vertices)
    old = np.asarray(panel.vertices, dtype=np.float64)
    new = old.copy()
    for k, p in moves.items():
        new[k] = p
    edges = []
    for k, e in enumerate(panel.edges):
        a, b = k, (k + 1) % n
        if e.controls and (a in moves or b in moves):
            t = np.linspace(0, 1, len(e.controls) + 2)[1:-1]
            ctrl = tuple(_pt(np.asarray(c) + (1 - s) * (new[a] - old[a]) + s * (new[b] - old[b]))
                         for c, s in zip(e.controls, t, strict=True))
            e = replace(e, controls=ctrl)
        edges.append(e)
    return replace(panel, vertices=tuple(_pt(p) for p in new), edges=tuple(edges))


def replace_panel(project: Project, panel: Panel) -> Project:
    """The project with the panel of the same name replaced."""
    return _set_panel(project, panel)


def move_control(project: Project, name: str, k: int, j: int, xy: Point) -> Project:
    """Move control point ``j`` of edge ``k`` (mirrored onto the partner edge in a symmetric panel)."""
    panel = project.pattern.panel(name)
    edges = list(panel.edges)
    ctrl = list(edges[k].controls)
    ctrl[j] = _pt(xy)
    edges[k] = replace(edges[k], controls=tuple(ctrl))
    if name in project.symmetric:
        m = _control_partner(panel, k)
        if m is not None and m != k and len(edges[m].controls) == len(ctrl):
            c = centre_x(panel)
            edges[m] = replace(edges[m], controls=tuple((2 * c - x, y) for x, y in reversed(ctrl)))
    return replace_panel(project, replace(panel, edges=tuple(edges)))


def set_edge_kind(project: Project, name: str, k: int, kind: str) -> Project:
    """Make edge ``k`` a ``line``, ``quadratic`` or ``cubic`` (controls start on the straight chord,
    or keep the curve's points where the degree allows)."""
    if kind not in ("line", "quadratic", "cubic"):
        raise ValueError(f"edge kind {kind!r}: choose line, quadratic or cubic")
    panel = project.pattern.panel(name)
    n = len(panel.vertices)
    a, b = np.asarray(panel.vertices[k]), np.asarray(panel.vertices[(k + 1) % n])
    old = panel.edges[k]
    if kind == "line":
        edge = Edge()
    elif kind == "quadratic":
        mid = panel.edge_points(k, 0.2)
        edge = Edge("quadratic", (_pt(2 * curves.resample(mid, np.array([0.5]))[0] - (a + b) / 2),))
    else:
        if old.kind == "quadratic":  # degree elevation: the same curve
            q = np.asarray(old.controls[0])
            edge = Edge("cubic", (_pt(a + 2 / 3 * (q - a)), _pt(b + 2 / 3 * (q - b))))
        else:
            edge = Edge("cubic", (_pt(a + (b - a) / 3), _pt(a + 2 * (b - a) / 3)))
    edges = list(panel.edges)
    edges[k] = edge
    return replace_panel(project, replace(panel, edges=tuple(edges)))


def _split_edge(panel: Panel, k: int, t: float) -> tuple[Point, Edge, Edge]:
    """Split edge ``k`` at curve parameter ``t``: the new vertex and the two edges."""
    n = len(panel.vertices)
    a, b = np.asarray(panel.vertices[k], float), np.asarray(panel.vertices[(k + 1) % n], float)
    e = panel.edges[k]
    if e.kind in ("quadratic", "cubic"):  # de Casteljau: exact halves
        pts = [a, *map(np.asarray, e.controls), b]
        left, right = [pts[0]], [pts[-1]]
        while len(pts) > 1:
            pts = [(1 - t) * p + t * q for p, q in zip(pts[:-1], pts[1:], strict=True)]
            left.append(pts[0])
            right.append(pts[-1])
        right = right[::-1]
        mid = left[-1]
        first = Edge(e.kind, tuple(_pt(p) for p in left[1:-1]))
        second = Edge(e.kind, tuple(_pt(p) for p in right[1:-1]))
        return _pt(mid), first, second
    if e.kind == "line":
        return _pt(a + t * (b - a)), Edge(), Edge()
    pts = panel.edge_points(k, 0.25)  # arcs and polylines become polylines split at the nearest sample
    cum = np.r_[0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    m = int(np.clip(np.searchsorted(cum, t * cum[-1]), 1, len(pts) - 2))
    return (_pt(pts[m]), Edge("polyline", tuple(_pt(p) for p in pts[1:m])),
            Edge("polyline", tuple(_pt(p) for p in pts[m + 1:-1])))


def _length_fraction(panel: Panel, k: int, t: float) -> float:
    """Share of edge ``k``'s length before curve parameter ``t``."""
    pts = panel.edge_points(k, 0.1)
    cum = np.r_[0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    e = panel.edges[k]
    if e.kind in ("quadratic", "cubic"):
        n = len(panel.vertices)
        ctrl = np.asarray([panel.vertices[k], *e.controls, panel.vertices[(k + 1) % n]], float)
        dense = curves.bezier(ctrl, np.linspace(0, t, 200))
        return float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum() / max(cum[-1], 1e-12))
    return float(t)


def insert_vertex(project: Project, name: str, k: int, t: float = 0.5) -> Project:
    """Split edge ``k`` of panel ``name`` at parameter ``t`` (0..1) with a new vertex ``k + 1``."""
    if not 0.0 < t < 1.0:
        raise ValueError(f"t must lie strictly between 0 and 1, got {t}")
    panel = project.pattern.panel(name)
    frac = _length_fraction(panel, k, t)
    mid, e1, e2 = _split_edge(panel, k, t)
    verts = list(panel.vertices)
    verts.insert(k + 1, mid)
    edges = list(panel.edges)
    edges[k:k + 1] = [e1, e2]
    notches = tuple((j + (j > k), f) if j != k else ((k, f / frac) if f < frac else (k + 1, (f - frac) / (1 - frac)))
                    for j, f in panel.notches)
    new_panel = replace(panel, vertices=tuple(verts), edges=tuple(edges), notches=notches)
    seams = []
    for s in project.pattern.seams:
        for side in ("a", "b"):
            if getattr(s, f"panel_{side}") == name:
                s = _split_seam_side(s, side, k, frac)
                break
        seams.extend(s if isinstance(s, list) else [s])
    # a seam from a panel to itself: the other side may need the same treatment
    fixed = []
    for s in seams:
        if s.panel_a == name and s.panel_b == name:
            r = _split_seam_side(s, "b", k, frac)
            fixed.extend(r if isinstance(r, list) else [r])
        else:
            fixed.append(s)
    return _set_panel(project, new_panel, tuple(fixed))


def _split_seam_side(s: Seam, side: str, k: int, frac: float):
    """Seam ``s`` after edge ``k`` of its ``side`` panel was split at length fraction ``frac``."""
    other = "b" if side == "a" else "a"
    edge = getattr(s, f"edge_{side}")
    if edge > k:
        return replace(s, **{f"edge_{side}": edge + 1})
    if edge < k:
        return s
    r0, r1 = getattr(s, f"range_{side}")
    if r1 <= frac:
        return replace(s, **{f"range_{side}": (r0 / frac, r1 / frac)})
    if r0 >= frac:
        rest = ((r0 - frac) / (1 - frac), (r1 - frac) / (1 - frac))
        return replace(s, **{f"edge_{side}": k + 1, f"range_{side}": rest})
    # the seam spans the new vertex: two seams; the partner's range divides at the same share
    share = (frac - r0) / (r1 - r0)
    o0, o1 = getattr(s, f"range_{other}")
    if s.reverse:  # the start of this side meets the end of the other
        first_other, second_other = (o1 - share * (o1 - o0), o1), (o0, o1 - share * (o1 - o0))
    else:
        first_other, second_other = (o0, o0 + share * (o1 - o0)), (o0 + share * (o1 - o0), o1)
    first = replace(s, **{f"range_{side}": (r0 / frac, 1.0), f"range_{other}": first_other})
    second = replace(s, **{f"edge_{side}": k + 1, f"range_{side}": (0.0, (r1 - frac) / (1 - frac)),
                          f"range_{other}": second_other})
    return [first, second]


def delete_vertex(project: Project, name: str, i: int) -> Project:
    """Remove vertex ``i``: its two edges become one straight edge; seams on them are dropped.

    Raises:
        ValueError: the panel would have fewer than three vertices.
    """
    panel = project.pattern.panel(name)
    n = len(panel.vertices)
    if n <= 3:
        raise ValueError(f"panel '{name}' has only {n} vertices; a panel needs at least three")
    prev = (i - 1) % n
    verts = [v for j, v in enumerate(panel.vertices) if j != i]
    # old edge j (j != prev, i) keeps its curve; its new index shifts down past vertex i
    new_index = {j: (j - (j > i)) for j in range(n) if j not in (prev, i)}
    merged = prev - (prev > i)
    edges = [None] * (n - 1)
    for j, nj in new_index.items():
        edges[nj] = panel.edges[j]
    edges[merged] = Edge()
    notches = tuple((new_index[j], f) for j, f in panel.notches if j in new_index)
    seams = tuple(_renumber(s, name, new_index) for s in project.pattern.seams)
    new_panel = replace(panel, vertices=tuple(verts), edges=tuple(edges), notches=notches)
    return _set_panel(project, new_panel, tuple(s for s in seams if s is not None))


def _renumber(s: Seam, name: str, new_index: dict[int, int]) -> Seam | None:
    """Seam ``s`` with panel ``name``'s edges renumbered (``None`` when one of its edges went)."""
    for side in ("a", "b"):
        if getattr(s, f"panel_{side}") == name:
            e = getattr(s, f"edge_{side}")
            if e not in new_index:
                return None
            s = replace(s, **{f"edge_{side}": new_index[e]})
    return s


def move_panel(project: Project, name: str, dx: float, dy: float) -> Project:
    """Move a panel on the canvas (its offset only: the garment does not change)."""
    x, y = project.offsets[name]
    return replace(project, offsets={**project.offsets, name: (x + float(dx), y + float(dy))})


def _transformed(panel: Panel, f) -> Panel:
    """The panel with every 2D point (vertices, controls, grain and mirror lines, internal lines, drill holes)
    mapped by ``f``."""
    edges = tuple(replace(e, controls=tuple(_pt(f(c)) for c in e.controls)) for e in panel.edges)
    grain = None if panel.grain_line is None else tuple(_pt(f(p)) for p in panel.grain_line)
    fold = None if panel.mirror_line is None else tuple(_pt(f(p)) for p in panel.mirror_line)
    lines = tuple(tuple(_pt(f(p)) for p in line) for line in panel.internal_lines)
    return replace(panel, vertices=tuple(_pt(f(v)) for v in panel.vertices), edges=edges, grain_line=grain,
                   internal_lines=lines, mirror_line=fold, drill_holes=tuple(_pt(f(q)) for q in panel.drill_holes))


def rotate_panel(project: Project, name: str, degrees: float) -> Project:
    """Turn a panel's outline ``degrees`` counter-clockwise about its centre (its 3D placement turns
    back by the same angle about its normal, so the garment starts the drape where it did)."""
    panel = project.pattern.panel(name)
    c = np.asarray(panel.outline()).mean(axis=0)
    a = np.radians(degrees)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    turned = _transformed(panel, lambda p: c + rot @ (np.asarray(p, float) - c))
    rx, ry, rz = panel.rotation
    return replace_panel(project, replace(turned, rotation=(rx, ry, rz - float(degrees))))


def mirror_panel(project: Project, name: str) -> Project:
    """Mirror a panel left-right about its centre line (the outline is renumbered to stay
    counter-clockwise; seams follow their edges)."""
    panel = project.pattern.panel(name)
    c = centre_x(panel)
    flipped = _transformed(panel, lambda p: (2 * c - p[0], p[1]))
    pattern = replace(project.pattern, panels=tuple(flipped if p.name == name else p for p in project.pattern.panels))
    return project.with_pattern(_ccw_one(pattern, name))


def _ccw_one(pattern: Pattern, name: str) -> Pattern:
    """``pattern.counter_clockwise()`` for one panel only (the others are left as drawn)."""
    fixed = pattern.counter_clockwise()
    panel = fixed.panel(name)
    panels = tuple(panel if p.name == name else p for p in pattern.panels)
    return replace(pattern, panels=panels, seams=fixed.seams)


def add_panel(project: Project, name: str, points: list[Point], offset: Point = (0.0, 0.0),
              controls: dict[int, tuple[Point, ...]] | None = None) -> Project:
    """Add a panel drawn on the canvas: ``points`` (canvas cm) become its vertices relative to ``offset``;
    ``controls`` gives curve controls (canvas cm) of some edges (1: quadratic, 2: cubic).

    Raises:
        ValueError: a name in use, or fewer than three points.
    """
    if name in project.pattern.panel_names:
        raise ValueError(f"a panel called '{name}' exists already")
    if len(points) < 3:
        raise ValueError(f"a panel needs at least three points, got {len(points)}")
    ox, oy = offset
    local = [(float(x) - ox, float(y) - oy) for x, y in points]
    edges = []
    for k in range(len(local)):
        ctrl = (controls or {}).get(k, ())
        kind = {0: "line", 1: "quadratic", 2: "cubic"}[len(ctrl)]
        edges.append(Edge(kind, tuple((float(x) - ox, float(y) - oy) for x, y in ctrl)))
    panel = Panel(name, tuple(local), tuple(edges), translation=(0.0, 100.0, 30.0))
    pattern = replace(project.pattern, panels=(*project.pattern.panels, panel))
    return project.with_pattern(_ccw_one(pattern, name), offsets={**project.offsets, name: _pt(offset)})


def remove_panel(project: Project, name: str) -> Project:
    """Remove a panel and every seam that names it."""
    project.pattern.panel(name)
    pattern = project.pattern
    panels = tuple(p for p in pattern.panels if p.name != name)
    seams = tuple(s for s in pattern.seams if name not in (s.panel_a, s.panel_b))
    offsets = {k: v for k, v in project.offsets.items() if k != name}
    return project.with_pattern(replace(pattern, panels=panels, seams=seams), offsets=offsets,
                                symmetric=project.symmetric - {name}, wrong_side=project.wrong_side - {name})


def rename_panel(project: Project, old: str, new: str) -> Project:
    """Rename a panel (seams, offsets and symmetry follow).

    Raises:
        ValueError: an empty name or one in use.
    """
    new = new.strip()
    if not new:
        raise ValueError("a panel name cannot be empty")
    if new != old and new in project.pattern.panel_names:
        raise ValueError(f"a panel called '{new}' exists already")
    pattern = project.pattern
    panels = tuple(replace(p, name=new) if p.name == old else p for p in pattern.panels)
    seams = tuple(replace(s, panel_a=new if s.panel_a == old else s.panel_a,
                          panel_b=new if s.panel_b == old else s.panel_b) for s in pattern.seams)
    offsets = {(new if k == old else k): v for k, v in project.offsets.items()}
    symmetric = frozenset(new if k == old else k for k in project.symmetric)
    wrong = frozenset(new if k == old else k for k in project.wrong_side)
    return project.with_pattern(replace(pattern, panels=panels, seams=seams), offsets=offsets, symmetric=symmetric,
                                wrong_side=wrong)


def set_panel_properties(project: Project, name: str, grain_line: tuple[Point, Point] | None = None,
                         label: str | None = None, symmetric: bool | None = None,
                         wrong_side: bool | None = None) -> Project:
    """Set a panel's grain line (panel cm), label (cut instructions), symmetric editing or fabric side
    (``wrong_side``: cut with the fabric's wrong side out)."""
    panel = project.pattern.panel(name)
    if grain_line is not None:
        panel = replace(panel, grain_line=(_pt(grain_line[0]), _pt(grain_line[1])))
    if label is not None:
        panel = replace(panel, label=str(label))
    out = replace_panel(project, panel)
    if symmetric is not None:
        out = replace(out, symmetric=(out.symmetric | {name}) if symmetric else (out.symmetric - {name}))
    if wrong_side is not None:
        out = replace(out, wrong_side=(out.wrong_side | {name}) if wrong_side else (out.wrong_side - {name}))
    return out


def sewn_edges(pattern: Pattern) -> set[tuple[str, int]]:
    """``(panel, edge)`` pairs that some seam uses."""
    return {(s.panel_a, s.edge_a) for s in pattern.seams} | {(s.panel_b, s.edge_b) for s in pattern.seams}


def add_seam(project: Project, a: tuple[str, int], b: tuple[str, int], reverse: bool | None = None) -> Project:
    """Sew edge ``a = (panel, edge)`` to edge ``b``.

    ``reverse`` pairs the start of ``a`` with the end of ``b``. By default it is true unless the
    two edges run the same way on the canvas (two counter-clockwise outlines side by side sew
    their facing edges reversed).

    Raises:
        ValueError: an edge sewn to itself, a missing panel or edge, or an edge already sewn.
    """
    pattern = project.pattern
    for pname, k in (a, b):
        n = len(pattern.panel(pname).edges)
        if not 0 <= k < n:
            raise ValueError(f"panel '{pname}' has edges 0..{n - 1}, not {k}")
    if a == b:
        raise ValueError("an edge cannot be sewn to itself")
    used = sewn_edges(pattern) & {a, b}
    if used:
        raise ValueError(f"edge {sorted(used)[0][1]} of '{sorted(used)[0][0]}' is sewn already")
    if reverse is None:
        pa, pb = pattern.panel(a[0]), pattern.panel(b[0])
        oa, ob = np.asarray(project.offsets[a[0]]), np.asarray(project.offsets[b[0]])
        ea, eb = pa.edge_points(a[1]) + oa, pb.edge_points(b[1]) + ob
        da, db = ea[-1] - ea[0], eb[-1] - eb[0]
        reverse = bool(np.dot(da, db) <= 0)
    seam = Seam(a[0], int(a[1]), b[0], int(b[1]), reverse=reverse)
    return project.with_pattern(replace(pattern, seams=(*pattern.seams, seam)))


def remove_seam(project: Project, index: int) -> Project:
    """Remove seam ``index``."""
    seams = list(project.pattern.seams)
    if not 0 <= index < len(seams):
        raise ValueError(f"no seam {index}; the pattern has {len(seams)}")
    del seams[index]
    return project.with_pattern(replace(project.pattern, seams=tuple(seams)))


def flip_seam(project: Project, index: int) -> Project:
    """Pair seam ``index``'s ends the other way round."""
    seams = list(project.pattern.seams)
    if not 0 <= index < len(seams):
        raise ValueError(f"no seam {index}; the pattern has {len(seams)}")
    seams[index] = replace(seams[index], reverse=not seams[index].reverse)
    return project.with_pattern(replace(project.pattern, seams=tuple(seams)))


def changed_panels(old: Pattern, new: Pattern) -> list[str]:
    """Names of the panels of ``new`` that are new or differ from ``old``'s."""
    before = {p.name: p for p in old.panels}
    return [p.name for p in new.panels if before.get(p.name) != p]


SLEEVE_FIELDS = ("sleeve_length", "sleeve_width", "cap_height")


def edit_sleeves(project: Project, sleeve_length: float | None = None, sleeve_width: float | None = None,
                 cap_height: float | None = None) -> tuple[Project, list[str]]:
    """Change the sleeves of a template project; returns the project and the panels that changed.

    The template is re-made with the new design; only the panels that the change alters (the
    sleeves, and the bodice armholes when the width changes) are taken from it, every other panel
    keeps its current (possibly hand-edited) shape.

    Raises:
        ValueError: a project without a template, a template without sleeves, or a value out of range.
    """
    from diffgi.garment import templates

    t = project.template
    if t is None:
        raise ValueError("the sleeve tool needs a project made from a template (File > New from template)")
    values = (sleeve_length, sleeve_width, cap_height)
    changes = {k: float(v) for k, v in zip(SLEEVE_FIELDS, values, strict=True) if v is not None}
    for k, v in changes.items():
        if not 2.0 <= v <= 90.0:
            raise ValueError(f"{k.replace('_', ' ')} {v} cm is out of range (2..90 cm)")
    design = replace(t.design, **changes)
    before, after = templates.make(t.family, t.body, t.design), templates.make(t.family, t.body, design)
    changed = changed_panels(before, after)
    if not any("sleeve" in n for n in after.panel_names):
        raise ValueError(f"a {t.family} has no sleeves")
    made = {p.name: p for p in after.panels}
    panels = tuple(made[p.name] if p.name in changed and p.name in made else p for p in project.pattern.panels)
    pattern = replace(project.pattern, panels=panels)
    return project.with_pattern(pattern, template=Template(t.family, t.body, design)), changed
