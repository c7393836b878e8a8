"""Seam suggestions for patterns that come without seams (most CAD files): pairs of edges a pattern maker would sew.

Two edges of different panels are a likely seam when they are about as long (within :data:`LENGTH_TOLERANCE` or
1 cm), carry as many notches, have the same shape (both straight, or curved alike: the deviation of the curve from
its chord, in proportion) and, once the pattern is arranged on the body (:mod:`.auto`), lie near each other
(within :data:`MAX_APART_CM`): that tells a front's side seam (sewn to the back's side at the body's side) from its
hem (across the body from the back's hem), which length and shape alone cannot for a front and back cut alike.
The direction of each seam (``reverse``) is the one that brings the edges' ends together on the body. Each edge is
suggested once at most, best pairs first; the designer accepts or rejects them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.pattern import Pattern, Seam

LENGTH_TOLERANCE = 0.03  # relative length difference of two edges that may be sewn
MIN_EDGE_CM = 3.0  # shorter edges (hem corners, notch steps) are not suggested
MAX_APART_CM = 55.0  # mean distance between two arranged edges that may be sewn
SAMPLES = 9


@dataclass(frozen=True)
class SeamSuggestion:
    """A suggested seam and why.

    Attributes:
        seam: the :class:`~diffgi.garment.pattern.Seam` (whole edges).
        score: 0 (a poor match) to 1 (same length, notches and shape).
        reason: words for the designer ("same length (41.6 cm), both straight").
    """

    seam: Seam
    score: float
    reason: str


def _edge_features(pattern: Pattern) -> list[tuple[str, int, float, int, float]]:
    """``(panel, edge, length cm, notches, bow)`` of every unsewn edge; ``bow`` is the curve's largest distance from
    its chord over the chord's length, signed (+: bulging out of the panel, counter-clockwise outlines)."""
    sewn = {(s.panel_a, s.edge_a) for s in pattern.seams} | {(s.panel_b, s.edge_b) for s in pattern.seams}
    out = []
    for p in pattern.panels:
        for k in range(len(p.edges)):
            if (p.name, k) in sewn:
                continue
            pts = p.edge_points(k, 0.5)
            length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            if length < MIN_EDGE_CM:
                continue
            a, b = pts[0], pts[-1]
            chord = b - a
            n = np.linalg.norm(chord)
            bow = 0.0
            if n > 1e-9 and len(pts) > 2:
                # signed distance to the chord's right (outside of a counter-clockwise outline)
                d = ((pts - a) @ np.array([chord[1], -chord[0]])) / n
                bow = float(d[np.argmax(np.abs(d))] / n)
            notches = sum(1 for e, _ in p.notches if e == k)
            out.append((p.name, k, length, notches, bow))
    return out


def _arranged_edges(pattern: Pattern, body) -> dict[tuple[str, int], np.ndarray]:
    """``(SAMPLES, 3)`` points (cm) along every edge of the pattern arranged on the body."""
    from diffgi.garment import curves
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.layout import panel_positions

    arranged = auto_arrange(pattern, body).pattern
    t = np.linspace(0.0, 1.0, SAMPLES)
    return {(p.name, k): panel_positions(p, curves.resample(p.edge_points(k, 0.5), t), 1.0)
            for p in arranged.panels for k in range(len(p.edges))}


def suggest_seams(pattern: Pattern, body=None, max_suggestions: int | None = None) -> list[SeamSuggestion]:
    """Likely seams among the pattern's unsewn edges, best first (see the module docstring).

    Args:
        pattern: the pattern; its existing seams are kept and their edges not suggested again.
        body: the :class:`~diffgi.garment.templates.Body` to arrange it on (default ``Body()``).
        max_suggestions: at most this many (default: every edge paired once at most).
    """
    from diffgi.garment.templates import Body

    feats = _edge_features(pattern)
    where = _arranged_edges(pattern, body or Body()) if feats else {}
    cands = []
    for i, (pa, ea, la, na, ba) in enumerate(feats):
        for pb, eb, lb, nb, bb in feats[i + 1:]:
            if pa == pb:
                continue
            diff = abs(la - lb)
            if diff > max(LENGTH_TOLERANCE * max(la, lb), 1.0):
                continue
            if na != nb:
                continue
            straight_a, straight_b = abs(ba) < 0.02, abs(bb) < 0.02
            if straight_a != straight_b:
                continue
            # curved edges sewn together bulge oppositely seen from their panels (a cap into an armhole) or alike
            shape = 1.0 if straight_a else max(0.0, 1.0 - min(abs(ba + bb), abs(ba - bb)) / max(abs(ba), abs(bb)))
            xa, xb = where[(pa, ea)], where[(pb, eb)]
            apart = {rev: float(np.linalg.norm(xa - (xb[::-1] if rev else xb), axis=1).mean()) for rev in (True, False)}
            reverse = min(apart, key=apart.get)
            if apart[reverse] > MAX_APART_CM:
                continue
            score = (0.3 * (1.0 - diff / max(la, lb) / LENGTH_TOLERANCE) + 0.2 * shape
                     + 0.5 * (1.0 - apart[reverse] / MAX_APART_CM))
            words = f"same length ({la:.1f} cm" + (f" and {lb:.1f} cm)" if diff >= 0.05 else ")")
            words += ", both straight" if straight_a else ", curved alike"
            if na:
                words += f", {na} notch{'es' if na > 1 else ''} each"
            words += f", {apart[reverse]:.0f} cm apart on the body"
            cands.append((score, pa, ea, pb, eb, reverse, words))
    cands.sort(key=lambda c: (-c[0], c[1], c[2], c[3], c[4]))
    used: set[tuple[str, int]] = set()
    out = []
    for score, pa, ea, pb, eb, reverse, words in cands:
        if (pa, ea) in used or (pb, eb) in used:
            continue
        used |= {(pa, ea), (pb, eb)}
        out.append(SeamSuggestion(Seam(pa, ea, pb, eb, reverse=reverse), round(float(score), 3), words))
        if max_suggestions is not None and len(out) >= max_suggestions:
            break
    return out
