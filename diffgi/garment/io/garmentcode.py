"""GarmentCode specification JSON import.

A specification holds ``pattern.panels`` (2D ``vertices``, ``edges`` between
vertex indices with optional ``curvature``, a 3D ``rotation`` (XYZ Euler,
degrees) and ``translation``), ``pattern.stitches`` and
``properties.units_in_meter``. With ``curvature_coords: relative`` (the
default), Bezier control points are ``start + x * edge + y * perp(edge)``
(``perp`` = the edge turned a quarter turn counter-clockwise) and a circle's
radius is a fraction of the chord; otherwise they are absolute.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from diffgi.garment.layout import flat_mesh as pattern_flat_mesh
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam
from diffgi.mesh import UVMesh

CURVES = ("quadratic", "cubic", "circle")


def load_spec(path: str | os.PathLike[str]) -> dict:
    """Read and check the top-level structure of a specification.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not JSON, or not a GarmentCode specification.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such GarmentCode specification")
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
        panels = spec["pattern"]["panels"]
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a GarmentCode specification (no pattern.panels)") from exc
    if not isinstance(panels, dict) or not panels:
        raise ValueError(f"{path}: the specification has no panels")
    return spec


def _edge(curv: dict | None, a: np.ndarray, b: np.ndarray, relative: bool, to_cm: float) -> Edge:
    if curv is None:
        return Edge()
    kind, params = curv.get("type"), curv.get("params")
    e = b - a
    perp = np.array([-e[1], e[0]])
    if kind in ("quadratic", "cubic"):
        need = 1 if kind == "quadratic" else 2
        if not isinstance(params, list) or len(params) != need:
            raise ValueError(f"a {kind} edge needs {need} control point(s), got {params!r}")
        if relative:
            ctrl = [a + float(x) * e + float(y) * perp for x, y in params]
        else:
            ctrl = [np.asarray(c, dtype=np.float64) * to_cm for c in params]
        return Edge(kind, tuple((float(c[0]), float(c[1])) for c in ctrl))
    if kind == "circle":
        if not isinstance(params, list) or len(params) != 3:
            raise ValueError(f"a circle edge needs [radius, large_arc, right], got {params!r}")
        radius = float(params[0]) * (float(np.linalg.norm(e)) if relative else to_cm)
        return Edge("arc", arc=(radius, bool(params[1]), bool(params[2])))
    raise ValueError(f"unknown curvature type {kind!r}; expected one of {', '.join(CURVES)}")


def load_garmentcode(path: str | os.PathLike[str]) -> Pattern:
    """Import a specification as a :class:`~diffgi.garment.pattern.Pattern` (cm, outlines counter-clockwise).

    Raises:
        FileNotFoundError, ValueError: an unreadable file or a malformed element (named).
    """
    path = Path(path)
    spec = load_spec(path)
    props = spec.get("properties", {})
    to_cm = 100.0 / float(props.get("units_in_meter", 100))
    relative = props.get("curvature_coords", "relative") == "relative"
    pat = spec["pattern"]
    order = pat.get("panel_order") or list(pat["panels"])
    panels = []
    for name in order:
        d = pat["panels"].get(name)
        try:
            if d is None:
                raise ValueError("listed in panel_order but not defined")
            verts = np.asarray(d["vertices"], dtype=np.float64) * to_cm
            if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
                raise ValueError("a panel needs at least three 2D vertices")
            n = len(verts)
            edges: list[Edge | None] = [None] * n
            for k, ed in enumerate(d["edges"]):
                i, j = (int(x) for x in ed["endpoints"])
                if j != (i + 1) % n:
                    raise ValueError(f"edge {k} joins vertices {i} and {j}, which do not follow each other")
                try:
                    edges[i] = _edge(ed.get("curvature"), verts[i], verts[j], relative, to_cm)
                except ValueError as exc:
                    raise ValueError(f"edge {k}: {exc}") from exc
            if any(e is None for e in edges):
                raise ValueError("the edges do not close the outline")
            panels.append(Panel(
                name=name,
                vertices=tuple((float(x), float(y)) for x, y in verts),
                edges=tuple(edges),  # type: ignore[arg-type]
                translation=tuple(float(x) * to_cm for x in d.get("translation", (0, 0, 0))),  # type: ignore[arg-type]
                rotation=tuple(float(x) for x in d.get("rotation", (0, 0, 0))),  # type: ignore[arg-type]
            ))
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: panel '{name}': {exc}") from exc
    # edge index k of GarmentCode is the k-th listed edge; map it to our start-vertex numbering
    starts = {name: [int(ed["endpoints"][0]) for ed in pat["panels"][name]["edges"]] for name in order}
    seams = []
    for k, st in enumerate(pat.get("stitches", [])):
        try:
            (a, b) = st[:2]
            seams.append(Seam(a["panel"], starts[a["panel"]][int(a["edge"])],
                              b["panel"], starts[b["panel"]][int(b["edge"])], reverse=True))
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: stitch {k}: names a missing panel or edge ({exc!r})") from exc
    pattern = Pattern(path.name.removesuffix(".json").removesuffix("_specification"), tuple(panels), tuple(seams))
    try:
        pattern.validate(seam_tolerance_cm=2.0)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return pattern.counter_clockwise()


def flat_mesh(path: str | os.PathLike[str], max_area: float = 4.0) -> UVMesh:
    """A mesh of a specification's panels placed flat at their 3D placement (UVs in cm, metres)."""
    return pattern_flat_mesh(load_garmentcode(path), max_area)
