"""What a pattern file holds, for ``diffgi info``: format, units, sizes, panels with their flat sizes, seams and
warnings, as a JSON-ready dict or as lines of text.
"""

from __future__ import annotations

import os

import numpy as np

from diffgi.garment.io import PatternFile, read_any


def _panel_row(panel) -> dict:
    try:
        pts = panel.outline(0.1)
    except ValueError:
        pts = np.asarray(panel.vertices, dtype=np.float64).reshape(-1, 2)
    x, y = pts[:, 0], pts[:, 1]
    area = 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))) if len(pts) >= 3 else 0.0
    w, h = (np.ptp(pts, axis=0) if len(pts) else (0.0, 0.0))
    return {"name": panel.name, "width_cm": round(float(w), 3), "height_cm": round(float(h), 3),
            "area_cm2": round(area, 2), "problem": panel.problem()}


def summary(got: PatternFile) -> dict:
    """A JSON-ready summary: ``format``, ``units``, ``units_source``, ``sizes``, ``size``, ``panels`` (each
    ``name``, ``width_cm``, ``height_cm``, ``area_cm2``, ``problem``), ``seams`` (count) and ``warnings``."""
    return {"format": got.format, "units": got.units, "units_source": got.units_source, "sizes": list(got.sizes),
            "size": got.size, "panels": [_panel_row(p) for p in got.pattern.panels], "seams": len(got.pattern.seams),
            "warnings": list(got.warnings)}


def info(path: str | os.PathLike[str], size: str | None = None) -> dict:
    """:func:`summary` of the file at ``path`` (see :func:`~diffgi.garment.io.read_any` for the errors)."""
    return summary(read_any(path, size))


FORMAT_NAMES = {"native": "native pattern", "project": "DiffGI Studio project", "garmentcode": "GarmentCode",
                "neurips21": "NeurIPS'21 specification", "dxf": "DXF-AAMA/ASTM"}


def text_lines(name: str, d: dict) -> list[str]:
    """The summary as lines for a terminal."""
    out = [f"{name}: {FORMAT_NAMES.get(d['format'], d['format'])}, units {d['units']} ({d['units_source']})"]
    if d["sizes"]:
        marked = " ".join(f"[{s}]" if s == d["size"] else s for s in d["sizes"])
        out.append(f"sizes: {marked}   (read: {d['size']}; another with --size)")
    out.append(f"panels: {len(d['panels'])}")
    width = max([len(p["name"]) for p in d["panels"]] + [4])
    for p in d["panels"]:
        line = f"  {p['name']:<{width}}  {p['width_cm']:7.1f} x {p['height_cm']:6.1f} cm  {p['area_cm2']:9.1f} cm2"
        out.append(line + (f"  ({p['problem']})" if p["problem"] else ""))
    out.append(f"seams: {d['seams']}")
    if d["warnings"]:
        out.append(f"warnings: {len(d['warnings'])}")
        out += [f"  - {w}" for w in d["warnings"]]
    return out
