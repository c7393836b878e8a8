"""Mesh surgery behind :mod:`diffgi.seams`: a mesh seen through its UV nodes, boundary chains, face splits.

Each chart of a DMS mesh is a planar triangulation of its own UV nodes, and
every node has one 3D vertex. The helpers here find the boundary half-edges,
the chain of boundary nodes along a seam curve, match two chains' parameters,
split boundary triangles to insert the other side's parameters and rebuild
the welded mesh. They are internal to the seam welding and carry no API
promise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from diffgi.charts import Layout
from diffgi.dms import DMSMesh
from diffgi.mesh import UVMesh


@dataclass
class Nodes:
    """A mesh seen through its UV vertices: faces over nodes, one 3D vertex per node."""

    pos_p3: np.ndarray  # (P, 3) 3D vertices
    node_pos: np.ndarray  # (N,) vertex of each node
    faces_f3: np.ndarray  # (F, 3) faces over nodes
    xy_n2: np.ndarray  # (N, 2) GI pixels
    uv_n2: np.ndarray  # (N, 2) UVs written out
    chart_n: np.ndarray  # (N,)
    groups_f: np.ndarray
    group_names: list[str]
    resolution: int


def mesh_nodes(mesh: DMSMesh | UVMesh, layout: Layout | None, resolution: int | None) -> Nodes:
    if isinstance(mesh, DMSMesh):
        faces = mesh.faces_f3.detach().cpu().numpy().astype(np.int64)
        if len(faces) == 0:
            raise ValueError("the mesh is empty (no faces); nothing to weld - is the TSDF positive anywhere?")
        chart = mesh.chart_v.detach().cpu().numpy().astype(np.int64)
        if (chart < 0).all():
            raise ValueError("the mesh has no chart ids; extract it with the chart map: "
                             "extract(gi.tsdf, gi.position, gi.chart)")
        pos = mesh.verts_v3.detach().cpu().double().numpy()
        names = [c.name for c in layout.charts] if layout is not None else \
            [f"chart_{k}" for k in range(int(chart.max()) + 1)]
        if chart.max() >= len(names):
            raise ValueError(f"chart id {int(chart.max())} has no chart in the layout ({len(names)} charts)")
        fc = chart[faces[:, 0]]
        if (fc < 0).any():
            names = names + ["unassigned"]
        return Nodes(pos, np.arange(len(pos)), faces, mesh.xy_v2.detach().cpu().double().numpy(),
                      mesh.uv_v2.detach().cpu().double().numpy(), chart, np.where(fc < 0, len(names) - 1, fc),
                      names, mesh.resolution)
    if len(mesh.faces_f3) == 0:
        raise ValueError("the mesh is empty (no faces); nothing to weld")
    if not mesh.has_uvs or resolution is None:
        raise ValueError("a UVMesh needs canvas UVs (u = x / R, v = 1 - y / R, as DMSMesh.to_uvmesh writes) "
                         "and the GI resolution R: pass resolution=")
    fu = mesh.face_uvs_f3
    node_pos = np.full(len(mesh.uvs_t2), -1, dtype=np.int64)
    node_pos[fu.ravel()] = mesh.faces_f3.ravel()
    if (node_pos[fu] != mesh.faces_f3).any():
        raise ValueError("a UV vertex belongs to two 3D vertices; charts cannot be told apart")
    lookup = {c.name: k for k, c in enumerate(layout.charts)} if layout is not None else {}
    gchart = []
    for i, g in enumerate(mesh.group_names):
        if layout is None:  # the groups are the charts
            gchart.append(i)
        elif g in lookup:
            gchart.append(lookup[g])
        elif g.startswith("chart_") and g[6:].isdigit():
            gchart.append(int(g[6:]))
        else:
            raise ValueError(f"group '{g}' is not a chart of the layout ({', '.join(lookup)}); "
                             "groups must be the panels")
    chart = np.full(len(mesh.uvs_t2), -1, dtype=np.int64)
    chart[fu.ravel()] = np.repeat(np.asarray(gchart, np.int64)[mesh.face_groups_f], 3)
    uv = mesh.uvs_t2
    xy = np.stack([uv[:, 0] * resolution, (1.0 - uv[:, 1]) * resolution], axis=1)
    return Nodes(mesh.verts_v3.copy(), node_pos, fu.copy(), xy, uv.copy(), chart, mesh.face_groups_f.copy(),
                  list(mesh.group_names), resolution)


@dataclass
class Boundary:
    """Boundary half-edges (``3 f + c`` runs from corner ``c`` of face ``f`` to corner ``c + 1``)."""

    start: np.ndarray  # (3F,) start node of every half-edge
    end: np.ndarray
    nxt: np.ndarray  # (N,) next node along the boundary, -1 if none
    prv: np.ndarray
    half: np.ndarray  # (N,) boundary half-edge leaving the node


def boundary_of(faces_f3: np.ndarray, n: int) -> Boundary:
    start, end = faces_f3.ravel(), np.roll(faces_f3, -1, axis=1).ravel()
    _, inv, cnt = np.unique(np.minimum(start, end) * n + np.maximum(start, end), return_inverse=True,
                            return_counts=True)
    h = np.flatnonzero(cnt[inv] == 1)
    nxt, prv, half = np.full(n, -1), np.full(n, -1), np.full(n, -1)
    nxt[start[h]], prv[end[h]], half[start[h]] = end[h], start[h], h
    return Boundary(start, end, nxt, prv, half)


def project_onto(p_m2: np.ndarray, poly_k2: np.ndarray, t_k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameter and distance of the nearest point of a dense polyline to each point."""
    _, j = cKDTree(poly_k2).query(p_m2)
    best_t, best_d = np.zeros(len(p_m2)), np.full(len(p_m2), np.inf)
    for s in (np.clip(j - 1, 0, len(poly_k2) - 2), np.clip(j, 0, len(poly_k2) - 2)):
        a, ab = poly_k2[s], poly_k2[s + 1] - poly_k2[s]
        lam = np.clip(np.sum((p_m2 - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-30), 0.0, 1.0)
        d = np.linalg.norm(a + lam[:, None] * ab - p_m2, axis=1)
        better = d < best_d
        best_d, best_t = np.where(better, d, best_d), np.where(better, t_k[s] + lam * (t_k[s + 1] - t_k[s]), best_t)
    return best_t, best_d


@dataclass
class Chain:
    """Points along a boundary, in increasing seam parameter: ``f`` along half-edge ``h`` (``0``: its start node)."""

    h: np.ndarray  # (L,)
    f: np.ndarray  # (L,)
    t: np.ndarray  # (L,) 0 at the first point, 1 at the last
    forward: bool  # whether the chain runs along the boundary's direction


def lerp_boundary(values: np.ndarray, bnd: Boundary, h: np.ndarray, f: np.ndarray) -> np.ndarray:
    a, b = values[bnd.start[h]], values[bnd.end[h]]
    return a + np.asarray(f)[..., None] * (b - a)


def seam_chain(m: Nodes, bnd: Boundary, chart: int, xy_k2: np.ndarray, t_k: np.ndarray, tol: float) -> Chain | str:
    """The boundary of ``chart`` along a side's curve (``xy_k2`` at parameters ``t_k``), or why there is none.

    The boundary nodes within ``tol`` pixels of the curve form runs along the
    boundary; the run covering most of the curve is cut at its points nearest
    to the curve's ends (new points on boundary edges unless a node is there).
    """
    cand = np.flatnonzero((bnd.nxt >= 0) & (m.chart_n == chart))
    t_all, d_all = project_onto(m.xy_n2[cand], xy_k2, t_k)
    t_of = dict(zip(cand[d_all < tol].tolist(), t_all[d_all < tol].tolist(), strict=True))
    if len(t_of) < 2:
        return f"no boundary of chart {chart} lies within {tol} px of the seam"
    seen, runs = set(), []
    for s in t_of:
        if s in seen:
            continue
        v = s
        while bnd.prv[v] in t_of and bnd.prv[v] != s:
            v = int(bnd.prv[v])
        run = [v]
        while int(bnd.nxt[run[-1]]) in t_of and int(bnd.nxt[run[-1]]) not in seen | {v}:
            run.append(int(bnd.nxt[run[-1]]))
        seen.update(run)
        runs.append(np.array(run))
    span = [np.ptp([t_of[v] for v in r]) for r in runs]
    run = runs[int(np.argmax(span))].tolist()
    if max(span) < 0.5:
        return f"the boundary of chart {chart} follows only {100 * max(span):.0f}% of the seam"
    for _ in range(4):  # a few nodes more at both ends, so both seams meeting at a corner find one point there
        if bnd.nxt[run[-1]] not in run:
            run.append(int(bnd.nxt[run[-1]]))
        if bnd.prv[run[0]] >= 0 and bnd.prv[run[0]] not in run:
            run.insert(0, int(bnd.prv[run[0]]))
    run = np.array(run)
    a, ab = m.xy_n2[run[:-1]], m.xy_n2[run[1:]] - m.xy_n2[run[:-1]]
    seg = np.maximum(np.linalg.norm(ab, axis=1), 1e-12)
    ends = []
    for p in (xy_k2[0], xy_k2[-1]):  # nearest point of the run's polyline, snapped to a node within 1e-3 px
        lam = np.clip(np.sum((p - a) * ab, axis=1) / seg**2, 0.0, 1.0)
        i = int(np.argmin(np.linalg.norm(a + lam[:, None] * ab - p, axis=1)))
        lam_i = 0.0 if lam[i] * seg[i] < 1e-3 else 1.0 if (1 - lam[i]) * seg[i] < 1e-3 else float(lam[i])
        ends.append(i + lam_i)
    s0, s1 = ends
    if s0 == s1:
        return f"the seam's ends meet on chart {chart}"
    ks = np.arange(int(np.floor(min(s0, s1))) + 1, int(np.ceil(max(s0, s1))))
    s_pts = np.concatenate([[s0], ks if s0 < s1 else ks[::-1], [s1]])
    i = np.minimum(np.floor(s_pts).astype(np.int64), len(run) - 1)
    h, f = bnd.half[run[i]], s_pts - i
    xy = lerp_boundary(m.xy_n2, bnd, h, f)
    t = project_onto(xy, xy_k2, t_k)[0]
    t[0], t[-1] = 0.0, 1.0
    # keep the parameters that increase; the others follow the chain's arc length between kept ones
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    keep = [0]
    for k in range(1, len(t) - 1):
        if t[keep[-1]] < t[k] < 1.0:
            keep.append(k)
    keep.append(len(t) - 1)
    t = np.interp(arc, arc[keep], t[keep]) if arc[-1] > 0 else np.linspace(0.0, 1.0, len(t))
    return Chain(h, f, t, bool(s0 < s1))


def match_params(ta: np.ndarray, tb: np.ndarray, snap: float) -> list[tuple[int, int]]:
    """Pair two increasing parameter lists: ``(i, j)`` matches, ``(i, -1)``/``(-1, j)`` unmatched."""
    i = j = 0
    out = []
    while i < len(ta) or j < len(tb):
        if i < len(ta) and j < len(tb) and abs(ta[i] - tb[j]) <= snap \
                and not (i + 1 < len(ta) and abs(ta[i + 1] - tb[j]) < abs(ta[i] - tb[j])) \
                and not (j + 1 < len(tb) and abs(ta[i] - tb[j + 1]) < abs(ta[i] - tb[j])):
            out.append((i, j))
            i, j = i + 1, j + 1
        elif j >= len(tb) or (i < len(ta) and ta[i] < tb[j]):
            out.append((i, -1))
            i += 1
        else:
            out.append((-1, j))
            j += 1
    return out


class Builder:
    """Nodes and 3D vertices added to a :class:`Nodes`: points on boundary edges, face centroids."""

    def __init__(self, m: Nodes, bnd: Boundary) -> None:
        self.m, self.bnd = m, bnd
        self.pos, self.uv, self.chart, self.node_pos = [m.pos_p3], [m.uv_n2], [m.chart_n], [m.node_pos]
        self.n_nodes, self.n_pos = len(m.node_pos), len(m.pos_p3)
        self.on_edge: dict[tuple[int, float], int] = {}  # (half-edge, fraction) -> node
        self.blend_idx: list[np.ndarray] = []  # every added vertex as a blend of the original vertices
        self.blend_w: list[np.ndarray] = []

    def add(self, corners: np.ndarray, w: np.ndarray) -> int:
        """A new node and vertex at the blend ``w`` of the nodes ``corners``."""
        m = self.m
        self.blend_idx.append(m.node_pos[corners])
        self.blend_w.append(np.asarray(w, dtype=np.float64))
        self.pos.append(w @ m.pos_p3[m.node_pos[corners]][None])
        self.uv.append(w @ m.uv_n2[corners][None])
        self.chart.append(m.chart_n[corners[:1]])
        self.node_pos.append(np.array([self.n_pos]))
        self.n_nodes, self.n_pos = self.n_nodes + 1, self.n_pos + 1
        return self.n_nodes - 1

    def point(self, h: int, f: float) -> int:
        """The node at fraction ``f`` of boundary half-edge ``h``, made once."""
        if f <= 0.0:
            return int(self.bnd.start[h])
        key = (int(h), round(float(f), 12))
        if key not in self.on_edge:
            self.on_edge[key] = self.add(np.array([self.bnd.start[h], self.bnd.end[h]]), np.array([1 - f, f]))
        return self.on_edge[key]

    def insert(self, c: Chain, t: float) -> int:
        """The node of chain ``c`` at parameter ``t``, on the boundary edge between two of its points."""
        k = int(np.clip(np.searchsorted(c.t, t) - 1, 0, len(c.t) - 2))
        lam = float(np.clip((t - c.t[k]) / max(c.t[k + 1] - c.t[k], 1e-30), 0.0, 1.0))
        p, q, lam = (k, k + 1, lam) if c.forward else (k + 1, k, 1.0 - lam)  # p comes first along the boundary
        f_q = c.f[q] if c.h[q] == c.h[p] else 1.0
        return self.point(int(c.h[p]), c.f[p] + lam * (f_q - c.f[p]))


def blend_matrix(bld: Builder) -> csr_matrix:
    """``(P_all, P)``: every vertex (original, then added) as a blend of the original ``P`` vertices."""
    n = bld.m.pos_p3.shape[0]
    rows = [np.arange(n)] + [np.full(len(i), n + k) for k, i in enumerate(bld.blend_idx)]
    cols = [np.arange(n)] + bld.blend_idx
    vals = [np.ones(n)] + bld.blend_w
    return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n + len(bld.blend_idx), n))


def split_faces(m: Nodes, bld: Builder) -> tuple[np.ndarray, np.ndarray]:
    """Faces over nodes with the new nodes in their boundary edges, and their groups.

    A face with points on one edge becomes a fan from the opposite corner; one
    with points on several edges a fan around a new vertex at its centroid.
    """
    by_face: dict[int, dict[int, list]] = {}
    for (h, f), node in bld.on_edge.items():
        by_face.setdefault(h // 3, {}).setdefault(h % 3, []).append((f, node))
    keep = np.ones(len(m.faces_f3), dtype=bool)
    faces, groups = [m.faces_f3], [m.groups_f]
    for f, edges in by_face.items():
        keep[f] = False
        corners = m.faces_f3[f]
        loop = []
        for c in range(3):
            loop += [int(corners[c])] + [n for _, n in sorted(edges.get(c, []))]
        if len(edges) == 1:
            start = loop.index(int(corners[(next(iter(edges)) + 2) % 3]))
            loop = loop[start:] + loop[:start]
            new = [(loop[0], loop[k], loop[k + 1]) for k in range(1, len(loop) - 1)]
        else:
            centre = bld.add(corners, np.full(3, 1.0 / 3.0))
            new = [(centre, loop[k], loop[(k + 1) % len(loop)]) for k in range(len(loop))]
        faces.append(np.array(new, dtype=np.int64))
        groups.append(np.full(len(new), m.groups_f[f]))
    keep = np.concatenate([keep, np.ones(sum(len(f) for f in faces[1:]), dtype=bool)])
    return np.concatenate(faces)[keep], np.concatenate(groups)[keep]


def rebuild_mesh(pos_p3: np.ndarray, faces_f3: np.ndarray, face_uvs_f3: np.ndarray, uvs_t2: np.ndarray,
            groups_f: np.ndarray, names: list[str], pairs_k2: np.ndarray) -> tuple[UVMesh, dict]:
    """Merge the 3D vertices of each pair (transitively) at their mean; drop faces that collapse."""
    n = len(pos_p3)
    graph = coo_matrix((np.ones(len(pairs_k2)), (pairs_k2[:, 0], pairs_k2[:, 1])), shape=(n, n))
    k, label = connected_components(graph, directed=False)
    count = np.bincount(label, minlength=k).astype(np.float64)
    verts = np.stack([np.bincount(label, weights=pos_p3[:, d], minlength=k) for d in range(3)], axis=1)
    faces = label[faces_f3]
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])
    faces = faces[ok]
    a, b = faces.ravel(), np.roll(faces, -1, axis=1).ravel()
    _, inv, cnt = np.unique(np.minimum(a, b) * k + np.maximum(a, b), return_inverse=True, return_counts=True)
    _, dinv, dcnt = np.unique(a * k + b, return_inverse=True, return_counts=True)
    bad = (cnt[inv] > 2) | (dcnt[dinv] > 1)
    out = UVMesh(verts / count[:, None], faces, uvs_t2, face_uvs_f3[ok], groups_f[ok], list(names))
    return out, {"verts_after": k, "collapsed_faces": int((~ok).sum()), "nonmanifold_edges": int((cnt > 2).sum()),
                 "flipped_edges": int((dcnt > 1).sum()), "label": label, "bad": np.union1d(a[bad], b[bad])}


def chain_gaps(m: Nodes, bnd: Boundary, chains: list) -> np.ndarray:
    out = np.full((len(chains), 2), np.nan)
    pos_n3 = m.pos_p3[m.node_pos]
    for s_i, ch in enumerate(chains):
        if isinstance(ch, str):
            continue
        t = np.union1d(ch[0].t, ch[1].t)
        side = [lerp_boundary(pos_n3, bnd, c.h, c.f) for c in ch]
        side = [np.stack([np.interp(t, c.t, p[:, d]) for d in range(3)], axis=1) for c, p in zip(ch, side, strict=True)]
        d = np.linalg.norm(side[0] - side[1], axis=1)
        out[s_i] = d.mean(), d.max()
    return out
