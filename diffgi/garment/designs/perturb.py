"""Seeded perturbation of a pattern's free edges (hems, necklines, openings), so that hand-drawn silhouettes lie
inside the design space; sewn edges keep their lengths."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from diffgi.garment.pattern import Edge, Pattern


def free_edges(pattern: Pattern) -> set[tuple[str, int]]:
    """``(panel, edge)`` of every edge no seam uses."""
    sewn = {(s.panel_a, s.edge_a) for s in pattern.seams} | {(s.panel_b, s.edge_b) for s in pattern.seams}
    return {(p.name, k) for p in pattern.panels for k in range(len(p.edges))} - sewn


def perturbed(pattern: Pattern, rng: np.random.Generator, amount: float = 0.05) -> Pattern:
    """``pattern`` with each free straight or quadratic edge bowed by a random offset of about ``amount`` times its
    length (cm), normal to it; an edge whose change would make its panel cross itself is left as it was."""
    free = free_edges(pattern)
    panels = []
    for p in pattern.panels:
        edges = list(p.edges)
        for k, e in enumerate(p.edges):
            if (p.name, k) not in free or e.kind not in ("line", "quadratic"):
                continue
            a, b = np.asarray(p.vertices[k], float), np.asarray(p.vertices[(k + 1) % len(p.vertices)], float)
            length = float(np.linalg.norm(b - a))
            if length < 1e-6:
                continue
            normal = np.array([a[1] - b[1], b[0] - a[0]]) / length
            base = np.asarray(e.controls[0], float) if e.kind == "quadratic" else (a + b) / 2
            ctl = base + normal * rng.normal(0.0, amount * length)
            trial = Edge("quadratic", ((float(ctl[0]), float(ctl[1])),))
            candidate = replace(p, edges=tuple(edges[:k] + [trial] + edges[k + 1:]))
            if candidate.problem() is None:
                edges[k] = trial
        panels.append(replace(p, edges=tuple(edges)))
    return replace(pattern, panels=tuple(panels))
