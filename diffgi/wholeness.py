"""How whole a garment generated without a pattern is: one piece of smooth cloth, or fragments and tangles.

A garment from a label or an image (:mod:`diffgi.free_pipelines`) has no pattern to judge it by (the plausibility
report, :mod:`diffgi.garment.quality`, compares a drape with its pattern), so what can go wrong is judged on the
surface itself, per chart (a connected component of the decoded TSDF: one panel of a whole garment):

- specks: charts of less than ``min_share`` of the surface's area (1%: the smallest panel of the design-space set,
  a cuff or a waistband, is more than that); their share of the area is ``speck_share``;
- pieces: the panels joined wherever two of them come within ``reach`` (3 cm) of each other along their
  boundaries (a seam: the decoder leaves seams open by a centimetre or two, more than a welder may close without
  joining neighbours), counted as groups; a garment is one piece, a fragmented sample many; ``stray_share``: the
  area of all charts outside the largest piece;
- folds: the share of edges between two faces whose normals are more than 90 degrees apart (cloth folded back on
  itself; the plausibility report's sharp folds, at most 3%);
- spread: the 95th over the 50th percentile of the face areas. A geometry image maps its canvas onto the cloth at
  one scale, so the faces of a smooth garment are all about the size of a pixel (at most 1.10 for nine in ten of
  the design-space test garments' own geometry images); a torn or stretched surface stretches some of them;
- layered: the share of vertices away from the charts' edges that lie within 6 mm of another chart, or of their
  own chart more than 5 cm away along the cloth (:func:`layered_share`): a tangle, a sheet folded through or onto
  itself (12-39% for the label samples of a half-trained DiT that look like tangles; at most 1.1% for the test
  garments).

A sample is *whole* (:attr:`Wholeness.whole`) when it is one piece with at most 2% of its area outside it, at most
3% of its edges folded, a spread of at most 1.5 and at most 5% of it layered. Of the 45 test garments' own geometry
images 96% are whole (98% are one piece); of the VAE's
reconstructions of them, finished as the free pipelines finish their samples (:mod:`diffgi.free_finish`), 73% (the
rest in two or more pieces: the decoder opens seams by more than 3 cm): about what a generator through this VAE can
reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from diffgi.garment.quality import fold_share
from diffgi.mesh import UVMesh

WHOLE_STRAY = 0.02
WHOLE_FOLDS = 0.03
WHOLE_SPREAD = 1.5
WHOLE_LAYERED = 0.05
LAYER_CONTACT, LAYER_BAND, LAYER_APART = 0.006, 0.03, 0.05  # metres (see layered_share)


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
        folds: the share of edges folded past 90 degrees.
        spread: the 95th over the 50th percentile of the face areas.
        layered: the share of vertices lying on another part of the cloth (:func:`layered_share`).
    """

    charts: int
    panels: int
    specks: int
    speck_share: float
    pieces: int
    stray_share: float
    folds: float
    spread: float
    layered: float

    @property
    def whole(self) -> bool:
        """One piece with at most :data:`WHOLE_STRAY` of the area outside it, at most :data:`WHOLE_FOLDS` of its edges
        folded, a spread of at most :data:`WHOLE_SPREAD` and at most :data:`WHOLE_LAYERED` of it layered: no
        :meth:`faults`."""
        return not self.faults()

    def faults(self) -> list[str]:
        """Which of the tests of :attr:`whole` fail, in words a designer reads (empty: whole)."""
        out = []
        if self.pieces > 1:
            out.append(f"in {self.pieces} pieces ({self.stray_share:.0%} of the cloth apart from the largest)")
        elif self.stray_share > WHOLE_STRAY:
            out.append(f"with scraps apart ({self.stray_share:.0%} of the cloth)")
        if self.layered > WHOLE_LAYERED:
            out.append(f"tangled ({self.layered:.0%} of the cloth lies on itself)")
        if self.folds > WHOLE_FOLDS:
            out.append(f"creased ({self.folds:.0%} of its edges folded back)")
        if not self.spread <= WHOLE_SPREAD:
            out.append(f"torn or stretched (face sizes spread {self.spread:.1f}x)")
        return out

    def to_dict(self) -> dict:
        """The measures as a JSON-ready dict, with ``whole``."""
        return {"charts": self.charts, "panels": self.panels, "specks": self.specks,
                "speck_share": self.speck_share, "pieces": self.pieces, "stray_share": self.stray_share,
                "folds": self.folds, "spread": self.spread, "layered": self.layered, "whole": self.whole}


def _boundary_vertices(faces_f3: np.ndarray) -> np.ndarray:
    """Indices of the vertices on edges used by one face only."""
    e = np.sort(np.concatenate([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]]), axis=1)
    keys, count = np.unique(e[:, 0].astype(np.int64) * (int(faces_f3.max()) + 1) + e[:, 1], return_counts=True)
    once = keys[count == 1]
    n = int(faces_f3.max()) + 1
    return np.unique(np.concatenate([once // n, once % n]))


def _chart_boundary_vertices(faces_f3: np.ndarray, chart_f: np.ndarray) -> np.ndarray:
    """Indices of the vertices on an edge used by one face of its chart (a welded seam is a boundary of both)."""
    e = np.sort(np.concatenate([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]]), axis=1)
    e = e.astype(np.int64)
    n, charts = int(faces_f3.max()) + 1, int(chart_f.max()) + 1
    key = (e[:, 0] * n + e[:, 1]) * charts + np.tile(chart_f, 3)
    uniq, count = np.unique(key, return_counts=True)
    once = uniq[count == 1] // charts
    return np.unique(np.concatenate([once // n, once % n]))


def area_spread(verts_v3: np.ndarray, faces_f3: np.ndarray) -> float:
    """The 95th over the 50th percentile of a mesh's face areas (``nan`` for a mesh of no area)."""
    tri = verts_v3[faces_f3]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    mid = float(np.percentile(area, 50))
    return float(np.percentile(area, 95) / mid) if mid > 0 else float("nan")


def layered_share(verts_v3: np.ndarray, faces_f3: np.ndarray, chart_f: np.ndarray, canvas_v2: np.ndarray | None,
                  contact: float = LAYER_CONTACT, band: float = LAYER_BAND, apart: float = LAYER_APART) -> float:
    """The share of vertices more than ``band`` metres from every chart boundary that lie within ``contact`` of a
    vertex of another chart, or of the same chart more than ``apart`` metres away along the cloth (the canvas
    distance at the texel scale, :func:`diffgi.free_finish.texel_scale`; ``canvas_v2`` ``(V, 2)`` per-vertex canvas
    coordinates, ``None``: other charts only). A sheet that folds through or onto itself has many; a garment only
    where pockets or collars lie on it."""
    from scipy.spatial import cKDTree

    used = np.unique(faces_f3)
    owner = np.full(len(verts_v3), -1, dtype=np.int64)
    owner[faces_f3.ravel()] = np.repeat(chart_f, 3)
    boundary = _chart_boundary_vertices(faces_f3, chart_f)
    if len(boundary):
        near = cKDTree(verts_v3[boundary]).query(verts_v3[used], distance_upper_bound=band)[0] < np.inf
        inner = used[~near]
    else:
        inner = used
    if not len(inner):
        return 0.0
    pairs = cKDTree(verts_v3[used]).query_pairs(contact, output_type="ndarray")
    hit = np.zeros(len(verts_v3), dtype=bool)
    if len(pairs):
        a, b = used[pairs[:, 0]], used[pairs[:, 1]]
        far = owner[a] != owner[b]
        if canvas_v2 is not None:
            e = np.sort(np.concatenate([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]]), axis=1)
            uv_len = np.linalg.norm(canvas_v2[e[:, 0]] - canvas_v2[e[:, 1]], axis=1)
            keep = uv_len > 0
            scale = float(np.median(np.linalg.norm(verts_v3[e[keep, 0]] - verts_v3[e[keep, 1]], axis=1)
                                    / uv_len[keep])) if keep.any() else 0.0
            far |= np.linalg.norm(canvas_v2[a] - canvas_v2[b], axis=1) * scale > apart
        hit[a[far]] = hit[b[far]] = True
    return float(hit[inner].mean())


def wholeness(verts_v3: np.ndarray, faces_f3: np.ndarray, chart_f: np.ndarray, canvas_v2: np.ndarray | None = None,
              reach: float = 0.03, min_share: float = 0.01) -> Wholeness:
    """Measure the wholeness of a surface whose faces belong to charts (welded or not).

    Args:
        verts_v3: ``(V, 3)`` positions (metres).
        faces_f3: ``(F, 3)`` triangles.
        chart_f: ``(F,)`` each face's chart (any integers).
        canvas_v2: ``(V, 2)`` each vertex's place on the geometry image's canvas (any unit), for
            :func:`layered_share` within a chart; ``None``: between charts only.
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
                     pieces=int(pieces), stray_share=stray, folds=fold_share(verts_v3, faces_f3),
                     spread=area_spread(verts_v3, faces_f3),
                     layered=layered_share(verts_v3, faces_f3, chart_f, canvas_v2))


def wholeness_of(mesh, reach: float = 0.03, min_share: float = 0.01) -> Wholeness:
    """:func:`wholeness` of a :class:`~diffgi.mesh.UVMesh` (its groups are the charts: what the free pipelines give,
    welded and finished) or of a :class:`~diffgi.dms.DMSMesh` (its faces' charts)."""
    if isinstance(mesh, UVMesh):
        canvas = None
        if mesh.has_uvs:  # one canvas place per vertex (a welded seam's vertex keeps one of its charts')
            canvas = np.zeros((len(mesh.verts_v3), 2))
            canvas[mesh.faces_f3.ravel()] = mesh.uvs_t2[mesh.face_uvs_f3.ravel()]
        return wholeness(mesh.verts_v3, mesh.faces_f3, mesh.face_groups_f, canvas, reach, min_share)
    v = mesh.verts_v3.detach().cpu().numpy().astype(np.float64)
    return wholeness(v, mesh.faces_f3.cpu().numpy(), mesh.face_chart_f.cpu().numpy(),
                     mesh.uv_v2.detach().cpu().numpy().astype(np.float64), reach, min_share)
