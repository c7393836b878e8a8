"""Seams of a garment geometry image: matched seam curves, welding, seam gap, a differentiable seam loss.

A pattern seam sews a stretch of one panel edge to a stretch of another. On
the GI grid both stretches are curves on the zero level of their charts;
:func:`seam_curves` samples them at common arc-length parameters ``t``
(side B reversed when the seam says so, paired as :mod:`diffgi.garment.drape`
pairs them). A DMS mesh has an open boundary per chart: :func:`weld` finds
each side's chain of boundary vertices along its curve, parametrises it by
projection onto the curve, inserts on each side the parameters of the other
(splitting boundary triangles, so no T-junctions remain) and merges the
matched pairs into one vertex at their mean position. :func:`seam_gap`
measures the 3D distance between the sides, :func:`seam_loss` is its
differentiable counterpart on the position map, and :func:`weld_by_proximity`
merges near boundary vertices of garments that have no pattern.

Internally a mesh is seen through its UV vertices ("nodes"): each chart is a
planar triangulation of its own nodes and every node has one 3D vertex. A
welded seam is still a boundary of the node topology, so welding again finds
the same chains, sees their vertices already shared and changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from diffgi.charts import Layout
from diffgi.dms import DMSMesh
from diffgi.garment.curves import resample
from diffgi.garment.pattern import Pattern
from diffgi.mesh import UVMesh
from diffgi.seam_surgery import (
    Boundary,
    Builder,
    Chain,
    Nodes,
    blend_matrix,
    boundary_of,
    chain_gaps,
    lerp_boundary,
    match_params,
    mesh_nodes,
    rebuild_mesh,
    seam_chain,
    split_faces,
)


@dataclass(frozen=True)
class SeamCurve:
    """Both sides of one seam sampled at common parameters on the GI grid.

    Attributes:
        index: the seam's index in ``pattern.seams``.
        panel_a, panel_b: panel names of the two sides.
        edge_a, edge_b: their edge indices.
        chart_a, chart_b: their chart ids in the layout.
        t_n: ``(N,)`` common parameters, ``0..1`` along the sewn stretch.
        xy_a_n2, xy_b_n2: ``(N, 2)`` points of side A and B in GI pixels ``(x, y)``
            (pixel ``(i, j)`` has its centre at ``(j + 0.5, i + 0.5)``).
        resolution: the GI side ``R``.
    """

    index: int
    panel_a: str
    edge_a: int
    chart_a: int
    panel_b: str
    edge_b: int
    chart_b: int
    t_n: np.ndarray
    xy_a_n2: np.ndarray
    xy_b_n2: np.ndarray
    resolution: int


@dataclass(frozen=True)
class WeldReport:
    """What a weld did.

    Attributes:
        verts_before, verts_after: 3D vertex counts.
        inserted: vertices inserted on boundary edges (the other side's parameters, face centroids).
        merged: vertices removed by merging.
        welded: indices of the seams that were welded (empty for :func:`weld_by_proximity`).
        skipped: ``(seam index, reason)`` of seams that were not.
        collapsed_faces: faces dropped because merging joined two of their corners.
        nonmanifold_edges: edges in more than two faces after the weld (``0`` for a clean weld).
        flipped_edges: edges whose two faces run the same way (seams that join panels of opposite
            orientation, e.g. ``reverse=False`` between counter-clockwise panels).
        gap_before_mean_m, gap_before_max_m: per seam (pattern order), the :func:`seam_gap` of the
            input in metres, ``NaN`` for skipped seams (empty for :func:`weld_by_proximity`).
    """

    verts_before: int
    verts_after: int
    inserted: int
    merged: int
    welded: tuple[int, ...] = ()
    skipped: tuple[tuple[int, str], ...] = ()
    collapsed_faces: int = 0
    nonmanifold_edges: int = 0
    flipped_edges: int = 0
    gap_before_mean_m: tuple[float, ...] = ()
    gap_before_max_m: tuple[float, ...] = ()


def _chart_index(layout: Layout, name: str) -> int:
    names = [c.name for c in layout.charts]
    if name not in names:
        raise ValueError(f"panel '{name}' is not a chart of the layout (charts: {', '.join(names)}); "
                         "use the layout the geometry image was made with (gi.meta.layout)")
    return names.index(name)


def seam_curves(pattern: Pattern, layout: Layout, resolution: int, step_px: float = 1.0) -> list[SeamCurve]:
    """Matched samples of both sides of every seam, in GI pixels.

    Args:
        pattern: the garment pattern (cm).
        layout: its layout on the base canvas (``gi.meta.layout`` or
            :func:`~diffgi.garment.layout.pattern_layout`).
        resolution: GI side ``R``; base pixels are divided by ``layout.resolution / R``.
        step_px: largest spacing of the samples along the longer side, GI pixels.

    Returns:
        One :class:`SeamCurve` per seam, in the pattern's order.

    Raises:
        ValueError: a seam names an unknown panel or edge, a panel is not in the layout, or a bad step.
    """
    if not step_px > 0 or resolution < 2:
        raise ValueError(f"step_px must be > 0 and resolution >= 2, got {step_px} and {resolution}")
    names = pattern.panel_names
    scale = resolution / layout.resolution * layout.px_per_uv  # GI pixels per cm
    out = []
    for s_i, s in enumerate(pattern.seams):
        sides = []
        for pname, e, rng in ((s.panel_a, s.edge_a, s.range_a), (s.panel_b, s.edge_b, s.range_b)):
            if pname not in names:
                raise ValueError(f"seam {s_i} ({s.panel_a}:{s.edge_a} - {s.panel_b}:{s.edge_b}) names panel "
                                 f"'{pname}', which the pattern lacks (panels: {', '.join(names)})")
            panel = pattern.panel(pname)
            if not 0 <= e < len(panel.edges):
                raise ValueError(f"seam {s_i} names edge {e} of panel '{pname}', which has edges "
                                 f"0..{len(panel.edges) - 1}")
            fine = panel.edge_points(e, min(0.05, 0.05 / scale))
            length = float(np.linalg.norm(np.diff(fine, axis=0), axis=1).sum()) * abs(rng[1] - rng[0]) * scale
            sides.append((pname, e, rng, fine, length, _chart_index(layout, pname)))
        n = max(int(np.ceil(max(sides[0][4], sides[1][4]) / step_px)), 1)
        t = np.linspace(0.0, 1.0, n + 1)
        xy = []
        for k, (_, _, rng, fine, _, chart) in enumerate(sides):
            tk = t[::-1] if (k == 1 and s.reverse) else t
            uv = resample(fine, rng[0] + (rng[1] - rng[0]) * tk)
            xy.append(layout.uv_to_canvas(uv, np.full(len(uv), chart)) * (resolution / layout.resolution))
        out.append(SeamCurve(s_i, s.panel_a, s.edge_a, sides[0][5], s.panel_b, s.edge_b, sides[1][5], t,
                             xy[0], xy[1], resolution))
    return out


def _chains(m: Nodes, pattern: Pattern, layout: Layout, tol: float) -> tuple[Boundary, list]:
    """The boundary, and per seam its two chains or why they are not found."""
    bnd = boundary_of(m.faces_f3, len(m.chart_n))
    out: list[tuple[Chain, Chain] | str] = []
    for c in seam_curves(pattern, layout, m.resolution, step_px=0.2):
        a = seam_chain(m, bnd, c.chart_a, c.xy_a_n2, c.t_n, tol)
        b = seam_chain(m, bnd, c.chart_b, c.xy_b_n2, c.t_n, tol)
        if isinstance(a, str) or isinstance(b, str):
            out.append(f"side {'A' if isinstance(a, str) else 'B'}: {a if isinstance(a, str) else b}")
            continue
        # nodes whose vertex both sides already share (a welded seam) get one parameter
        va = np.where(a.f == 0, m.node_pos[bnd.start[a.h]], -1)
        vb = np.where(b.f == 0, m.node_pos[bnd.start[b.h]], -2)
        _, ia, ib = np.intersect1d(va, vb, return_indices=True)
        a.t[ia] = b.t[ib] = 0.5 * (a.t[ia] + b.t[ib])
        out.append((a, b))
    return bnd, out


@dataclass(frozen=True)
class WeldPlan:
    """A weld computed once for a mesh topology, applied to any positions of it.

    The welded positions are a fixed sparse blend of the input vertices (the
    topology, the inserted points' fractions and the merges depend on the
    canvas only), so garments that share a pattern and layout weld with one
    sparse product.

    Attributes:
        weights: ``(V_out, V_in)`` sparse blend from input to welded vertices.
        mesh: the welded mesh of the positions the plan was made from.
        report: what the weld did (its gaps are those of the planning positions).
    """

    weights: object
    mesh: UVMesh
    report: WeldReport
    _gap_state: tuple = ()

    def apply(self, verts_v3: np.ndarray) -> UVMesh:
        """The welded mesh for new ``(V_in, 3)`` positions of the same topology."""
        verts_v3 = np.asarray(verts_v3, dtype=np.float64)
        if verts_v3.shape != (self.weights.shape[1], 3):
            raise ValueError(f"expected ({self.weights.shape[1]}, 3) positions, got {verts_v3.shape}")
        return replace(self.mesh, verts_v3=np.asarray(self.weights @ verts_v3))

    def gaps(self, verts_v3: np.ndarray) -> np.ndarray:
        """``(S, 2)`` per-seam mean and largest gap (metres) before welding, for new positions."""
        m, bnd, chains = self._gap_state
        return chain_gaps(replace(m, pos_p3=np.asarray(verts_v3, dtype=np.float64)), bnd, chains)


def plan_weld(mesh: DMSMesh | UVMesh, pattern: Pattern, layout: Layout, resolution: int | None = None,
              tol_px: float = 1.0, snap_px: float = 0.1) -> WeldPlan:
    """Weld the panels of a DMS mesh along the pattern's seams into one connected mesh.

    For each seam, each side's chain of boundary vertices (same chart, within
    ``tol_px`` of the side's curve) runs between the boundary points nearest
    to the seam's two ends (a point is inserted there unless a vertex is), with
    parameters ``t`` by projection onto the curve, ``0`` and ``1`` at the ends.
    Seams that end at one panel corner thus end at one boundary point, and the
    corners of several seams merge into one vertex. Parameters of the two
    sides closer than ``snap_px`` are paired; every other one is inserted on
    the other side's boundary edge (its triangle split), so no T-junction is
    left. Each pair becomes one vertex at the mean position.

    Args:
        mesh: a :class:`~diffgi.dms.DMSMesh` extracted with chart ids, or a
            :class:`~diffgi.mesh.UVMesh` with canvas UVs and one group per
            panel (from :meth:`DMSMesh.to_uvmesh` or an earlier weld).
        pattern: the garment's pattern.
        layout: the GI's layout (``gi.meta.layout``).
        resolution: GI side ``R``, needed for a ``UVMesh``.
        tol_px: how far (GI pixels) boundary vertices may lie from a seam curve.
        snap_px: parameters of the two sides this close (GI pixels) share a vertex without insertion.

    Returns:
        The :class:`WeldPlan`; its ``mesh`` is the welded mesh: a detached mesh (for viewing and export; train with
        :func:`seam_loss`), positions in metres, each panel's own UVs kept per
        face corner (OBJ convention ``u = x / R``, ``v = 1 - y / R``), one group per panel.

    Raises:
        ValueError: an empty mesh, a mesh without chart ids, a seam naming an unknown panel or edge.
    """
    m = mesh_nodes(mesh, layout, resolution)
    bnd, chains = _chains(m, pattern, layout, tol_px)
    bld = Builder(m, bnd)
    pairs, welded, skipped = [], [], []
    for s_i, ch in enumerate(chains):
        if isinstance(ch, str):
            skipped.append((s_i, ch))
            continue
        a, b = ch
        length = max(np.linalg.norm(np.diff(lerp_boundary(m.xy_n2, bnd, c.h, c.f), axis=0), axis=1).sum() for c in ch)
        for i, j in match_params(a.t, b.t, snap_px / max(length, 1.0)):
            pairs.append((bld.point(a.h[i], a.f[i]) if i >= 0 else bld.insert(a, b.t[j]),
                          bld.point(b.h[j], b.f[j]) if j >= 0 else bld.insert(b, a.t[i])))
        welded.append(s_i)
    faces, groups = split_faces(m, bld)
    node_pos, pos = np.concatenate(bld.node_pos), np.concatenate(bld.pos)
    out, info = rebuild_mesh(pos, node_pos[faces], faces, np.concatenate(bld.uv), groups, m.group_names,
                        node_pos[np.array(pairs, dtype=np.int64).reshape(-1, 2)])
    gap = chain_gaps(m, bnd, chains)
    report = WeldReport(len(m.pos_p3), info["verts_after"], len(pos) - len(m.pos_p3),
                        len(pos) - info["verts_after"], tuple(welded), tuple(skipped), info["collapsed_faces"],
                        info["nonmanifold_edges"], info["flipped_edges"], tuple(gap[:, 0].tolist()),
                        tuple(gap[:, 1].tolist()))
    blend = blend_matrix(bld)
    label = info["label"]
    merge = csr_matrix((1.0 / np.bincount(label)[label], (label, np.arange(len(label)))),
                       shape=(info["verts_after"], len(label)))
    return WeldPlan((merge @ blend).tocsr(), out, report, (m, bnd, chains))


def weld(mesh: DMSMesh | UVMesh, pattern: Pattern, layout: Layout, resolution: int | None = None,
         tol_px: float = 1.0, snap_px: float = 0.1) -> tuple[UVMesh, WeldReport]:
    """Weld the panels along the pattern's seams: :func:`plan_weld`'s mesh and report (see there)."""
    plan = plan_weld(mesh, pattern, layout, resolution, tol_px, snap_px)
    return plan.mesh, plan.report


def seam_gap(mesh: DMSMesh | UVMesh, pattern: Pattern, layout: Layout, resolution: int | None = None,
             tol_px: float = 1.0) -> np.ndarray:
    """Per seam, the mean and largest 3D distance between its two sides (metres).

    Each side's boundary chain (as :func:`weld` finds it) is interpolated
    linearly at the union of both sides' vertex parameters; the mean is over
    those samples. Vertices the sides share (after :func:`weld`) get one
    parameter, so a welded seam measures exactly ``0``.

    Returns:
        ``(S, 2)`` float64 ``(mean, max)``; ``NaN`` for a seam whose chains are not found.

    Raises:
        ValueError: as :func:`weld`.
    """
    m = mesh_nodes(mesh, layout, resolution)
    return chain_gaps(m, *_chains(m, pattern, layout, tol_px))


def weld_by_proximity(mesh: DMSMesh | UVMesh, tolerance: float) -> tuple[UVMesh, WeldReport]:
    """Merge boundary vertices of different charts closer than ``tolerance`` metres (no pattern needed).

    For garments generated without a pattern (from a label or an image). The
    closest pairs merge first, and a merge that would join two vertices of the
    same chart is refused, so no triangle collapses, and merges that leave an
    edge in more than two faces, or two faces running the same way along an
    edge (a fold-over), are undone (a few rounds). Limits: no vertices are
    inserted, so where the two sides' vertices do not line up the seam keeps
    small gaps and T-junctions; a tolerance above the boundary vertex spacing
    can join neighbours along a seam in a zigzag; boundaries of one chart that
    touch (a fold, a dart) are never joined; what is left after the rounds is
    counted in ``nonmanifold_edges`` and ``flipped_edges``.

    Args:
        mesh: a DMS mesh with chart ids, or a :class:`~diffgi.mesh.UVMesh` whose groups are the charts.
        tolerance: largest 3D distance (metres) between merged vertices.

    Returns:
        ``(mesh, report)``, as :func:`weld`.

    Raises:
        ValueError: an empty mesh, a mesh without chart ids, a negative tolerance.
    """
    if not tolerance >= 0:
        raise ValueError(f"tolerance must be >= 0 metres, got {tolerance}")
    m = mesh_nodes(mesh, None, mesh.resolution if isinstance(mesh, DMSMesh) else 1)
    faces_p = m.node_pos[m.faces_f3]
    vchart = np.full(len(m.pos_p3), -1, dtype=np.int64)
    vchart[m.node_pos] = m.chart_n
    bnd = np.flatnonzero(boundary_of(faces_p, len(m.pos_p3)).nxt >= 0)
    pairs = cKDTree(m.pos_p3[bnd]).query_pairs(tolerance, output_type="ndarray")
    pairs = bnd[pairs[vchart[bnd[pairs[:, 0]]] != vchart[bnd[pairs[:, 1]]]]] if len(pairs) else pairs
    order = np.argsort(np.linalg.norm(m.pos_p3[pairs[:, 0]] - m.pos_p3[pairs[:, 1]], axis=1), kind="stable")
    root = np.arange(len(m.pos_p3))
    charts = {int(v): {int(vchart[v])} for v in bnd}

    def find(v: int) -> int:
        while root[v] != v:
            root[v] = root[root[v]]
            v = root[v]
        return v

    kept = []
    for i, j in pairs[order].tolist():
        ri, rj = find(i), find(j)
        if ri != rj and not charts[ri] & charts[rj]:
            root[rj] = ri
            charts[ri] |= charts.pop(rj)
            kept.append((i, j))
    kept = np.array(kept, dtype=np.int64).reshape(-1, 2)
    for _ in range(4):  # undo the merges at edges in more than two faces or run the same way twice
        out, info = rebuild_mesh(m.pos_p3, faces_p, m.faces_f3, m.uv_n2, m.groups_f, m.group_names, kept)
        undo = np.isin(info["label"][kept[:, 0]], info["bad"])
        if not undo.any():
            break
        kept = kept[~undo]
    return out, WeldReport(len(m.pos_p3), info["verts_after"], 0, len(m.pos_p3) - info["verts_after"],
                           collapsed_faces=info["collapsed_faces"], nonmanifold_edges=info["nonmanifold_edges"],
                           flipped_edges=info["flipped_edges"])


def seam_loss(position_b3rr: torch.Tensor, curves: list[SeamCurve]) -> torch.Tensor:
    """Mean squared 3D distance between the two sides of the seams, sampled on the position maps.

    Both sides' points are looked up bilinearly (``grid_sample``,
    ``align_corners=False``: GI pixel ``x`` maps to ``2 x / R - 1``), so the
    gradient reaches the position map; every sample point counts once, so long
    seams weigh more.

    Args:
        position_b3rr: ``(B, 3, R, R)`` position maps (metres, or normalised units).
        curves: from :func:`seam_curves` at resolution ``R``.

    Returns:
        Scalar tensor, units squared (``0`` with a gradient when there are no curves).

    Raises:
        ValueError: a wrong shape, or curves of another resolution.
    """
    if position_b3rr.dim() != 4 or position_b3rr.shape[1] != 3 or position_b3rr.shape[2] != position_b3rr.shape[3]:
        raise ValueError(f"position must have shape (B, 3, R, R), got {tuple(position_b3rr.shape)}")
    r = position_b3rr.shape[-1]
    if not curves:
        return position_b3rr.sum() * 0.0
    if any(c.resolution != r for c in curves):
        raise ValueError(f"the seam curves are for resolution {curves[0].resolution}, the position map is {r}; "
                         f"call seam_curves(pattern, layout, {r})")
    xy = np.concatenate([np.concatenate([c.xy_a_n2 for c in curves]), np.concatenate([c.xy_b_n2 for c in curves])])
    grid = torch.as_tensor(2.0 * xy / r - 1.0, dtype=position_b3rr.dtype, device=position_b3rr.device)
    grid = grid[None, None].expand(position_b3rr.shape[0], 1, -1, 2)  # (B, 1, 2N, 2)
    p = torch.nn.functional.grid_sample(position_b3rr, grid, mode="bilinear", padding_mode="border",
                                        align_corners=False)[:, :, 0]  # (B, 3, 2N)
    a, b = p.chunk(2, dim=2)
    return ((a - b) ** 2).sum(dim=1).mean()
