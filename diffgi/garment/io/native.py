"""The native pattern file: JSON with a format tag and a schema version.

    {"format": "diffgi-pattern", "version": 1, "name": ..., "labels": [...],
     "panels": [{"name", "vertices", "edges": [{"kind", "controls", "arc"}],
                 "translation", "rotation", "grain_line", "notches",
                 "internal_lines", "label", and for CAD pieces "drill_holes", "mirror_line",
                 "quantity", "mirror_of", "annotation"}],
     "seams": [{"panel_a", "edge_a", "panel_b", "edge_b", "reverse", "range_a", "range_b"}]}

Lengths are centimetres. ``load_pattern(save_pattern(p)) == p``.
"""

from __future__ import annotations

import json
import os

from diffgi.atomic import write_text_atomic
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam

FORMAT = "diffgi-pattern"
VERSION = 1


def _pt(p) -> tuple[float, float]:
    return (float(p[0]), float(p[1]))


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
    return out


def _panel(d: dict) -> Panel:
    edges = []
    for e in d["edges"]:
        arc = e.get("arc")
        edges.append(Edge(str(e.get("kind", "line")), tuple(_pt(c) for c in e.get("controls", ())),
                          None if arc is None else (float(arc[0]), bool(arc[1]), bool(arc[2]))))
    grain = d.get("grain_line")
    return Panel(
        name=str(d["name"]),
        vertices=tuple(_pt(v) for v in d["vertices"]),
        edges=tuple(edges),
        translation=tuple(float(x) for x in d.get("translation", (0, 0, 0))),  # type: ignore[arg-type]
        rotation=tuple(float(x) for x in d.get("rotation", (0, 0, 0))),  # type: ignore[arg-type]
        grain_line=None if grain is None else (_pt(grain[0]), _pt(grain[1])),
        notches=tuple((int(k), float(t)) for k, t in d.get("notches", ())),
        internal_lines=tuple(tuple(_pt(q) for q in line) for line in d.get("internal_lines", ())),
        label=str(d.get("label", "")),
        drill_holes=tuple(_pt(q) for q in d.get("drill_holes", ())),
        mirror_line=None if d.get("mirror_line") is None else (_pt(d["mirror_line"][0]), _pt(d["mirror_line"][1])),
        quantity=int(d.get("quantity", 1)),
        mirror_of=str(d.get("mirror_of", "")),
        annotation=tuple(str(x) for x in d.get("annotation", ())),
    )


def pattern_from_dict(d: dict, source: str = "pattern", validate: bool = True) -> Pattern:
    """Inverse of :func:`pattern_to_dict`, validated unless ``validate`` is false (a design being
    drawn may hold a panel that is not yet cuttable; structure is always checked).

    Raises:
        ValueError: wrong format or version, or a malformed element (named).
    """
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{source}: not a DiffGI pattern file (no \"format\": \"{FORMAT}\")")
    if int(d.get("version", 0)) > VERSION:
        raise ValueError(f"{source}: pattern format version {d['version']} is newer than this diffgi reads")
    panels = []
    for k, pd in enumerate(d.get("panels", [])):
        try:
            panels.append(_panel(pd))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            name = pd.get("name", k) if isinstance(pd, dict) else k
            raise ValueError(f"{source}: panel {name!r}: malformed ({exc!r})") from exc
    seams = []
    for k, sd in enumerate(d.get("seams", [])):
        try:
            seams.append(Seam(str(sd["panel_a"]), int(sd["edge_a"]), str(sd["panel_b"]), int(sd["edge_b"]),
                              bool(sd.get("reverse", True)), _pt(sd.get("range_a", (0, 1))),
                              _pt(sd.get("range_b", (0, 1)))))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ValueError(f"{source}: seam {k}: malformed ({exc!r})") from exc
    pattern = Pattern(str(d.get("name", "pattern")), tuple(panels), tuple(seams),
                      tuple(str(x) for x in d.get("labels", ())))
    if not validate:
        return pattern
    try:
        pattern.validate()
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc
    return pattern


def save_pattern(path: str | os.PathLike[str], pattern: Pattern) -> None:
    """Write the native JSON atomically."""
    write_text_atomic(path, json.dumps(pattern_to_dict(pattern), indent=1) + "\n")


def load_pattern(path: str | os.PathLike[str]) -> Pattern:
    """Read a native pattern file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: malformed JSON or pattern (the message names the file and element).
    """
    from diffgi.atomic import read_json

    return pattern_from_dict(read_json(path, "pattern file"), str(path))
