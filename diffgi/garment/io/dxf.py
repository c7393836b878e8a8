"""DXF-AAMA import and export through ezdxf.

One block per piece, inserted in model space. Layers follow AAMA: boundary
``1``, turn points ``2``, notches ``4``, grain line ``7``, internal lines
``8``. Units are centimetres (``$INSUNITS = 5``); curves are written as
polylines sampled every 0.1 mm of chord so that an import gives the outlines
back within 0.01 cm. Files written by other tools are read in ezdxf's recover
mode; their pieces' edges come back as polylines between turn points, and
notches as a fraction along the nearest edge.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from diffgi.atomic import atomic_path
from diffgi.garment import curves
from diffgi.garment.pattern import Edge, Panel, Pattern

EXPORT_STEP_CM = 0.1
LAYER_BOUNDARY, LAYER_TURN, LAYER_NOTCH, LAYER_GRAIN, LAYER_INTERNAL = "1", "2", "4", "7", "8"


ANNOTATION = "Annotation: "  # the AAMA text of a piece's label (cut instructions)


def save_dxf(path: str | os.PathLike[str], pattern: Pattern) -> None:
    """Write the pattern as DXF-AAMA, atomically."""
    import ezdxf

    doc = ezdxf.new("R2000")
    doc.header["$INSUNITS"] = 5  # centimetres
    for layer in (LAYER_BOUNDARY, LAYER_TURN, LAYER_NOTCH, LAYER_GRAIN, LAYER_INTERNAL):
        doc.layers.add(layer)
    msp = doc.modelspace()
    for p in pattern.panels:
        block = doc.blocks.new(name=p.name)
        pts = np.concatenate([p.edge_points(k, EXPORT_STEP_CM)[:-1] for k in range(len(p.edges))])
        block.add_lwpolyline([tuple(q) for q in pts], close=True, dxfattribs={"layer": LAYER_BOUNDARY})
        for v in p.vertices:
            block.add_point(v, dxfattribs={"layer": LAYER_TURN})
        for k, t in p.notches:
            e = p.edge_points(k, EXPORT_STEP_CM)
            q = curves.resample(e, np.array([t]))[0]
            block.add_point(tuple(q), dxfattribs={"layer": LAYER_NOTCH})
        if p.grain_line is not None:
            block.add_line(p.grain_line[0], p.grain_line[1], dxfattribs={"layer": LAYER_GRAIN})
        for line in p.internal_lines:
            block.add_lwpolyline(list(line), dxfattribs={"layer": LAYER_INTERNAL})
        c = pts.mean(axis=0)
        block.add_text(f"Piece Name: {p.name}", height=1.5, dxfattribs={"layer": LAYER_BOUNDARY, "insert": tuple(c)})
        if p.label:
            block.add_text(f"{ANNOTATION}{p.label}", height=1.0,
                           dxfattribs={"layer": LAYER_BOUNDARY, "insert": (float(c[0]), float(c[1]) - 2.5)})
        msp.add_blockref(p.name, (0, 0))
    with atomic_path(path) as tmp:
        doc.saveas(tmp)


def _boundary_points(block) -> np.ndarray | None:
    for e in block:
        if e.dxf.layer != LAYER_BOUNDARY:
            continue
        if e.dxftype() == "LWPOLYLINE":
            return np.array([(x, y) for x, y, *_ in e.get_points()], dtype=np.float64)
        if e.dxftype() == "POLYLINE":
            return np.array([(v.dxf.location.x, v.dxf.location.y) for v in e.vertices], dtype=np.float64)
    lines = [e for e in block if e.dxf.layer == LAYER_BOUNDARY and e.dxftype() == "LINE"]
    if lines:
        return np.array([(ln.dxf.start.x, ln.dxf.start.y) for ln in lines], dtype=np.float64)
    return None


def _notches(block, pts: np.ndarray, corner_idx: np.ndarray) -> tuple[tuple[int, float], ...]:
    """Notch points (layer 4) as ``(edge, fraction along it)``, found on the nearest edge."""
    found = []
    marks = [(e.dxf.location.x, e.dxf.location.y) for e in block
             if e.dxf.layer == LAYER_NOTCH and e.dxftype() == "POINT"]
    for q in np.array(marks, dtype=np.float64).reshape(-1, 2):
        best = None
        for k, (a, b) in enumerate(zip(corner_idx, np.roll(corner_idx, -1), strict=True)):
            edge = pts[a : b + 1] if b > a else np.concatenate([pts[a:], pts[: b + 1]])
            seg_len = np.linalg.norm(np.diff(edge, axis=0), axis=1)
            d = edge[1:] - edge[:-1]
            t = np.clip(((q - edge[:-1]) * d).sum(1) / np.maximum((d * d).sum(1), 1e-300), 0, 1)
            dist = np.linalg.norm(edge[:-1] + t[:, None] * d - q, axis=1)
            i = int(dist.argmin())
            along = (seg_len[:i].sum() + t[i] * seg_len[i]) / max(seg_len.sum(), 1e-12)
            if best is None or dist[i] < best[0]:
                best = (dist[i], k, float(along))
        if best is not None:
            found.append((best[1], best[2]))
    return tuple(found)


def load_dxf(path: str | os.PathLike[str]) -> Pattern:
    """Read a DXF-AAMA file into a pattern (edges are lines or polylines between turn points).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a DXF file, or a piece without a usable boundary (named).
    """
    from ezdxf import recover
    from ezdxf.lldxf.const import DXFStructureError

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such DXF file")
    try:
        doc, _auditor = recover.readfile(str(path))
    except (OSError, DXFStructureError) as exc:
        raise ValueError(f"{path}: not a readable DXF file ({exc})") from exc
    panels = []
    for block in doc.blocks:
        if block.name.startswith("*") or block.name.upper().startswith("A$"):
            continue
        where = f"{path}: piece '{block.name}'"
        pts = _boundary_points(block)
        if pts is None:
            continue  # not a pattern piece (a title block, a symbol)
        if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
            pts = pts[:-1]
        if len(pts) < 3:
            raise ValueError(f"{where}: the boundary has fewer than three points")
        turns = np.array([(e.dxf.location.x, e.dxf.location.y) for e in block
                          if e.dxf.layer == LAYER_TURN and e.dxftype() == "POINT"]).reshape(-1, 2)
        if len(turns):
            d = np.linalg.norm(pts[:, None] - turns[None], axis=2)
            corner_idx = np.unique(np.flatnonzero(d.min(axis=1) < 1e-4))
            if len(corner_idx) < 3:
                raise ValueError(f"{where}: fewer than three turn points lie on the boundary")
        else:
            corner_idx = np.arange(len(pts))
        verts, edges = [], []
        for a, b in zip(corner_idx, np.roll(corner_idx, -1), strict=True):
            verts.append((float(pts[a, 0]), float(pts[a, 1])))
            inner = pts[a + 1 : b] if b > a else np.concatenate([pts[a + 1 :], pts[:b]])
            edges.append(Edge("polyline", tuple((float(x), float(y)) for x, y in inner)) if len(inner)
                         else Edge())
        notches = _notches(block, pts, corner_idx)
        grain = next(((tuple(e.dxf.start)[:2], tuple(e.dxf.end)[:2]) for e in block
                      if e.dxf.layer == LAYER_GRAIN and e.dxftype() == "LINE"), None)
        internal = tuple(tuple((float(x), float(y)) for x, y, *_ in e.get_points()) for e in block
                         if e.dxf.layer == LAYER_INTERNAL and e.dxftype() == "LWPOLYLINE")
        label = next((e.dxf.text[len(ANNOTATION):] for e in block
                      if e.dxftype() == "TEXT" and e.dxf.text.startswith(ANNOTATION)), "")
        panels.append(Panel(block.name, tuple(verts), tuple(edges), grain_line=grain, notches=notches,
                            internal_lines=internal, label=label))
    if not panels:
        raise ValueError(f"{path}: no pattern pieces (blocks with a boundary on layer 1)")
    pattern = Pattern(path.stem, tuple(panels))
    try:
        pattern.validate()
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return pattern
