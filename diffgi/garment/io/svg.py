"""SVG export of a pattern: one group per panel, seams drawn in matching colours.

Panels are laid out left to right 5 cm apart; curves are written as SVG
curves (``Q``, ``C``, ``A``), lengths in cm (1 user unit = 1 cm).
"""

from __future__ import annotations

import os
from xml.sax.saxutils import escape, quoteattr

from diffgi.atomic import write_text_atomic
from diffgi.garment.pattern import Pattern

_SEAM_COLOURS = ("#e69f00", "#56b4e9", "#009e73", "#f0e442", "#0072b2", "#d55e00", "#cc79a7", "#999999")


def _edge_path(panel, k: int, dx: float) -> str:
    n = len(panel.vertices)
    e = panel.edges[k]
    bx, by = panel.vertices[(k + 1) % n]
    pt = lambda x, y: f"{x + dx:.4f} {y:.4f}"  # noqa: E731
    if e.kind == "quadratic":
        return f"Q {pt(*e.controls[0])} {pt(bx, by)}"
    if e.kind == "cubic":
        return f"C {pt(*e.controls[0])} {pt(*e.controls[1])} {pt(bx, by)}"
    if e.kind == "arc":
        r, large, right = e.arc
        # in these y-up coordinates sweep-flag 1 runs counter-clockwise
        return f"A {r:.4f} {r:.4f} 0 {int(large)} {int(not right)} {pt(bx, by)}"
    if e.kind == "polyline":
        return " ".join(f"L {pt(*c)}" for c in e.controls) + f" L {pt(bx, by)}"
    if e.kind == "spline":  # SVG has no interpolating spline: its samples
        return " ".join(f"L {pt(*c)}" for c in panel.edge_points(k, 0.2)[1:])
    return f"L {pt(bx, by)}"


def pattern_svg(pattern: Pattern) -> str:
    """The SVG document as text."""
    outlines = [p.outline() for p in pattern.panels]
    offsets, x = [], 0.0
    for o in outlines:
        offsets.append(x - o[:, 0].min())
        x += o[:, 0].max() - o[:, 0].min() + 5.0
    lo = min(o[:, 1].min() for o in outlines) - 2
    hi = max(o[:, 1].max() for o in outlines) + 2
    width = x + 2
    seam_of: dict[tuple[str, int], int] = {}
    for s_idx, s in enumerate(pattern.seams):
        seam_of[(s.panel_a, s.edge_a)] = s_idx
        seam_of[(s.panel_b, s.edge_b)] = s_idx
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.1f}cm" height="{hi - lo:.1f}cm" '
        f'viewBox="-2 {-hi:.3f} {width:.3f} {hi - lo:.3f}">',
        f"<title>{escape(pattern.name)}</title>",
        '<g transform="scale(1,-1)">',
    ]
    for p, dx in zip(pattern.panels, offsets, strict=True):
        v0 = p.vertices[0]
        d = f"M {v0[0] + dx:.4f} {v0[1]:.4f} " + " ".join(_edge_path(p, k, dx) for k in range(len(p.edges))) + " Z"
        out.append(f"<g id={quoteattr(p.name)}>")
        out.append(f'<path d="{d}" fill="#f4f1ea" stroke="#222" stroke-width="0.15"/>')
        for k in range(len(p.edges)):
            if (p.name, k) in seam_of:
                s = seam_of[(p.name, k)]
                a = p.vertices[k]
                colour = _SEAM_COLOURS[s % len(_SEAM_COLOURS)]
                out.append(f'<path class="seam" data-seam="{s}" d="M {a[0] + dx:.4f} {a[1]:.4f} '
                           f'{_edge_path(p, k, dx)}" fill="none" stroke="{colour}" stroke-width="0.6"/>')
        if p.grain_line is not None:
            (x0, y0), (x1, y1) = p.grain_line
            out.append(f'<line x1="{x0 + dx:.4f}" y1="{y0:.4f}" x2="{x1 + dx:.4f}" y2="{y1:.4f}" '
                       'stroke="#555" stroke-width="0.1" stroke-dasharray="1 0.5"/>')
        cx, cy = outlines[pattern.panels.index(p)].mean(axis=0)
        out.append(f'<text x="{cx + dx:.2f}" y="{-cy:.2f}" transform="scale(1,-1)" font-size="2" '
                   f'text-anchor="middle" fill="#333">{escape(p.name)}</text>')
        if p.label:
            out.append(f'<text class="label" x="{cx + dx:.2f}" y="{-cy + 2.5:.2f}" transform="scale(1,-1)" '
                       f'font-size="1.2" text-anchor="middle" fill="#555">{escape(p.label)}</text>')
        out.append("</g>")
    out += ["</g>", "</svg>"]
    return "\n".join(out) + "\n"


def save_svg(path: str | os.PathLike[str], pattern: Pattern) -> None:
    """Write the SVG atomically."""
    write_text_atomic(path, pattern_svg(pattern))
