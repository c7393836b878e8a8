"""Keep a garment outside the mannequin: a signed distance to the body surface and a push-out.

:class:`BodyCollider` spreads ``samples`` points uniformly over a closed body
mesh (outward-wound faces, as :func:`diffgi.garment.body.mannequin` makes
them) and keeps them in a KD-tree (pykdtree: 2-3x faster than SciPy's for
these queries, the same nearest samples; `benchmarks/bench_collide.py`) with
their face normals. A query point's signed distance is its offset from the
nearest sample along that sample's normal: negative inside. That is exact for a convex body and right for the
mannequin except within about one sample spacing (``sqrt(area / samples)``,
4 mm for the default body at 100K samples) of a crease such as the armpits.

:meth:`BodyCollider.push_out` moves every vertex closer than ``clearance`` (or
inside) along the normal to ``clearance`` outside: the learned drape's
counterpart of a cloth engine's collision response, run after sampling.
"""

from __future__ import annotations

import numpy as np

from diffgi.mesh import UVMesh


class BodyCollider:
    """Signed distances to, and push-out from, a closed body surface (metres)."""

    def __init__(self, body: UVMesh, samples: int = 100_000, seed: int = 0) -> None:
        """Sample the body.

        Args:
            body: a closed mesh with outward-wound faces (metres).
            samples: surface samples (more: finer near creases, slower to build).
            seed: seed of the sampling.

        Raises:
            ValueError: a body without faces, or ``samples < 1``.
        """
        import trimesh
        from pykdtree.kdtree import KDTree

        if len(body.faces_f3) == 0:
            raise ValueError("the body mesh has no faces")
        if samples < 1:
            raise ValueError(f"samples must be at least 1, got {samples}")
        tm = trimesh.Trimesh(body.verts_v3, body.faces_f3, process=False)
        surface_s3, face_s = trimesh.sample.sample_surface(tm, samples, seed=seed)
        self.points_s3 = np.ascontiguousarray(surface_s3, dtype=np.float64)
        self.normals_s3 = np.asarray(tm.face_normals[face_s], dtype=np.float64)
        self._tree = KDTree(self.points_s3)

    def _nearest(self, points_p3: np.ndarray) -> np.ndarray:
        """``(P,)`` index of the body sample nearest each of ``(P, 3)`` float64 points."""
        if len(points_p3) == 0:
            return np.zeros(0, dtype=np.int64)
        _, nearest = self._tree.query(np.ascontiguousarray(points_p3, dtype=np.float64), k=1)
        return nearest.astype(np.int64)

    def signed_distance(self, points_p3: np.ndarray) -> np.ndarray:
        """``(P,)`` signed distance (metres, negative inside) of ``(P, 3)`` points.

        Raises:
            ValueError: points not of shape ``(P, 3)``.
        """
        points_p3 = np.asarray(points_p3, dtype=np.float64)
        if points_p3.ndim != 2 or points_p3.shape[1] != 3:
            raise ValueError(f"points must be (P, 3), got {points_p3.shape}")
        nearest = self._nearest(points_p3)
        offset_p3 = points_p3 - self.points_s3[nearest]
        return np.einsum("pi,pi->p", offset_p3, self.normals_s3[nearest])

    def inside(self, points_p3: np.ndarray) -> np.ndarray:
        """``(P,)`` bool: which points lie inside the body."""
        return self.signed_distance(points_p3) < 0.0

    def push_out(self, points_p3: np.ndarray, clearance: float = 0.003,
                 passes: int = 3) -> tuple[np.ndarray, np.ndarray]:
        """Move points that are inside or closer than ``clearance`` (metres) out to ``clearance``.

        Each such point moves along the normal of its nearest body sample by
        ``clearance - signed_distance``. A point deep inside can land inside
        another part of the body (the tangent plane of a curved surface), so
        ``passes - 1`` more passes look again at the points that moved.

        Returns:
            ``(points_p3, moved_p)``: the new points (a copy) and which moved.

        Raises:
            ValueError: points not of shape ``(P, 3)``, a negative clearance or ``passes < 1``.
        """
        if clearance < 0:
            raise ValueError(f"clearance must be >= 0 metres, got {clearance}")
        if passes < 1:
            raise ValueError(f"passes must be at least 1, got {passes}")
        points_p3 = np.array(points_p3, dtype=np.float64)
        if points_p3.ndim != 2 or points_p3.shape[1] != 3:
            raise ValueError(f"points must be (P, 3), got {points_p3.shape}")
        moved_p = np.zeros(len(points_p3), dtype=bool)
        look = np.arange(len(points_p3))
        for _ in range(passes):
            nearest = self._nearest(points_p3[look])
            normal_k3 = self.normals_s3[nearest]
            depth_k = np.einsum("ki,ki->k", points_p3[look] - self.points_s3[nearest], normal_k3)
            hit = depth_k < clearance
            look, normal_k3, depth_k = look[hit], normal_k3[hit], depth_k[hit]
            points_p3[look] += (clearance - depth_k)[:, None] * normal_k3
            moved_p[look] = True
            if len(look) == 0:
                break
        return points_p3, moved_p


def inside_body(body: UVMesh, points_p3: np.ndarray, samples: int = 200_000, seed: int = 0) -> np.ndarray:
    """``(P,)`` bool: which ``(P, 3)`` points lie inside the closed ``body`` (see :class:`BodyCollider`)."""
    return BodyCollider(body, samples, seed).inside(points_p3)
