"""How whole a garment generated without a pattern is: its panels, its specks, and how many pieces they make.

A garment from a label or an image (:mod:`diffgi.free_pipelines`) has no pattern to judge it by (the plausibility
report, :mod:`diffgi.garment.quality`, compares a drape with its pattern), so what can go wrong is judged on the
surface itself, per chart (a connected component of the decoded TSDF: one panel of a whole garment):

- specks: charts of less than ``min_share`` of the surface's area (1%: the smallest panel of the design-space set,
  a cuff or a waistband, is more than that); their share of the area is ``speck_share``;
- pieces: the panels joined wherever two of them come within ``reach`` (3 cm) of each other along their
  boundaries (a seam: the decoder leaves seams open by a few millimetres, more than a welder may close without
  joining neighbours), counted as groups; a garment is one piece (an outfit two), a fragmented sample many;
- stray share: the area of all panels outside the largest piece.

A sample is *whole* when it is one piece and its specks and strays together hold at most ``2%`` of its area
(:attr:`Wholeness.whole`). The VAE's own reconstructions of the design-space garments are the reference level
(``docs/results.md``, "Label and image generation").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WHOLE_STRAY = 0.02


@dataclass(frozen=True)
class Wholeness:
    """The wholeness of one generated surface (see the module docstring).

    Attributes:
        charts: charts of the surface (panels and specks).
        panels: charts of at least ``min_share`` of the area.
        specks: the other charts.
        speck_share: their share of the area.
        pieces: groups of panels that meet along their boundaries.
        stray_share: the share of the area outside the largest piece (specks included).
    """

    charts: int
    panels: int
    specks: int
    speck_share: float
    pieces: int
    stray_share: float

    @property
    def whole(self) -> bool:
        """One piece, with at most :data:`WHOLE_STRAY` of the area outside it."""
        return self.pieces == 1 and self.stray_share <= WHOLE_STRAY

    def to_dict(self) -> dict:
        """The measures as a JSON-ready dict, with ``whole``."""
        return {"charts": self.charts, "panels": self.panels, "specks": self.specks,
                "speck_share": self.speck_share, "pieces": self.pieces, "stray_share": self.stray_share,
                "whole": self.whole}


def _boundary_vertices(faces_f3: np.ndarray) -> np.ndarray:
    """Indices of the vertices on edges used by one face only."""
    e = np.sort(np.concatenate([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]]), axis=1)
    keys, count = np.unique(e[:, 0].astype(np.int64) * (int(faces_f3.max()) + 1) + e[:, 1], return_counts=True)
    once = keys[count == 1]
    n = int(faces_f3.max()) + 1
    return np.unique(np.concatenate([once // n, once % n]))


def wholeness(verts_v3: np.ndarray, faces_f3: np.ndarray, chart_f: np.ndarray, reach: float = 0.03,
              min_share: float = 0.01) -> Wholeness:
    """Measure the wholeness of a surface whose faces belong to charts (before any welding).

    Args:
        verts_v3: ``(V, 3)`` positions (metres).
        faces_f3: ``(F, 3)`` triangles.
        chart_f: ``(F,)`` each face's chart (any integers).
        reach: metres: panels whose boundaries come this close are one piece.
        min_share: charts of less than this share of the area are specks.

    Raises:
        ValueError: an empty surface, arrays of mismatched shapes, or a negative reach.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    verts_v3 = np.asarray(verts_v3, dtype=np.float64)
    faces_f3 = np.asarray(faces_f3, dtype=np.int64)
    chart_f = np.asarray(chart_f)
    if faces_f3.ndim != 2 or faces_f3.shape[1] != 3 or len(faces_f3) == 0:
        raise ValueError(f"wholeness needs (F, 3) faces, at least one; got {faces_f3.shape}")
    if verts_v3.ndim != 2 or verts_v3.shape[1] != 3 or chart_f.shape != (len(faces_f3),):
        raise ValueError(f"expected (V, 3) positions and ({len(faces_f3)},) charts, got {verts_v3.shape} and "
                         f"{chart_f.shape}")
    if not reach >= 0:
        raise ValueError(f"reach must be >= 0 metres, got {reach}")
    names, chart_f = np.unique(chart_f, return_inverse=True)
    k = len(names)
    tri = verts_v3[faces_f3]
    area_f = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    area_c = np.bincount(chart_f, weights=area_f, minlength=k)
    total = float(area_c.sum())
    if not total > 0:
        raise ValueError("the surface has no area")
    panel_c = area_c >= min_share * total
    speck_share = float(area_c[~panel_c].sum() / total)
    # the panels' boundary vertices, each with its chart, and the pairs of panels that come within reach
    links = []
    panels = np.nonzero(panel_c)[0]
    if len(panels) > 1:
        rows, charts = [], []
        for c in panels:
            f = faces_f3[chart_f == c]
            b = _boundary_vertices(f)
            rows.append(verts_v3[b])
            charts.append(np.full(len(b), c))
        points, owner = np.concatenate(rows), np.concatenate(charts)
        pairs = cKDTree(points).query_pairs(reach, output_type="ndarray")
        if len(pairs):
            a, b = owner[pairs[:, 0]], owner[pairs[:, 1]]
            links = np.unique(np.stack([a[a != b], b[a != b]], axis=1), axis=0)
    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(k, k))
    _, group_c = connected_components(graph, directed=False)
    group_area = np.bincount(group_c[panels], weights=area_c[panels], minlength=k) if len(panels) else np.zeros(k)
    pieces = len(np.unique(group_c[panels]))
    stray = float((total - group_area.max()) / total) if len(panels) else 1.0
    return Wholeness(charts=k, panels=int(len(panels)), specks=int(k - len(panels)), speck_share=speck_share,
                     pieces=int(pieces), stray_share=stray)


def wholeness_of_dms(mesh, reach: float = 0.03, min_share: float = 0.01) -> Wholeness:
    """:func:`wholeness` of a :class:`~diffgi.dms.DMSMesh` (its faces' charts)."""
    v = mesh.verts_v3.detach().cpu().numpy() if hasattr(mesh.verts_v3, "detach") else np.asarray(mesh.verts_v3)
    f = mesh.faces_f3.cpu().numpy() if hasattr(mesh.faces_f3, "cpu") else np.asarray(mesh.faces_f3)
    c = mesh.face_chart_f.cpu().numpy() if hasattr(mesh.face_chart_f, "cpu") else np.asarray(mesh.face_chart_f)
    return wholeness(v, f, c, reach, min_share)
