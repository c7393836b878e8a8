"""GarmentCode and NeurIPS'21 (Garment-Pattern-Generator) specification JSON import.

Both dialects hold ``pattern.panels`` (2D ``vertices``, ``edges`` between
vertex indices with optional ``curvature``, a 3D ``rotation`` (XYZ Euler,
degrees) and ``translation``), ``pattern.stitches`` (pairs of
``{"panel", "edge"}``, ``edge`` indexing the panel's ``edges`` list) and
``properties.units_in_meter``. With ``curvature_coords: relative`` (the
default), Bezier control points are ``start + x * edge + y * perp(edge)``
(``perp`` = the edge turned a quarter turn counter-clockwise, the edge taken
as the file directs it, ``endpoints[0]`` to ``endpoints[1]``) and a circle's
radius is a fraction of the chord; otherwise they are absolute.

GarmentCode gives a curvature as ``{"type": "quadratic" | "cubic" | "circle",
"params": [...]}`` and lists each outline's edges forward (``[0, 1], [1, 2],
...``). The NeurIPS'21 dataset gives a quadratic's control point as a bare
``[x, y]`` list and lists its outlines clockwise (``[0, 3], [3, 2], ...``);
any order and direction of the edges is read here, as long as they form one
closed loop through every vertex. The outline follows that loop (in the
direction most of its edges run), starting at edge 0, so the outline's edge
``k`` is the file's edge ``k`` whenever the edges are listed along the loop;
an edge listed against the loop keeps its curve. Outlines are then made
counter-clockwise, which renumbers a clockwise one's edge ``k`` to
``n - 1 - k``. A stitch sews its two edges against each other
(``Seam.reverse``, in the loop's direction), as two outlines that run the
same way meet along a seam.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from diffgi.garment.layout import flat_mesh as pattern_flat_mesh
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam
from diffgi.mesh import UVMesh

CURVES = ("quadratic", "cubic", "circle")
FORMATS = ("garmentcode", "neurips21")
LIMIT_CM = 1000.0  # vertices and translations beyond 10 m, control points and radii beyond 20 m: a broken file
UNITS_IN_METER = (1.0, 10000.0)  # metres .. 0.1 mm
_RELATIVE_LIMIT = 1e4  # relative curvature coordinates (fractions of the edge)


def _show(x: object) -> str:
    text = json.dumps(x) if isinstance(x, (dict, list, int, float, bool, type(None))) else repr(x)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(x: object, what: str) -> float:
    """``x`` as a finite float; ``ValueError`` naming ``what`` otherwise."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValueError(f"{what} must be a number, got {_show(x)}")
    try:
        v = float(x)
    except OverflowError:
        raise ValueError(f"{what} is too large ({len(str(x))} digits)") from None
    if not math.isfinite(v):
        raise ValueError(f"{what} must be a finite number, got {v}")
    return v


def _numbers(x: object, n: int, what: str) -> np.ndarray:
    """``x`` as ``(n,)`` finite floats."""
    if not isinstance(x, (list, tuple)) or len(x) != n:
        raise ValueError(f"{what} must be a list of {n} numbers, got {_show(x)}")
    return np.array([_number(v, what) for v in x], dtype=np.float64)


def _within(x_n: np.ndarray, limit: float, what: str) -> np.ndarray:
    if not np.all(np.isfinite(x_n)) or np.abs(x_n).max() > limit:
        raise ValueError(f"{what} {np.round(x_n, 3).tolist()} cm lies beyond +-{limit / 100:g} m")
    return x_n


def _index(x: object, n: int, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise ValueError(f"{what} must be an integer index, got {_show(x)}")
    if not 0 <= x < n:
        raise ValueError(f"{what} is {x}, outside 0..{n - 1}")
    return x


def spec_format(spec: dict) -> str:
    """The dialect of a parsed specification: ``"neurips21"`` or ``"garmentcode"``.

    A document is NeurIPS'21 (Garment-Pattern-Generator) when it has a non-empty top-level
    ``parameters`` or ``parameter_order`` (GarmentCode writes both, empty) or any edge gives its
    ``curvature`` as a bare ``[x, y]`` list; GarmentCode otherwise. Malformed content below the top
    level is not checked here (:func:`load_garmentcode` reports it).

    Raises:
        ValueError: ``spec`` is not a JSON object.
    """
    if not isinstance(spec, dict):
        raise ValueError(f"a specification is a JSON object, got {_show(spec)}")
    if spec.get("parameters") or spec.get("parameter_order"):
        return "neurips21"
    pattern = spec.get("pattern")
    panels = pattern.get("panels") if isinstance(pattern, dict) else None
    for panel in panels.values() if isinstance(panels, dict) else ():
        edges = panel.get("edges") if isinstance(panel, dict) else None
        if isinstance(edges, list) and any(isinstance(e, dict) and isinstance(e.get("curvature"), list)
                                           for e in edges):
            return "neurips21"
    return "garmentcode"


def load_spec(path: str | os.PathLike[str]) -> dict:
    """Read and check the top-level structure of a GarmentCode or NeurIPS'21 specification.

    Raises:
        FileNotFoundError: no such file.
        ValueError: unreadable, not JSON, or not a specification (no ``pattern.panels`` object).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such GarmentCode specification")
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    except RecursionError:
        raise ValueError(f"{path}: not a specification (JSON nested too deeply)") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc})") from exc
    pattern = spec.get("pattern") if isinstance(spec, dict) else None
    if not isinstance(pattern, dict) or "panels" not in pattern:
        raise ValueError(f"{path}: not a GarmentCode specification (no pattern.panels)")
    panels = pattern["panels"]
    if not isinstance(panels, dict):
        raise ValueError(f"{path}: pattern.panels must be an object of named panels, got {_show(panels)}")
    if not panels:
        raise ValueError(f"{path}: the specification has no panels")
    return spec


def _properties(spec: dict) -> tuple[float, bool, bool]:
    """``(cm per file unit, relative curvature?, centre panels?)`` from ``spec["properties"]``."""
    props = spec.get("properties", {})
    if props is None:
        props = {}
    if not isinstance(props, dict):
        raise ValueError(f"properties must be an object, got {_show(props)}")
    units = _number(props.get("units_in_meter", 100), "properties.units_in_meter")
    lo, hi = UNITS_IN_METER
    if not lo <= units <= hi:
        raise ValueError(f"properties.units_in_meter is {units:g}; expected {lo:g} (metres) to {hi:g} (0.1 mm), "
                         "100 for centimetres")
    coords = props.get("curvature_coords", "relative")
    if coords not in ("relative", "absolute"):
        raise ValueError(f"properties.curvature_coords is {_show(coords)}; expected \"relative\" or \"absolute\"")
    centre = props.get("normalize_panel_translation", False)
    if not isinstance(centre, bool):
        raise ValueError(f"properties.normalize_panel_translation must be true or false, got {_show(centre)}")
    return 100.0 / units, coords == "relative", centre


def _controls(params: object, need: int, kind: str) -> list[np.ndarray]:
    if not isinstance(params, list) or len(params) != need:
        raise ValueError(f"a {kind} edge needs {need} control point(s), got {_show(params)}")
    return [_numbers(c, 2, f"{kind} control point") for c in params]


def _edge(curv: object, a: np.ndarray, b: np.ndarray, relative: bool, to_cm: float) -> Edge:
    """The edge from ``a`` to ``b`` (cm, as the file directs it) with GarmentCode or NeurIPS'21 ``curvature``.

    Raises:
        ValueError: a curvature of the wrong form or type, or controls that do not fit it.
    """
    if curv is None:
        return Edge()
    if isinstance(curv, list):  # NeurIPS'21: the control point of a quadratic
        kind, ctrl = "quadratic", _controls([curv], 1, "quadratic")
    elif isinstance(curv, dict):
        kind, params = curv.get("type"), curv.get("params")
        if kind == "circle":
            if not isinstance(params, list) or len(params) != 3:
                raise ValueError(f"a circle edge needs [radius, large_arc, right], got {_show(params)}")
            chord = float(np.linalg.norm(b - a))
            if chord == 0:
                raise ValueError("a circle edge has coincident ends")
            radius = _number(params[0], "a circle's radius") * (chord if relative else to_cm)
            if not 0 < radius <= 2 * LIMIT_CM:
                raise ValueError(f"a circle's radius is {radius:g} cm; expected more than 0 and at most 20 m")
            flags = []
            for name, f in zip(("large_arc", "right"), params[1:], strict=True):
                if not isinstance(f, (bool, int)) or f not in (0, 1):
                    raise ValueError(f"a circle's {name} flag must be true or false, got {_show(f)}")
                flags.append(bool(f))
            return Edge("arc", arc=(radius, flags[0], flags[1]))
        if kind not in ("quadratic", "cubic"):
            raise ValueError(f"unknown curvature type {_show(kind)}; expected one of {', '.join(CURVES)}")
        ctrl = _controls(params, 1 if kind == "quadratic" else 2, kind)
    else:
        raise ValueError(f"a curvature must be an object or an [x, y] list, got {_show(curv)}")
    if relative:
        if max(np.abs(c).max() for c in ctrl) > _RELATIVE_LIMIT:
            raise ValueError(f"relative {kind} control {_show([c.tolist() for c in ctrl])} is absurdly far out")
        e = b - a
        perp = np.array([-e[1], e[0]])
        ctrl = [a + x * e + y * perp for x, y in ctrl]
    else:
        ctrl = [c * to_cm for c in ctrl]
    for c in ctrl:
        _within(c, 2 * LIMIT_CM, f"the {kind} control point")
    return Edge(kind, tuple((float(c[0]), float(c[1])) for c in ctrl))


def _reversed(e: Edge) -> Edge:
    """The same curve run the other way (controls are absolute points: their order flips, not their place)."""
    arc = None if e.arc is None else (e.arc[0], e.arc[1], not e.arc[2])
    return Edge(e.kind, tuple(reversed(e.controls)), arc)


def _loop(ends: list[tuple[int, int]], n: int) -> list[tuple[int, bool]]:
    """The edges ``(file edge, runs as the file directs it?)`` of the closed outline through all ``n`` vertices.

    Starts with edge 0; runs the way most edges are directed (edge 0's way on a tie).

    Raises:
        ValueError: the edges do not form exactly one closed loop through every vertex (names an edge).
    """
    if len(ends) != n:
        raise ValueError(f"{len(ends)} edges for {n} vertices; the edges must form one closed loop through every "
                         "vertex")
    at: list[list[int]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(ends):
        at[i].append(k)
        at[j].append(k)
    for v, ks in enumerate(at):
        if len(ks) != 2:
            joined = f"edges {', '.join(map(str, ks))} meet" if ks else "no edge ends"
            raise ValueError(f"{joined} at vertex {v}; the edges must form one closed loop (two edges at each vertex)")
    order, v, prev = [(0, True)], ends[0][1], 0
    while True:
        k = at[v][1] if at[v][0] == prev else at[v][0]
        if k == 0:
            break
        fwd = ends[k][0] == v
        order.append((k, fwd))
        v, prev = ends[k][1] if fwd else ends[k][0], k
    if len(order) != n:
        left = sorted(set(range(n)) - {k for k, _ in order})
        raise ValueError(f"edges {', '.join(str(k) for k, _ in order)} close a loop without edge(s) "
                         f"{', '.join(map(str, left))}; the edges must form one closed loop")
    if 2 * sum(not f for _, f in order) > n:  # most run the other way: follow them
        order = [(0, False)] + [(k, not f) for k, f in reversed(order[1:])]
    return order


def _panel(name: str, d: object, to_cm: float, relative: bool, centre: bool) -> tuple[Panel, list[int]]:
    """The panel and, for each of the file's edges, its index in the panel's outline."""
    if not isinstance(d, dict):
        raise ValueError(f"a panel must be an object, got {_show(d)}")
    raw = d.get("vertices")
    if not isinstance(raw, list) or len(raw) < 3:
        got = f"{len(raw)}" if isinstance(raw, list) else _show(raw)
        raise ValueError(f"a panel needs at least three 2D vertices, got {got}")
    verts = np.stack([_numbers(v, 2, f"vertex {i}") for i, v in enumerate(raw)]) * to_cm
    n = len(verts)
    for i, v in enumerate(verts):
        _within(v, LIMIT_CM, f"vertex {i}")
    raw_edges = d.get("edges")
    if not isinstance(raw_edges, list):
        raise ValueError(f"edges must be a list, got {_show(raw_edges)}")
    ends, geometry = [], []
    for k, ed in enumerate(raw_edges):
        try:
            if not isinstance(ed, dict):
                raise ValueError(f"must be an object, got {_show(ed)}")
            pair = ed.get("endpoints")
            if not isinstance(pair, list) or len(pair) != 2:
                raise ValueError(f"endpoints must be two vertex indices, got {_show(pair)}")
            i, j = (_index(x, n, "an endpoint") for x in pair)
            if i == j:
                raise ValueError(f"starts and ends at vertex {i}")
            ends.append((i, j))
            geometry.append(_edge(ed.get("curvature"), verts[i], verts[j], relative, to_cm))
        except ValueError as exc:
            raise ValueError(f"edge {k}: {exc}") from exc
    order = _loop(ends, n)
    starts = [ends[k][0] if fwd else ends[k][1] for k, fwd in order]
    edges = tuple(geometry[k] if fwd else _reversed(geometry[k]) for k, fwd in order)
    placement = {}
    for key, default in (("translation", [0, 0, 0]), ("rotation", [0, 0, 0])):
        placement[key] = _numbers(d.get(key, default), 3, key)
    translation = _within(placement["translation"] * to_cm, LIMIT_CM, "the translation")
    if np.abs(placement["rotation"]).max() > 3600:
        raise ValueError(f"the rotation {np.round(placement['rotation'], 3).tolist()} lies beyond +-3600 degrees")
    outline = verts[starts]
    if centre:  # as Garment-Pattern-Generator reads it: origin at the vertex mean, shifted in x and y only
        offset = verts.mean(axis=0)
        outline, edges = outline - offset, tuple(_shifted(e, -offset) for e in edges)
        translation = translation + np.array([offset[0], offset[1], 0.0])
    slot = [0] * n
    for p, (k, _) in enumerate(order):
        slot[k] = p
    panel = Panel(
        name=name,
        vertices=tuple((float(x), float(y)) for x, y in outline),
        edges=edges,
        translation=(float(translation[0]), float(translation[1]), float(translation[2])),
        rotation=(float(placement["rotation"][0]), float(placement["rotation"][1]), float(placement["rotation"][2])),
    )
    return panel, slot


def _shifted(e: Edge, by: np.ndarray) -> Edge:
    return Edge(e.kind, tuple((x + float(by[0]), y + float(by[1])) for x, y in e.controls), e.arc)


def _order(pattern: dict) -> list[str]:
    """Panel names in ``panel_order`` (when given), then any it leaves out, in file order."""
    panels = pattern["panels"]
    listed = pattern.get("panel_order")
    if listed is None or listed == []:
        return list(panels)
    if not isinstance(listed, list):
        raise ValueError(f"panel_order must be a list of panel names, got {_show(listed)}")
    for k, name in enumerate(listed):
        if not isinstance(name, str):
            raise ValueError(f"panel_order entry {k} must be a panel name, got {_show(name)}")
        if name not in panels:
            raise ValueError(f"panel_order entry {k} names panel '{name}', which is not defined")
        if name in listed[:k]:
            raise ValueError(f"panel_order lists panel '{name}' twice")
    return listed + [name for name in panels if name not in listed]


def _seam(st: object, slots: dict[str, list[int]]) -> Seam:
    """A stitch ``[{panel, edge}, {panel, edge}]`` (or ``{"from": .., "to": ..}``) as a seam of outline edges."""
    if isinstance(st, dict) and "from" in st and "to" in st:  # early Garment-Pattern-Generator templates
        st = [st["from"], st["to"]]
    if not isinstance(st, list) or len(st) < 2:
        raise ValueError(f"must be a pair of {{panel, edge}} objects, got {_show(st)}")
    sides = []
    for side in st[:2]:
        if not isinstance(side, dict):
            raise ValueError(f"a side must be a {{panel, edge}} object, got {_show(side)}")
        name = side.get("panel")
        if not isinstance(name, str) or name not in slots:
            raise ValueError(f"names a missing panel {_show(name)}")
        sides.append((name, slots[name][_index(side.get("edge"), len(slots[name]), f"the edge of panel '{name}'")]))
    (a, ka), (b, kb) = sides
    return Seam(a, ka, b, kb, reverse=True)


def load_garmentcode(path: str | os.PathLike[str]) -> Pattern:
    """Import a GarmentCode or NeurIPS'21 specification as a :class:`~diffgi.garment.pattern.Pattern`.

    Vertices, controls and translations come out in cm (``properties.units_in_meter`` converts them),
    rotations in degrees, outlines counter-clockwise; panels in ``panel_order``; one seam per stitch.

    Raises:
        FileNotFoundError: no such file.
        ValueError: unreadable or not a specification, or a malformed element; the message names the
            file and the panel, edge or stitch.
    """
    path = Path(path)
    spec = load_spec(path)
    try:
        return _pattern(path, spec)
    except ValueError:
        raise
    except (KeyError, IndexError, TypeError, AttributeError, OverflowError, ZeroDivisionError,
            RecursionError) as exc:  # a check missed above: still the file's fault, still named
        raise ValueError(f"{path}: malformed specification ({type(exc).__name__}: {exc})") from exc


def _pattern(path: Path, spec: dict) -> Pattern:
    try:
        to_cm, relative, centre = _properties(spec)
        order = _order(spec["pattern"])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    panels, slots = [], {}
    for name in order:
        try:
            panel, slots[name] = _panel(name, spec["pattern"]["panels"][name], to_cm, relative, centre)
        except ValueError as exc:
            raise ValueError(f"{path}: panel '{name}': {exc}") from exc
        panels.append(panel)
    stitches = spec["pattern"].get("stitches", [])
    if stitches is None:
        stitches = []
    if not isinstance(stitches, list):
        raise ValueError(f"{path}: pattern.stitches must be a list, got {_show(stitches)}")
    seams = []
    for k, st in enumerate(stitches):
        try:
            seams.append(_seam(st, slots))
        except ValueError as exc:
            raise ValueError(f"{path}: stitch {k}: {exc}") from exc
    pattern = Pattern(path.name.removesuffix(".json").removesuffix("_specification"), tuple(panels), tuple(seams))
    try:
        pattern.validate(seam_tolerance_cm=2.0)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return pattern.counter_clockwise()


def flat_mesh(path: str | os.PathLike[str], max_area: float = 4.0) -> UVMesh:
    """A mesh of a specification's panels placed flat at their 3D placement (UVs in cm, metres)."""
    return pattern_flat_mesh(load_garmentcode(path), max_area)
