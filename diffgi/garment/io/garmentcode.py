"""GarmentCode specification JSON: panel outlines and a flat-placed mesh of them.

A specification holds ``pattern.panels`` (2D ``vertices`` in cm, ``edges``
between vertex indices with optional ``curvature``, a 3D ``rotation`` (XYZ
Euler, degrees) and ``translation``), ``pattern.stitches`` and
``properties.units_in_meter``. Curvature control points are relative to the
edge: ``start + x * edge + y * perp(edge)`` with ``perp`` the edge turned a
quarter turn counter-clockwise.
"""

from __future__ import annotations

import json
import os
from math import comb
from pathlib import Path

import numpy as np

from diffgi.mesh import UVMesh
from diffgi.shapes import merge_panels, triangulate_outline

CURVES = ("quadratic", "cubic", "circle")


def _bezier(ctrl: np.ndarray, t: np.ndarray) -> np.ndarray:
    n = len(ctrl) - 1
    return sum(comb(n, k) * ((1 - t) ** (n - k) * t**k)[:, None] * ctrl[k] for k in range(n + 1))


def _arc(a: np.ndarray, b: np.ndarray, radius: float, large: bool, right: bool, t: np.ndarray) -> np.ndarray:
    """Points of the circular arc from ``a`` to ``b`` (SVG semantics), at parameters ``t`` in [0, 1)."""
    chord = b - a
    half = np.linalg.norm(chord) / 2
    if half == 0:
        raise ValueError("a circular edge has coincident ends")
    radius = max(radius, half)
    left = np.array([-chord[1], chord[0]]) / (2 * half)
    h = np.sqrt(max(radius**2 - half**2, 0.0))
    # a small arc bulges away from its centre; a large one towards it
    side = 1.0 if right != large else -1.0  # centre to the left of a->b when +1
    centre = (a + b) / 2 + side * h * left
    a0 = np.arctan2(*(a - centre)[::-1])
    a1 = np.arctan2(*(b - centre)[::-1])
    sweep = (a1 - a0) % (2 * np.pi)  # counter-clockwise sweep from a to b
    # going clockwise (sweep negative) puts the bulge on the right
    if right:
        sweep -= 2 * np.pi
    ang = a0 + sweep * t
    return centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def edge_points(a: np.ndarray, b: np.ndarray, curvature: dict | None, samples: int) -> np.ndarray:
    """``(k, 2)`` points of an edge from ``a`` (included) towards ``b`` (excluded).

    Raises:
        ValueError: unknown curvature type or malformed parameters.
    """
    if curvature is None:
        return a[None]
    kind = curvature.get("type")
    params = curvature.get("params")
    t = np.linspace(0.0, 1.0, samples, endpoint=False)
    e = b - a
    perp = np.array([-e[1], e[0]])
    if kind in ("quadratic", "cubic"):
        need = 1 if kind == "quadratic" else 2
        if not isinstance(params, list) or len(params) != need:
            raise ValueError(f"a {kind} edge needs {need} control point(s), got {params!r}")
        ctrl = [a + float(x) * e + float(y) * perp for x, y in params]
        return _bezier(np.array([a, *ctrl, b]), t)
    if kind == "circle":
        if not isinstance(params, list) or len(params) != 3:
            raise ValueError(f"a circle edge needs [radius, large_arc, right], got {params!r}")
        return _arc(a, b, float(params[0]), bool(params[1]), bool(params[2]), t)
    raise ValueError(f"unknown curvature type {kind!r}; expected one of {', '.join(CURVES)}")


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


def panel_outline(panel: dict, samples: int = 12) -> np.ndarray:
    """``(N, 2)`` closed outline (cm) of one panel, counter-clockwise, first point not repeated."""
    verts = np.asarray(panel["vertices"], dtype=np.float64)
    if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
        raise ValueError("a panel needs at least three 2D vertices")
    pieces = [
        edge_points(verts[e["endpoints"][0]], verts[e["endpoints"][1]], e.get("curvature"), samples)
        for e in panel["edges"]
    ]
    outline = np.concatenate(pieces)
    x, y = outline[:, 0], outline[:, 1]
    if np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
        outline = outline[::-1]
    return outline


def flat_mesh(path: str | os.PathLike[str], max_area: float = 4.0, samples: int = 12) -> UVMesh:
    """A mesh of a specification's panels placed flat at their 3D rotation and translation.

    UVs are the pattern coordinates (cm), positions are metres, one group per panel.

    Raises:
        FileNotFoundError, ValueError: an unreadable file, or a malformed panel (named).
    """
    from scipy.spatial.transform import Rotation

    spec = load_spec(path)
    units = float(spec.get("properties", {}).get("units_in_meter", 100))
    pattern = spec["pattern"]
    order = pattern.get("panel_order") or list(pattern["panels"])
    panels = []
    for name in order:
        panel = pattern["panels"][name]
        try:
            uv, faces = triangulate_outline(panel_outline(panel, samples), max_area=max_area)
            rot = Rotation.from_euler("xyz", panel.get("rotation", [0, 0, 0]), degrees=True)
            xyz = (rot.apply(np.c_[uv, np.zeros(len(uv))]) + np.asarray(panel.get("translation", [0, 0, 0]))) / units
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: panel '{name}': {exc}") from exc
        panels.append((name, uv, xyz, faces))
    return merge_panels(panels)
