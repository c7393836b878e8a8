"""The native pattern file: JSON with a format tag and a schema version.

    {"format": "diffgi-pattern", "version": 1, "name": ..., "labels": [...],
     "panels": [{"name", "vertices", "edges": [{"kind", "controls", "arc"}],
                 "translation", "rotation", "grain_line", "notches",
                 "internal_lines", "label", and for CAD pieces "drill_holes", "mirror_line",
                 "quantity", "mirror_of", "annotation", and for panels bent around the body
                 "wrap": {"radius", "through", "angle", "cone"}}],
     "seams": [{"panel_a", "edge_a", "panel_b", "edge_b", "reverse", "range_a", "range_b"}]}

Lengths are centimetres, angles degrees. ``load_pattern(save_pattern(p)) == p``. The reader checks every entry's
type and range (see :func:`pattern_from_dict`): a malformed or absurd file is refused with a ``ValueError`` naming the
file, the panel or seam and the field, before anything is sampled.
"""

from __future__ import annotations

import json
import math
import os

from diffgi.atomic import write_text_atomic
from diffgi.garment.curves import KINDS
from diffgi.garment.pattern import SAMPLE_STEP_CM, Edge, Panel, Pattern, Seam, Wrap

FORMAT = "diffgi-pattern"
VERSION = 1
LIMIT_CM = 10_000.0  # |coordinate| of vertices, control points, marks and translations: beyond 100 m, a broken file
RADIUS_LIMIT_CM = 2 * LIMIT_CM
ROTATION_LIMIT_DEG = 3600.0
MIN_WRAP_RADIUS_CM = 1.0
MAX_QUANTITY = 1000
MAX_PANELS, MAX_SEAMS, MAX_EDGES = 1000, 5000, 50_000
MAX_SAMPLES = 2_000_000  # outline points at SAMPLE_STEP_CM, all panels and sewn edges together (about 10 km)


def pattern_to_dict(pattern: Pattern) -> dict:
    """A JSON-ready dict of the pattern."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": pattern.name,
        "labels": list(pattern.labels),
        "panels": [
            {
                "name": p.name,
                "vertices": [list(v) for v in p.vertices],
                "edges": [{"kind": e.kind, "controls": [list(c) for c in e.controls],
                           "arc": None if e.arc is None else list(e.arc)} for e in p.edges],
                "translation": list(p.translation),
                "rotation": list(p.rotation),
                "grain_line": None if p.grain_line is None else [list(x) for x in p.grain_line],
                "notches": [list(n) for n in p.notches],
                "internal_lines": [[list(q) for q in line] for line in p.internal_lines],
                "label": p.label,
                **_cad_marks(p),
            }
            for p in pattern.panels
        ],
        "seams": [
            {"panel_a": s.panel_a, "edge_a": s.edge_a, "panel_b": s.panel_b, "edge_b": s.edge_b,
             "reverse": s.reverse, "range_a": list(s.range_a), "range_b": list(s.range_b)}
            for s in pattern.seams
        ],
    }


def _cad_marks(p: Panel) -> dict:
    """The entries that only imported CAD pieces carry (left out when they hold their defaults)."""
    out: dict = {}
    if p.drill_holes:
        out["drill_holes"] = [list(q) for q in p.drill_holes]
    if p.mirror_line is not None:
        out["mirror_line"] = [list(x) for x in p.mirror_line]
    if p.quantity != 1:
        out["quantity"] = p.quantity
    if p.mirror_of:
        out["mirror_of"] = p.mirror_of
    if p.annotation:
        out["annotation"] = list(p.annotation)
    if p.wrap is not None:
        out["wrap"] = {"radius": p.wrap.radius, "through": list(p.wrap.through), "angle": p.wrap.angle}
        if p.wrap.cone > 0:
            out["wrap"]["cone"] = p.wrap.cone
    return out


def show(x: object) -> str:
    """A short printable form (at most 60 characters) of a JSON value, for messages."""
    try:
        text = json.dumps(x) if isinstance(x, (dict, list, str, int, float, bool, type(None))) else repr(x)
    except (ValueError, RecursionError):  # a huge integer, or nesting too deep to print
        text = f"<a {type(x).__name__}>"
    return text if len(text) <= 60 else text[:57] + "..."


def finite(x: object, what: str, limit: float = LIMIT_CM) -> float:
    """``x`` as a float, checked to be a JSON number (not a bool), finite, with ``|x| <= limit``.

    Raises:
        ValueError: naming ``what``, for anything else.
    """
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValueError(f"{what} must be a number, got {show(x)}")
    if isinstance(x, int) and abs(x) > limit:  # before float(), which overflows on huge integers
        raise ValueError(f"{what} is {show(x)}, beyond ±{limit:g}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{what} is {v!r}; expected a finite number")
    if abs(v) > limit:
        raise ValueError(f"{what} is {v:g}, beyond ±{limit:g}")
    return v


def _list(x: object, what: str, n: int | None = None) -> list:
    """``x`` checked to be a JSON list (of exactly ``n`` entries when ``n`` is given)."""
    if not isinstance(x, list) or (n is not None and len(x) != n):
        raise ValueError(f"{what} must be a list{'' if n is None else f' of {n} numbers'}, got {show(x)}")
    return x


def _pt(x: object, what: str) -> tuple[float, float]:
    """A point ``[x, y]`` (cm) within ``±LIMIT_CM``."""
    p = _list(x, what, 2)
    return (finite(p[0], f"{what} x"), finite(p[1], f"{what} y"))


def _points(x: object, what: str) -> tuple[tuple[float, float], ...]:
    return tuple(_pt(p, f"{what} {i}") for i, p in enumerate(_list(x, what)))


def _line(x: object, what: str) -> tuple[tuple[float, float], tuple[float, float]] | None:
    if x is None:
        return None
    a, b = _list(x, what, 2)
    return (_pt(a, f"{what} start"), _pt(b, f"{what} end"))


def _text(x: object, what: str) -> str:
    if not isinstance(x, str):
        raise ValueError(f"{what} must be a string, got {show(x)}")
    return x


def _flag(x: object, what: str) -> bool:
    """A bool (``0`` and ``1`` accepted)."""
    if isinstance(x, bool) or (isinstance(x, int) and x in (0, 1)):
        return bool(x)
    raise ValueError(f"{what} must be true or false, got {show(x)}")


def _int(x: object, what: str, lo: int, hi: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or not lo <= x <= hi:
        raise ValueError(f"{what} must be a whole number in {lo}..{hi}, got {show(x)}")
    return x


def _samples(e: Edge, a: tuple[float, float], b: tuple[float, float]) -> float:
    """About how many points sampling ``e`` from ``a`` to ``b`` every ``SAMPLE_STEP_CM`` makes
    (as :func:`diffgi.garment.curves.sample` sizes itself)."""
    pts = [a, *e.controls, b]
    polygon = sum(math.dist(p, q) for p, q in zip(pts[:-1], pts[1:], strict=True))
    if e.kind in ("quadratic", "cubic", "spline"):
        return polygon / SAMPLE_STEP_CM + len(pts)
    if e.kind == "arc" and e.arc is not None:
        chord = math.dist(a, b)
        span = math.pi * max(e.arc[0], chord / 2) if e.arc[1] else 1.6 * chord
        return span / SAMPLE_STEP_CM + 5
    return len(pts)


def _edge(e: object, what: str) -> Edge:
    if not isinstance(e, dict):
        raise ValueError(f"{what} must be an object, got {show(e)}")
    kind = _text(e.get("kind", "line"), f"{what} kind")
    if kind not in KINDS:
        raise ValueError(f"{what}: unknown edge kind {show(kind)}; expected one of {', '.join(KINDS)}")
    controls = _points(e.get("controls", []), f"{what} control point")
    arc = e.get("arc")
    if arc is not None:
        r, large, right = _list(arc, f"{what} arc [radius, large_arc, right]", 3)
        r = finite(r, f"{what} arc radius", RADIUS_LIMIT_CM)
        if r < 0:
            raise ValueError(f"{what} arc radius is {r:g}; expected a radius >= 0 cm")
        arc = (r, _flag(large, f"{what} arc large_arc"), _flag(right, f"{what} arc right"))
    return Edge(kind, controls, arc)


def _panel(d: dict) -> Panel:
    """One panel of the JSON (``ValueError`` naming the field otherwise)."""
    for key in ("name", "vertices", "edges"):
        if key not in d:
            raise ValueError(f"no {key!r} entry")
    vertices = _points(d["vertices"], "vertex")
    raw_edges = _list(d["edges"], "edges")
    if len(raw_edges) != len(vertices):
        raise ValueError(f"{len(raw_edges)} edges for {len(vertices)} vertices (one edge per vertex)")
    edges = tuple(_edge(e, f"edge {k}") for k, e in enumerate(raw_edges))
    notches = []
    for i, n in enumerate(_list(d.get("notches", []), "notches")):
        k, t = _list(n, f"notch {i} [edge, fraction]", 2)
        if not edges:
            raise ValueError(f"notch {i}: the panel has no edges")
        k, t = _int(k, f"notch {i} edge", 0, len(edges) - 1), finite(t, f"notch {i} fraction", 1.0)
        if t < 0:
            raise ValueError(f"notch {i} fraction is {t:g}; expected a fraction in [0, 1]")
        notches.append((k, t))
    lines = _list(d.get("internal_lines", []), "internal_lines")
    return Panel(
        name=_text(d["name"], "name"),
        vertices=vertices,
        edges=edges,
        translation=tuple(finite(x, "translation", LIMIT_CM)  # type: ignore[arg-type]
                          for x in _list(d.get("translation", [0, 0, 0]), "translation", 3)),
        rotation=tuple(finite(x, "rotation (degrees)", ROTATION_LIMIT_DEG)  # type: ignore[arg-type]
                       for x in _list(d.get("rotation", [0, 0, 0]), "rotation", 3)),
        grain_line=_line(d.get("grain_line"), "grain_line"),
        notches=tuple(notches),
        internal_lines=tuple(_points(q, f"internal line {i} point") for i, q in enumerate(lines)),
        label=_text(d.get("label", ""), "label"),
        drill_holes=_points(d.get("drill_holes", []), "drill hole"),
        mirror_line=_line(d.get("mirror_line"), "mirror_line"),
        quantity=_int(d.get("quantity", 1), "quantity", 1, MAX_QUANTITY),
        mirror_of=_text(d.get("mirror_of", ""), "mirror_of"),
        annotation=tuple(_text(x, f"annotation {i}") for i, x in enumerate(_list(d.get("annotation", []),
                                                                                   "annotation"))),
        wrap=_wrap(d.get("wrap")),
    )


def _wrap(d: object) -> Wrap | None:
    """The panel's wrap entry (``None``: flat)."""
    if d is None:
        return None
    if not isinstance(d, dict):
        raise ValueError(f"wrap must be an object {{radius, through, angle}} or null, got {show(d)}")
    radius = finite(d.get("radius"), "wrap radius", RADIUS_LIMIT_CM)
    if abs(radius) < MIN_WRAP_RADIUS_CM:
        raise ValueError(f"wrap radius is {radius:g} cm; a body part is at least {MIN_WRAP_RADIUS_CM:g} cm round "
                         f"(negative: the panel bends towards its front)")
    x, y = (finite(v, "wrap point", LIMIT_CM) for v in _list(d.get("through", [0, 0]), "wrap through", 2))
    cone = finite(d.get("cone", 0.0), "wrap cone", 1.0)
    if not 0.0 <= cone <= 1.0:
        raise ValueError(f"wrap cone is {cone:g}; it is the sine of the cone's half angle, 0 (a cylinder) to 1 (flat)")
    return Wrap(radius, (x, y), finite(d.get("angle", 90.0), "wrap angle (degrees)", ROTATION_LIMIT_DEG), cone)


def _seam(d: object) -> Seam:
    if not isinstance(d, dict):
        raise ValueError(f"must be an object, got {show(d)}")
    for key in ("panel_a", "edge_a", "panel_b", "edge_b"):
        if key not in d:
            raise ValueError(f"no {key!r} entry")
    ranges = []
    for key in ("range_a", "range_b"):
        lo, hi = (finite(t, key, 1.0) for t in _list(d.get(key, [0, 1]), key, 2))
        if not 0 <= lo < hi <= 1:
            raise ValueError(f"{key} must be [start, end] with 0 <= start < end <= 1, got {show(d.get(key))}")
        ranges.append((lo, hi))
    return Seam(_text(d["panel_a"], "panel_a"), _int(d["edge_a"], "edge_a", 0, MAX_EDGES),
                _text(d["panel_b"], "panel_b"), _int(d["edge_b"], "edge_b", 0, MAX_EDGES),
                _flag(d.get("reverse", True), "reverse"), ranges[0], ranges[1])


def _budget(panels: list[Panel], seams: list[Seam], source: str) -> None:
    """Refuse a pattern whose curves would take more than ``MAX_SAMPLES`` points to sample and check: sampling
    sizes itself by length, so this bounds the memory and time that drawing, validating and draping take."""
    counts = [[_samples(e, p.vertices[k], p.vertices[(k + 1) % len(p.vertices)]) for k, e in enumerate(p.edges)]
              for p in panels]
    per_edge: dict[str, list[float]] = {}
    for p, c in zip(panels, counts, strict=True):
        per_edge.setdefault(p.name, c)  # a seam names the first panel of a name, as Pattern.panel finds it
    total = sum(sum(c) for c in counts)
    for s in seams:  # validation measures each sewn edge at a fifth of the outline step
        for name, k in ((s.panel_a, s.edge_a), (s.panel_b, s.edge_b)):
            total += 5 * per_edge[name][k] if k < len(per_edge.get(name, ())) else 0
    if total > MAX_SAMPLES:
        worst = panels[max(range(len(panels)), key=lambda i: sum(counts[i]))].name if panels else "-"
        raise ValueError(f"{source}: the outlines are too long to sample (about {total:.3g} points, at most "
                         f"{MAX_SAMPLES:g}; the longest is panel {worst!r}); are the lengths in centimetres?")


def pattern_from_dict(d: dict, source: str = "pattern", validate: bool = True) -> Pattern:
    """Inverse of :func:`pattern_to_dict`, validated unless ``validate`` is false (a design being
    drawn may hold a panel that is not yet cuttable; structure is always checked).

    Structure: every entry has its schema's type; every number is finite, coordinates, control points and
    translations lie within ``±LIMIT_CM`` cm, arc radii within ``RADIUS_LIMIT_CM``, rotations within
    ``±ROTATION_LIMIT_DEG`` degrees; seam ranges are ``0 <= start < end <= 1``; notches sit on an edge; the
    counts (panels, edges, seams, sample points) stay under the ``MAX_*`` limits.

    Raises:
        ValueError: wrong format or version, or a malformed element (named, with the ``source``).
    """
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{source}: not a DiffGI pattern file (no \"format\": \"{FORMAT}\")")
    version = d.get("version", VERSION)
    if isinstance(version, int) and not isinstance(version, bool) and version > VERSION:
        raise ValueError(f"{source}: pattern format version {show(version)} is newer than this diffgi reads")
    try:
        _int(version, "version", 0, VERSION)
        name = _text(d.get("name", "pattern"), "name")
        labels = tuple(_text(x, f"label {i}") for i, x in enumerate(_list(d.get("labels", []), "labels")))
        raw_panels, raw_seams = _list(d.get("panels", []), "panels"), _list(d.get("seams", []), "seams")
        if len(raw_panels) > MAX_PANELS or len(raw_seams) > MAX_SEAMS:
            raise ValueError(f"{len(raw_panels)} panels and {len(raw_seams)} seams; at most {MAX_PANELS} panels "
                             f"and {MAX_SEAMS} seams are read")
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc
    panels, n_edges = [], 0
    for k, pd in enumerate(raw_panels):
        who = repr(pd["name"][:60]) if isinstance(pd, dict) and isinstance(pd.get("name"), str) else str(k)
        try:
            if not isinstance(pd, dict):
                raise ValueError(f"must be an object, got {show(pd)}")
            panels.append(_panel(pd))
        except ValueError as exc:
            raise ValueError(f"{source}: panel {who}: malformed: {exc}") from exc
        n_edges += len(panels[-1].edges)
        if n_edges > MAX_EDGES:
            raise ValueError(f"{source}: more than {MAX_EDGES} edges in all; not a garment pattern")
    seams = []
    for k, sd in enumerate(raw_seams):
        try:
            seams.append(_seam(sd))
        except ValueError as exc:
            raise ValueError(f"{source}: seam {k}: malformed: {exc}") from exc
    _budget(panels, seams, source)
    pattern = Pattern(name, tuple(panels), tuple(seams), labels)
    if not validate:
        return pattern
    from shapely.errors import ShapelyError

    try:
        pattern.validate()
    except (ValueError, ShapelyError) as exc:
        raise ValueError(f"{source}: {exc}") from exc
    return pattern


def save_pattern(path: str | os.PathLike[str], pattern: Pattern) -> None:
    """Write the native JSON atomically."""
    write_text_atomic(path, json.dumps(pattern_to_dict(pattern), indent=1) + "\n")


def load_pattern(path: str | os.PathLike[str]) -> Pattern:
    """Read a native pattern file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: malformed JSON (or a file over 64 MiB, or nested too deeply) or a malformed pattern (the
            message names the file and element).
        OSError: the file cannot be read.
    """
    from diffgi.atomic import read_json

    return pattern_from_dict(read_json(path, "pattern file"), str(path))
