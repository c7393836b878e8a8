"""Learned drapes against physics drapes, matched at the same pattern point.

Both meshes carry pattern-centimetre UVs per panel (one group per panel, the
group named as the panel), so a point of the pattern has a position on each
drape. :func:`vertex_error` measures, for every vertex of the learned drape,
how far it lies from the physics drape's position of the same pattern point:
a correspondence error, stricter than Chamfer (a garment slid along itself
scores badly here and well in CD). :func:`seam_gap_after` checks the sewn
edges of a (welded) mesh, :func:`score_drape` gathers one garment's row and
:func:`evaluate_drape` the means over a dataset split
(``python -m training.evaluate --task drape``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from diffgi import metrics
from diffgi.mesh import UVMesh

COLUMNS = ("vertex error (cm)", "p95 vertex error (cm)", "CD (1e-3)", "HD", "BCD", "seam gap before (mm)",
           "seam gap after (mm)", "latency (ms)")
TARGETS = {"vertex error (cm)": 1.5, "seam gap after (mm)": 0.0}  # at most


def _closest_on_triangles(p_nk2: np.ndarray, tri_nk32: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """2D distance from points to triangles and barycentric weights of the closest points; ``(N,k)``, ``(N,k,3)``."""
    a, b, c = tri_nk32[..., 0, :], tri_nk32[..., 1, :], tri_nk32[..., 2, :]
    v0, v1, v2 = b - a, c - a, p_nk2 - a
    d00, d01, d11 = (v0 * v0).sum(-1), (v0 * v1).sum(-1), (v1 * v1).sum(-1)
    d20, d21 = (v2 * v0).sum(-1), (v2 * v1).sum(-1)
    den = d00 * d11 - d01 * d01
    ok = np.abs(den) > 1e-20 * np.maximum(d00 * d11, 1e-300)  # degenerate triangles: only their edges count
    safe = np.where(ok, den, 1.0)
    wb, wc = (d11 * d20 - d01 * d21) / safe, (d00 * d21 - d01 * d20) / safe
    w = np.stack([1 - wb - wc, wb, wc], -1)
    inside = ok & (w.min(-1) >= -1e-12)
    dist = np.where(inside, 0.0, np.inf)
    weights = np.where(inside[..., None], np.clip(w, 0, None), 0.0)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        u, e = tri_nk32[..., i, :], tri_nk32[..., j, :] - tri_nk32[..., i, :]
        t = np.clip(((p_nk2 - u) * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-300), 0, 1)
        d = np.linalg.norm(p_nk2 - (u + t[..., None] * e), axis=-1)
        better = d < dist
        dist = np.where(better, d, dist)
        wt = np.zeros(weights.shape)
        wt[..., i], wt[..., j] = 1 - t, t
        weights = np.where(better[..., None], wt, weights)
    return dist, weights / weights.sum(-1, keepdims=True)


def locate(points_p2: np.ndarray, tri_f32: np.ndarray, k: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triangle of a 2D triangulation containing each point, or nearest to it.

    Candidates are the triangles of the ``k`` nearest centroids (cKDTree); each is tested exactly
    (barycentric). A point inside none of them is settled once its ``k``-th candidate centroid is
    farther than its best distance plus the largest centroid-to-corner radius, otherwise ``k`` grows.

    Returns:
        ``(face_p, weights_p3, distance_p)``: the triangle, the barycentric weights of the point
        (of its closest point on the triangle when outside every triangle) and that 2D distance
        (``0`` inside).
    """
    if len(tri_f32) == 0:
        raise ValueError("locate: no triangles to look the points up in")
    centroid = tri_f32.mean(axis=1)
    reach = float(np.linalg.norm(tri_f32 - centroid[:, None], axis=2).max())
    tree = cKDTree(centroid)
    face, weights = np.zeros(len(points_p2), np.int64), np.zeros((len(points_p2), 3))
    best = np.full(len(points_p2), np.inf)
    todo, k = np.arange(len(points_p2)), min(k, len(tri_f32))
    while len(todo):
        cd, idx = tree.query(points_p2[todo], k=k)
        cd, idx = cd.reshape(len(todo), -1), idx.reshape(len(todo), -1)
        d, w = _closest_on_triangles(points_p2[todo, None, :], tri_f32[idx])
        j = d.argmin(axis=1)
        rows = np.arange(len(todo))
        better = d[rows, j] < best[todo]
        sel = todo[better]
        face[sel], weights[sel], best[sel] = idx[rows, j][better], w[rows, j][better], d[rows, j][better]
        if k == len(tri_f32):
            break
        todo = todo[(best[todo] > 0) & (cd[:, -1] <= best[todo] + reach)]
        k = min(4 * k, len(tri_f32))
    return face, weights, best


def _corners(mesh: UVMesh, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct (vertex, UV) corners of a mesh: vertex ids, UV ids and group ids."""
    if not mesh.has_uvs:
        raise ValueError(f"{name}: the mesh has no UVs; pattern-cm UVs per panel are needed to match points")
    pairs = np.stack([mesh.faces_f3.ravel(), mesh.face_uvs_f3.ravel(), np.repeat(mesh.face_groups_f, 3)], 1)
    v, t, g = np.unique(pairs, axis=0).T
    return v, t, g


def vertex_error(learned: UVMesh, physics: UVMesh) -> np.ndarray:
    """Per learned vertex, the 3D distance (metres) to the physics drape at the same pattern point.

    Each face corner of ``learned`` gives a pattern point: its UV (pattern cm) on its panel (its
    group's name). The physics triangle of the same panel containing that UV (barycentric lookup;
    a point outside every triangle, on the outline, takes the nearest triangle's closest point)
    gives the physics position by barycentric interpolation. A vertex shared by several panels
    (a welded seam) has one UV per panel; the distances of its occurrences are averaged.

    Args:
        learned: the learned drape (metres, pattern-cm UVs, one group per panel).
        physics: the reference drape, same conventions and panel names.

    Returns:
        ``(V,)`` float64 metres, one per vertex of ``learned`` (``NaN`` for a vertex in no face).

    Raises:
        ValueError: a mesh without UVs, or a learned panel the physics drape lacks.
    """
    v, t, g = _corners(learned, "learned drape")
    if not physics.has_uvs:
        raise ValueError("physics drape: the mesh has no UVs; pattern-cm UVs per panel are needed to match points")
    total, count = np.zeros(len(learned.verts_v3)), np.zeros(len(learned.verts_v3))
    for gi in np.unique(g):
        name = learned.group_names[gi]
        if name not in physics.group_names:
            raise ValueError(f"panel {name!r} of the learned drape is not a group of the physics drape "
                             f"(groups: {', '.join(physics.group_names)})")
        faces = np.flatnonzero(physics.face_groups_f == physics.group_names.index(name))
        if len(faces) == 0:
            raise ValueError(f"panel {name!r} has no faces in the physics drape")
        sel = g == gi
        f, w, _ = locate(learned.uvs_t2[t[sel]], physics.uvs_t2[physics.face_uvs_f3[faces]])
        pos = np.einsum("pk,pkc->pc", w, physics.verts_v3[physics.faces_f3[faces[f]]])
        d = np.linalg.norm(learned.verts_v3[v[sel]] - pos, axis=1)
        np.add.at(total, v[sel], d)
        np.add.at(count, v[sel], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def _project(p_n2: np.ndarray, line_m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points to a polyline and the arc-length fraction of their closest points; ``(N,)`` each."""
    a, seg = line_m2[:-1], np.diff(line_m2, axis=0)
    length = np.linalg.norm(seg, axis=1)
    s0 = np.concatenate([[0.0], np.cumsum(length)])
    p = p_n2[:, None, :]  # (n, 1, 2)
    lam = np.clip(((p - a) * seg).sum(-1) / np.maximum((seg * seg).sum(-1), 1e-300), 0, 1)  # (n, m)
    d = np.linalg.norm(p - (a + lam[..., None] * seg), axis=-1)
    j = d.argmin(axis=1)
    rows = np.arange(len(p_n2))
    return d[rows, j], (s0[j] + lam[rows, j] * length[j]) / max(s0[-1], 1e-12)


def _side_nodes(mesh: UVMesh, group: int, panel, edge: int, rng: tuple[float, float], tol_cm: float):
    """Outline vertices of one panel on a sewn stretch: vertex ids and parameters ``t`` (0..1 along the stretch).

    An outline vertex belongs to the drawn edge it is nearest to (both at a shared corner) and
    to the stretch if within ``tol_cm`` of it.
    """
    sel = mesh.face_groups_f == group
    fu, fv = mesh.face_uvs_f3[sel], mesh.faces_f3[sel]
    e = np.sort(np.concatenate([fu[:, [0, 1]], fu[:, [1, 2]], fu[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    nodes = np.unique(uniq[counts == 1])  # UV ids on the panel's outline (its UV topology's boundary)
    vert_of_uv = np.zeros(len(mesh.uvs_t2), np.int64)
    vert_of_uv[fu.ravel()] = fv.ravel()
    uv = mesh.uvs_t2[nodes]
    dist = np.stack([_project(uv, panel.edge_points(k, 0.1))[0] for k in range(len(panel.edges))], 1)
    d, frac = _project(uv, panel.edge_points(edge, 0.1))
    lo, hi = min(rng), max(rng)
    keep = (d <= tol_cm) & (d <= dist.min(axis=1) + 1e-9) & (frac >= lo - 1e-9) & (frac <= hi + 1e-9)
    t = (frac[keep] - rng[0]) / (rng[1] - rng[0]) if rng[1] != rng[0] else np.zeros(int(keep.sum()))
    return vert_of_uv[nodes[keep]], t


def seam_gap_after(mesh: UVMesh, pattern, tol_cm: float = 0.05) -> np.ndarray:
    """Per seam, the largest 3D distance (metres) between its two sides in a mesh with pattern-cm UVs.

    Each side is the outline of its panel (boundary edges of the panel's UV triangulation, so a
    welded seam still has two sides) within ``tol_cm`` of the sewn stretch of the drawn edge and
    nearer to that edge than to the panel's other edges (not the next edge's first vertices); each
    outline vertex gets the parameter ``t`` of its projection onto the stretch (side B reversed
    when the seam says so). A vertex of one side that the other side also uses (welded) measures
    ``0``; any other measures its distance to the other side's chain interpolated at its ``t``.
    So a welded seam is exactly ``0`` and an open one measures how far its sides are apart.

    Returns:
        ``(S,)`` float64 metres in the pattern's seam order, ``NaN`` for a seam with an empty side.

    Raises:
        ValueError: a mesh without UVs or a seam whose panel is not a group of the mesh.
    """
    _corners(mesh, "mesh")
    out = np.full(len(pattern.seams), np.nan)
    for s_i, s in enumerate(pattern.seams):
        sides = []
        for k, (name, edge, rng) in enumerate(((s.panel_a, s.edge_a, s.range_a), (s.panel_b, s.edge_b, s.range_b))):
            if name not in mesh.group_names:
                raise ValueError(f"seam {s_i} sews panel {name!r}, which is not a group of the mesh "
                                 f"(groups: {', '.join(mesh.group_names)})")
            vid, t = _side_nodes(mesh, mesh.group_names.index(name), pattern.panel(name), edge, rng, tol_cm)
            sides.append((vid, 1 - t if k == 1 and s.reverse else t))
        if min(len(sides[0][0]), len(sides[1][0])) == 0:
            continue
        worst = 0.0
        for (va, ta), (vb, tb) in (sides, sides[::-1]):
            order = np.argsort(tb)
            chain = np.stack([np.interp(ta, tb[order], mesh.verts_v3[vb[order], c]) for c in range(3)], 1)
            d = np.where(np.isin(va, vb), 0.0, np.linalg.norm(mesh.verts_v3[va] - chain, axis=1))
            worst = max(worst, float(d.max()))
        out[s_i] = worst
    return out


def score_drape(result, physics_mesh: UVMesh, pattern, samples: int = 100_000, seed: int = 0) -> dict[str, float]:
    """One garment's row: a :class:`~diffgi.pipeline.GarmentResult` against its physics drape.

    Returns (see :data:`COLUMNS`): the mean and 95th percentile of :func:`vertex_error` (cm); CD
    (x1e-3), HD and BCD of :func:`diffgi.metrics.compare_meshes` on ``samples`` surface points,
    both meshes normalised by the physics drape's box (half its largest extent = 1); the largest
    seam gap before welding (``result.seam_gap``, mm) and after (:func:`seam_gap_after` on
    ``result.mesh``, mm, tolerance a tenth of a GI pixel); the drape's wall time (ms,
    ``result.timings["total"]``). Gaps are ``NaN`` for a pattern without seams.
    """
    err = vertex_error(result.mesh, physics_mesh)
    err = err[np.isfinite(err)]
    m = result.mesh
    s = metrics.compare_meshes(m.verts_v3, m.faces_f3, physics_mesh.verts_v3, physics_mesh.faces_f3, n=samples,
                               seed=seed, with_emd=False)
    tol = 0.05
    if result.layout is not None:  # a tenth of a GI pixel, in pattern cm
        tol = 0.1 * result.layout.resolution / (result.gi.resolution * result.layout.px_per_uv)
    before = np.asarray(result.seam_gap, dtype=float)
    after = seam_gap_after(m, pattern, tol) if pattern.seams else np.zeros(0)

    def largest(x: np.ndarray) -> float:
        return float(np.nanmax(x)) * 1e3 if len(x) and np.isfinite(x).any() else math.nan

    return {"vertex error (cm)": float(err.mean()) * 100, "p95 vertex error (cm)": float(np.percentile(err, 95)) * 100,
            "CD (1e-3)": s.cd * 1e3, "HD": s.hd, "BCD": s.bcd, "seam gap before (mm)": largest(before),
            "seam gap after (mm)": largest(after), "latency (ms)": result.timings.get("total", math.nan) * 1e3}


def held_out(data: str | Path, split: str = "test", limit: int = 0) -> list[tuple[Path, str]]:
    """The garment folders (with ``pattern.json`` and ``drape.obj``) of a split and their families.

    Raises:
        FileNotFoundError: no dataset there, or a garment without its pattern or drape.
        ValueError: an unknown or empty split.
    """
    import json

    from training.data import garment_folder, read_split

    read_split(data, split)  # checks the manifest and the split name
    root = Path(data)
    entries = [e for e in json.loads((root / "manifest.json").read_text())["garments"]
               if e.get("status") == "done" and (split == "all" or e.get("split") == split)]
    pairs = [(garment_folder(root, e), e.get("family", "garment")) for e in entries][: limit or None]
    if not pairs:
        raise ValueError(f"{data}: the {split!r} split has no garments")
    for folder, _ in pairs:
        for name in ("pattern.json", "drape.obj"):
            if not (folder / name).is_file():
                raise FileNotFoundError(f"{folder}: no {name}; drape evaluation needs a dataset made with patterns")
    return pairs


def evaluate_drape(pipeline: str | Path, data: str | Path, split: str = "test", limit: int = 0, seed: int = 0,
                   steps: int | None = None, samples: int = 100_000,
                   progress: bool = True) -> tuple[dict[str, float], list[dict[str, float]]]:
    """Drape every garment of a split with a pipeline folder; the means and the per-garment rows.

    Garment ``i`` uses noise seed ``seed + i``. One drape of a template pattern runs first, untimed,
    so the latency is that of a warm pipeline (it still includes the mesh plan of each new pattern).

    Raises:
        FileNotFoundError: no pipeline or dataset there.
        ValueError: an empty split, or a pipeline of another kind.
    """
    from tqdm import tqdm

    from diffgi.garment import templates
    from diffgi.garment.io.native import load_pattern
    from diffgi.obj_io import read_obj
    from diffgi.pipeline import DrapePipeline
    from training.recon import mean_scores

    pipe = DrapePipeline.from_pretrained(pipeline)
    garments = held_out(data, split, limit)
    pipe(templates.make("skirt"), seed=seed, steps=steps)  # warm-up
    rows = []
    for i, (folder, _) in enumerate(tqdm(garments, desc=f"drape {split}", unit="garment", disable=not progress)):
        pattern = load_pattern(folder / "pattern.json")
        result = pipe(pattern, seed=seed + i, steps=steps)
        rows.append({**score_drape(result, read_obj(folder / "drape.obj"), pattern, samples, seed), "empty": 0.0})
    means = mean_scores(rows)
    return {**means, "garments": float(len(rows))}, rows
