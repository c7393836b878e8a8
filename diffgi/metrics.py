"""Geometric metrics of the paper's tables, on surface samples.

All metrics take a prediction and a reference (ground truth) and first map
both with the *reference's* normalisation (bounding-box centre, half its
largest extent), so the reference lies in ``[-1, 1]`` and a wrong scale in
the prediction is not normalised away.

- Chamfer distance (Omages): mean squared nearest distance both ways, summed;
  the tables report it x1e-3.
- F1 at ``tau = 0.01``, Hausdorff distance (the larger directed maximum).
- Boundary Chamfer: the same on points sampled on open-boundary edges only.
- EMD: mean distance of the optimal one-to-one matching of two equal-size
  point samples (1024 points by default, scipy's assignment solver).
- JSD: Jensen-Shannon divergence of the occupancy histograms of the samples
  in a ``28^3`` grid over the reference cube (reported x1e-3).
- NC: one minus the mean L1 distance of normal maps from four fixed views
  (:func:`normal_consistency`, rendered by :mod:`diffgi.render`).

Nearest neighbours use scipy's cKDTree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from diffgi.mesh import UVMesh

N_SAMPLES = 100_000


@dataclass(frozen=True)
class Normalisation:
    """``(p - center) / scale`` maps the reference into ``[-1, 1]``."""

    center: np.ndarray
    scale: float

    @classmethod
    def of(cls, points_n3: np.ndarray) -> Normalisation:
        """The normalisation of a point set (or a mesh's vertices)."""
        lo, hi = points_n3.min(axis=0), points_n3.max(axis=0)
        return cls((lo + hi) / 2, float(max((hi - lo).max() / 2, 1e-12)))

    def __call__(self, points_n3: np.ndarray) -> np.ndarray:
        return (points_n3 - self.center) / self.scale


def _check_mesh(verts_v3: np.ndarray, faces_f3: np.ndarray, name: str) -> None:
    if len(faces_f3) == 0:
        raise ValueError(f"{name}: the mesh has no faces; nothing to sample")
    if not np.isfinite(verts_v3).all():
        raise ValueError(f"{name}: the mesh has NaN or infinite vertices")


def sample_surface(
    verts_v3: np.ndarray, faces_f3: np.ndarray, n: int = N_SAMPLES, seed: int = 0
) -> np.ndarray:
    """``(n, 3)`` points uniform in area on a triangle mesh."""
    _check_mesh(verts_v3, faces_f3, "sample_surface")
    rng = np.random.default_rng(seed)
    tri = verts_v3[faces_f3]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if area.sum() <= 0:
        raise ValueError("sample_surface: the mesh has zero area")
    f = rng.choice(len(tri), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkc->nc", w, tri[f])


def boundary_edges(faces_f3: np.ndarray) -> np.ndarray:
    """``(E, 2)`` vertex pairs of the edges used by exactly one face (open boundary)."""
    e = np.concatenate([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]])
    e = np.sort(e, axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq[counts == 1]


def sample_boundary(verts_v3: np.ndarray, faces_f3: np.ndarray, n: int = N_SAMPLES, seed: int = 0) -> np.ndarray:
    """``(n, 3)`` points uniform in length on the open-boundary edges (empty if there are none)."""
    edges = boundary_edges(faces_f3)
    if len(edges) == 0:
        return np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    a, b = verts_v3[edges[:, 0]], verts_v3[edges[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    k = rng.choice(len(edges), size=n, p=length / length.sum())
    t = rng.random(n)[:, None]
    return a[k] + t * (b[k] - a[k])


def point_triangle_distance(p_n3: np.ndarray, tri_nk33: np.ndarray) -> np.ndarray:
    """Exact distance from each point to each of its ``k`` candidate triangles; ``(N, k)``."""
    p = p_n3[:, None, :]
    a, b, c = tri_nk33[:, :, 0], tri_nk33[:, :, 1], tri_nk33[:, :, 2]
    n = np.cross(b - a, c - a)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)
    d_plane = ((p - a) * n).sum(-1)
    q = p - d_plane[..., None] * n
    inside = np.ones(d_plane.shape, dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, q - u) * n).sum(-1) >= 0
    best = np.where(inside, np.abs(d_plane), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        t = np.clip(((p - u) * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-300), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (u + t[..., None] * e), axis=-1))
    return best


def point_to_surface(points_n3: np.ndarray, verts_v3: np.ndarray, faces_f3: np.ndarray) -> np.ndarray:
    """Exact distance from each point to a triangle mesh's surface.

    Candidates are the faces with the nearest centroids; a point is settled
    once its ``k``-th candidate centroid is farther than the best distance
    plus the largest centroid-to-corner radius, otherwise ``k`` grows.
    """
    _check_mesh(verts_v3, faces_f3, "point_to_surface")
    tri = verts_v3[faces_f3]
    centroid = tri.mean(axis=1)
    reach = np.linalg.norm(tri - centroid[:, None], axis=2).max()
    tree = cKDTree(centroid)
    best = np.full(len(points_n3), np.inf)
    todo = np.arange(len(points_n3))
    k = min(16, len(tri))
    while len(todo):
        cd, idx = tree.query(points_n3[todo], k=k, workers=-1)
        cd, idx = cd.reshape(len(todo), -1), idx.reshape(len(todo), -1)
        best[todo] = point_triangle_distance(points_n3[todo], tri[idx]).min(axis=1)
        if k == len(tri):
            break
        todo = todo[cd[:, -1] <= best[todo] + reach]
        k = min(4 * k, len(tri))
    return best


def surface_hausdorff(
    pred_verts: np.ndarray, pred_faces: np.ndarray, ref_verts: np.ndarray, ref_faces: np.ndarray,
    n: int = 20_000, seed: int = 0,
) -> float:
    """Hausdorff distance between two surfaces, in the reference's normalised units.

    Samples of each surface are measured exactly against the other surface
    (not against its samples), so sampling only limits where the maximum is
    looked for, not how far apart the points are.
    """
    norm = Normalisation.of(ref_verts)
    pv, rv = norm(pred_verts), norm(ref_verts)
    a = point_to_surface(sample_surface(pv, pred_faces, n, seed), rv, ref_faces)
    b = point_to_surface(sample_surface(rv, ref_faces, n, seed + 1), pv, pred_faces)
    return float(max(a.max(), b.max()))


def _nn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point of ``a`` to its nearest point of ``b``."""
    return cKDTree(b).query(a, workers=-1)[0]


def chamfer(pred_n3: np.ndarray, ref_n3: np.ndarray) -> float:
    """Mean squared nearest distance from each set to the other, summed."""
    return float(np.mean(_nn(pred_n3, ref_n3) ** 2) + np.mean(_nn(ref_n3, pred_n3) ** 2))


def hausdorff(pred_n3: np.ndarray, ref_n3: np.ndarray) -> float:
    """The larger of the two directed Hausdorff distances."""
    return float(max(_nn(pred_n3, ref_n3).max(), _nn(ref_n3, pred_n3).max()))


def f1_score(pred_n3: np.ndarray, ref_n3: np.ndarray, tau: float = 0.01) -> float:
    """Harmonic mean of precision and recall at distance ``tau``."""
    precision = float(np.mean(_nn(pred_n3, ref_n3) < tau))
    recall = float(np.mean(_nn(ref_n3, pred_n3) < tau))
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


def emd(pred_n3: np.ndarray, ref_n3: np.ndarray, n: int = 1024, seed: int = 0) -> float:
    """Earth mover's distance: mean matched distance of ``n``-point subsamples."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    rng = np.random.default_rng(seed)
    a = pred_n3[rng.choice(len(pred_n3), n, replace=len(pred_n3) < n)]
    b = ref_n3[rng.choice(len(ref_n3), n, replace=len(ref_n3) < n)]
    cost = cdist(a, b)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean())


def jsd(pred_n3: np.ndarray, ref_n3: np.ndarray, grid: int = 28) -> float:
    """Jensen-Shannon divergence (natural log) of voxel-occupancy histograms over ``[-1, 1]^3``."""
    edges = np.linspace(-1.0, 1.0, grid + 1)

    def hist(p):
        h, _ = np.histogramdd(np.clip(p, -1, 1), bins=(edges, edges, edges))
        return h.ravel() / max(h.sum(), 1)

    p, q = hist(pred_n3), hist(ref_n3)
    m = 0.5 * (p + q)

    def kl(x, y):
        nz = x > 0
        return float(np.sum(x[nz] * np.log(x[nz] / y[nz])))

    return 0.5 * kl(p, m) + 0.5 * kl(q, m)


def normal_consistency(
    pred_verts: np.ndarray, pred_faces: np.ndarray, ref_verts: np.ndarray, ref_faces: np.ndarray, size: int = 256
) -> float:
    """NC of a prediction against a reference: both normalised by the reference, four views."""
    import torch

    from diffgi.render import normal_consistency as nc
    from diffgi.render import render_normals

    _check_mesh(pred_verts, pred_faces, "prediction")
    _check_mesh(ref_verts, ref_faces, "reference")
    norm = Normalisation.of(ref_verts)
    with torch.no_grad():
        a = render_normals(torch.from_numpy(norm(pred_verts)), torch.from_numpy(np.asarray(pred_faces)), size)
        b = render_normals(torch.from_numpy(norm(ref_verts)), torch.from_numpy(np.asarray(ref_faces)), size)
    return nc(a, b)


@dataclass(frozen=True)
class MeshScores:
    """The per-sample metrics of one prediction against its reference."""

    cd: float
    f1: float
    hd: float
    bcd: float
    emd: float
    jsd: float
    n_verts: int

    def as_row(self) -> dict[str, float]:
        """The values in the units the paper's tables print."""
        return {"CD (1e-3)": self.cd * 1e3, "F1": self.f1, "HD": self.hd, "BCD": self.bcd,
                "EMD": self.emd, "JSD (1e-3)": self.jsd * 1e3, "#V": self.n_verts}


def compare_meshes(
    pred_verts: np.ndarray,
    pred_faces: np.ndarray,
    ref_verts: np.ndarray,
    ref_faces: np.ndarray,
    n: int = N_SAMPLES,
    seed: int = 0,
    with_emd: bool = True,
) -> MeshScores:
    """All metrics of a predicted mesh against a reference mesh.

    Raises:
        ValueError: an empty or non-finite mesh.
    """
    _check_mesh(pred_verts, pred_faces, "prediction")
    _check_mesh(ref_verts, ref_faces, "reference")
    norm = Normalisation.of(ref_verts)
    p = norm(sample_surface(pred_verts, pred_faces, n, seed))
    r = norm(sample_surface(ref_verts, ref_faces, n, seed + 1))
    pb = sample_boundary(pred_verts, pred_faces, n // 4, seed)
    rb = sample_boundary(ref_verts, ref_faces, n // 4, seed + 1)
    bcd = chamfer(norm(pb), norm(rb)) if len(pb) and len(rb) else float("nan")
    d_pr, d_rp = _nn(p, r), _nn(r, p)
    cd = float(np.mean(d_pr**2) + np.mean(d_rp**2))
    prec, rec = float(np.mean(d_pr < 0.01)), float(np.mean(d_rp < 0.01))
    f1 = 0.0 if prec + rec == 0 else 2 * prec * rec / (prec + rec)
    return MeshScores(
        cd=cd,
        f1=f1,
        hd=float(max(d_pr.max(), d_rp.max())),
        bcd=bcd,
        emd=emd(p, r, seed=seed) if with_emd else float("nan"),
        jsd=jsd(p, r),
        n_verts=len(pred_verts),
    )


def compare_uvmesh(pred: UVMesh, ref: UVMesh, **kwargs) -> MeshScores:
    """:func:`compare_meshes` for two :class:`~diffgi.mesh.UVMesh` objects."""
    return compare_meshes(pred.verts_v3, pred.faces_f3, ref.verts_v3, ref.faces_f3, **kwargs)
