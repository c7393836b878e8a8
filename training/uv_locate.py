"""Point location in a 2D triangulation (a panel's UV mesh): the containing triangle, or the nearest one."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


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
