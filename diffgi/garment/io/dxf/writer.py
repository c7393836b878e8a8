"""DXF-AAMA export through ezdxf: what :mod:`~diffgi.garment.io.dxf.reader` reads back.

One block per piece, inserted in model space, in centimetres (``$INSUNITS = 5``, ``Units: METRIC``). The outline
(layer 1) runs through the turn points (layer 2) and, for spline edges, the curve points (layer 3); Bezier and
arc edges are sampled every 1 mm along the curve, so an import gives them back as polylines within 0.01 mm. Notches
(4), mirror line (6), grain line (7), internal lines (8), drill holes (13) and the annotation text are written;
a piece cut on the fold is written as its half with the mirror line, a mirrored pair as one piece with
``Quantity: 2``.
"""

from __future__ import annotations

import os
import re
from dataclasses import replace

import numpy as np

from diffgi.atomic import atomic_path
from diffgi.garment import curves
from diffgi.garment.io.dxf import pieces
from diffgi.garment.pattern import Panel, Pattern

EXPORT_STEP_CM = 0.1
LAYERS = ("1", "2", "3", "4", "6", "7", "8", "13")
ANNOTATION = "Annotation: "  # the AAMA text of a piece's label (cut instructions)


def _outline_points(p: Panel) -> tuple[np.ndarray, np.ndarray]:
    """The boundary's points and which of them are curve points (spline controls)."""
    pts, curve = [], []
    for k, e in enumerate(p.edges):
        pts.append(np.asarray(p.vertices[k], dtype=np.float64)[None])
        curve.append([False])
        if e.kind in ("spline", "polyline"):
            inner = np.asarray(e.controls, dtype=np.float64).reshape(-1, 2)
            pts.append(inner)
            curve.append([e.kind == "spline"] * len(inner))
        elif e.kind != "line":
            inner = p.edge_points(k, EXPORT_STEP_CM)[1:-1]
            pts.append(inner)
            curve.append([False] * len(inner))
    return np.concatenate(pts), np.concatenate(curve).astype(bool)


def _block_name(name: str, taken: set[str]) -> str:
    base = re.sub(r"[<>/\\\":;?*|=`,\s]+", "_", name).strip("_") or "piece"
    out, k = base, 2
    while out in taken:
        out, k = f"{base}_{k}", k + 1
    taken.add(out)
    return out


def save_dxf(path: str | os.PathLike[str], pattern: Pattern) -> None:
    """Write the pattern as DXF-AAMA, atomically."""
    import ezdxf

    doc = ezdxf.new("R2000")
    doc.header["$INSUNITS"] = 5  # centimetres
    doc.header["$MEASUREMENT"] = 1
    for layer in LAYERS:
        doc.layers.add(layer)
    msp = doc.modelspace()
    msp.add_text(f"Style Name: {pattern.name}", height=1.5, dxfattribs={"layer": "1", "insert": (0.0, -5.0)})
    msp.add_text("Units: METRIC", height=1.5, dxfattribs={"layer": "1", "insert": (0.0, -8.0)})
    names = {p.name for p in pattern.panels}
    taken: set[str] = set()
    x_offset = 0.0
    for p in pattern.panels:
        if p.mirror_of and p.mirror_of in names:
            continue  # written as its piece's Quantity
        piece = p
        if p.mirror_line is not None:
            piece = pieces.half(p)
            if piece is None:  # no longer symmetric about its fold: the whole piece, without the fold
                piece = replace(p, mirror_line=None)
        block = doc.blocks.new(name=_block_name(p.name, taken))
        pts, curve = _outline_points(piece)
        block.add_lwpolyline([tuple(q) for q in pts], close=True, dxfattribs={"layer": "1"})
        for v in piece.vertices:
            block.add_point(v, dxfattribs={"layer": "2"})
        for q in pts[curve]:
            block.add_point(tuple(q), dxfattribs={"layer": "3"})
        for k, t in piece.notches:
            q = curves.resample(piece.edge_points(k, EXPORT_STEP_CM), np.array([t]))[0]
            block.add_point(tuple(q), dxfattribs={"layer": "4"})
        if piece.mirror_line is not None:
            block.add_line(*piece.mirror_line, dxfattribs={"layer": "6"})
        if piece.grain_line is not None:
            block.add_line(*piece.grain_line, dxfattribs={"layer": "7"})
        for line in piece.internal_lines:
            block.add_lwpolyline(list(line), dxfattribs={"layer": "8"})
        for q in piece.drill_holes:
            block.add_point(q, dxfattribs={"layer": "13"})
        quantity = max(p.quantity, 1 + sum(1 for o in pattern.panels if o.mirror_of == p.name))
        c = pts.mean(axis=0)
        lines = [f"Piece Name: {p.name}", f"Quantity: {quantity}", *piece.annotation]
        if piece.label:
            lines.append(f"{ANNOTATION}{piece.label}")
        for i, text in enumerate(lines):
            block.add_text(text, height=1.0, dxfattribs={"layer": "1", "insert": (float(c[0]), float(c[1]) - 2 * i)})
        msp.add_blockref(block.name, (x_offset, 0.0))
        x_offset += float(np.ptp(pts[:, 0])) + 5.0
    with atomic_path(path) as tmp:
        doc.saveas(tmp)
