"""Keep a garment outside the mannequin: a signed distance to the body surface and a push-out.

:class:`BodyCollider` spreads ``samples`` points uniformly over a closed body
mesh (outward-wound faces, as :func:`diffgi.garment.body.mannequin` makes
them) and keeps them in a KD-tree (pykdtree: 2-3x faster than SciPy's for
these queries, the same nearest samples; `benchmarks/bench_collide.py`) with
their face normals (kept on disk, so a later process reads them instead of
sampling). A query point's signed distance is its offset from the nearest
sample along that sample's normal: negative inside. That is exact for a convex body and right for the
mannequin except within about one sample spacing (``sqrt(area / samples)``,
4 mm for the default body at 100K samples) of a crease such as the armpits.

:meth:`BodyCollider.push_out` moves every vertex closer than ``clearance`` (or
inside) along the normal to ``clearance`` outside: the learned drape's
counterpart of a cloth engine's collision response, run after sampling.

A drape's finish pushes the same vertices out several times, moved a little between the push-outs. A
:class:`Band` given to the push-outs keeps what each one saw: how far each vertex was from the body. The next one
then queries only the vertices that may have come within :attr:`Band.margin` of the body since (its first
push-out queries all of them), and leaves the others where they are. A vertex that far out is never pushed by the
nearest sample's rule either, except right beside a sharp rim of the body (the nearest sample's normal nearly
across the way to the point), which garments do not reach.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from diffgi.mesh import UVMesh


def _cache_path(body: UVMesh, samples: int, seed: int):
    """The cache file of a body's surface samples: keyed by its vertices and faces, the sampling and the versions
    of the libraries that make it (trimesh's version read without importing it)."""
    import hashlib
    from importlib.metadata import version

    from diffgi.paths import cache_root

    h = hashlib.sha256(f"samples {samples} seed {seed} trimesh {version('trimesh')} numpy {np.__version__}".encode())
    h.update(np.ascontiguousarray(body.verts_v3, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(body.faces_f3, dtype=np.int64).tobytes())
    return cache_root() / "collider" / f"{h.hexdigest()[:32]}.npz"


def _samples(body: UVMesh, samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(S, 3)`` points spread uniformly over the body (``trimesh.sample.sample_surface``) and their faces'
    ``(S, 3)`` normals, float64. Kept on disk (:func:`diffgi.paths.cache_root`, ``collider/``), so a later process
    reads them in milliseconds instead of importing trimesh and sampling (0.4 s); a cache that cannot be read or
    written is skipped."""
    from diffgi.paths import keep_cached, read_cached

    path = _cache_path(body, samples, seed)
    kept = read_cached(path, ("points", "normals"))
    if kept is not None:
        return np.ascontiguousarray(kept["points"], dtype=np.float64), np.asarray(kept["normals"], dtype=np.float64)
    import trimesh

    tm = trimesh.Trimesh(body.verts_v3, body.faces_f3, process=False)
    surface_s3, face_s = trimesh.sample.sample_surface(tm, samples, seed=seed)
    points = np.ascontiguousarray(surface_s3, dtype=np.float64)
    normals = np.asarray(tm.face_normals[face_s], dtype=np.float64)
    keep_cached(path, points=points, normals=normals)
    return points, normals


@dataclass
class Band:
    """What the last push-out of a set of points saw of them (:meth:`BodyCollider.push_out`'s ``band``).

    Attributes:
        margin: metres: a point that was at least this far outside the body, plus how far it has moved since,
            is not looked at again (at least twice the push-out's clearance is used).
        at_p3: ``(P, 3)`` where each point was when last looked at (``None`` before the first push-out).
        reach_p: ``(P,)`` metres each may move from there before it may come within ``margin`` of the body;
            negative for the points that were too close (or inside).
        queried: how many points the push-outs looked up in the body's samples, all told.
    """

    margin: float = 0.01
    at_p3: np.ndarray | None = None
    reach_p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    queried: int = 0

    def near(self, points_p3: np.ndarray) -> np.ndarray:
        """``(K,)`` indices of the points that may be within :attr:`margin` of the body (all of them the first
        time, or for points of another count than the last time)."""
        if self.at_p3 is None or self.at_p3.shape != points_p3.shape:
            return np.arange(len(points_p3))
        moved_p = np.sqrt(np.einsum("pi,pi->p", points_p3 - self.at_p3, points_p3 - self.at_p3))
        return np.nonzero(moved_p >= self.reach_p)[0]

    def saw(self, points_p3: np.ndarray, look_k: np.ndarray, distance_k: np.ndarray, clear_k: np.ndarray,
            clearance: float) -> None:
        """Keep what a push-out to ``clearance`` saw: the points ``look_k`` (of ``(P, 3)`` ``points_p3``, before
        it moved them), their distance to the nearest body sample and whether they were clear of the body."""
        if self.at_p3 is None or self.at_p3.shape != points_p3.shape:
            self.at_p3, self.reach_p = np.empty_like(points_p3), np.full(len(points_p3), -1.0)
        self.at_p3[look_k] = points_p3[look_k]
        self.reach_p[look_k] = np.where(clear_k, distance_k - max(self.margin, 2.0 * clearance), -1.0)
        self.queried += len(look_k)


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
        from pykdtree.kdtree import KDTree

        if len(body.faces_f3) == 0:
            raise ValueError("the body mesh has no faces")
        if samples < 1:
            raise ValueError(f"samples must be at least 1, got {samples}")
        self.points_s3, self.normals_s3 = _samples(body, samples, seed)
        self._tree = KDTree(self.points_s3)

    def _nearest(self, points_p3: np.ndarray) -> np.ndarray:
        """``(P,)`` index of the body sample nearest each of ``(P, 3)`` float64 points."""
        return self._nearest_and_distance(points_p3)[0]

    def _nearest_and_distance(self, points_p3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(P,)`` index of, and ``(P,)`` distance to, the body sample nearest each of ``(P, 3)`` points."""
        if len(points_p3) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        distance, nearest = self._tree.query(np.ascontiguousarray(points_p3, dtype=np.float64), k=1)
        return nearest.astype(np.int64), distance

    def _first_look(self, points_p3: np.ndarray, clearance: float,
                    band: Band | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The points a push-out looks at first: ``(K,)`` their indices (all of them, or those ``band`` says may
        be near the body), ``(K, 3)`` the normals of their nearest samples and ``(K,)`` their depths along them;
        ``band`` keeps what was seen."""
        look = np.arange(len(points_p3)) if band is None else band.near(points_p3)
        nearest, distance = self._nearest_and_distance(points_p3[look])
        normal_k3 = self.normals_s3[nearest]
        depth_k = np.einsum("ki,ki->k", points_p3[look] - self.points_s3[nearest], normal_k3)
        if band is not None:
            band.saw(points_p3, look, distance, depth_k >= clearance, clearance)
        return look, normal_k3, depth_k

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

    def push_out(self, points_p3: np.ndarray, clearance: float = 0.003, passes: int = 3,
                 band: Band | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Move points that are inside or closer than ``clearance`` (metres) out to ``clearance``.

        Each such point moves along the normal of its nearest body sample by
        ``clearance - signed_distance``. A point deep inside can land inside
        another part of the body (the tangent plane of a curved surface), so
        ``passes - 1`` more passes look again at the points that moved.

        Args:
            band: what the last push-out of these points saw (:class:`Band`, updated): only the points that may
                have come within its margin of the body since are looked at (``None``: all of them).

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
        for k in range(passes):
            if k == 0:
                look, normal_k3, depth_k = self._first_look(points_p3, clearance, band)
            else:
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

    def push_out_toward(self, points_p3: np.ndarray, starts_p3: np.ndarray, clearance: float = 0.003,
                        steps: int = 32, bisect: int = 6,
                        band: Band | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Move points that are inside or closer than ``clearance`` back toward where they started, to where they
        leave the body on the way.

        The cloth came from its start (outside the body) and cannot have passed through it. Where the nearest
        surface faces away from the start (its outward normal and the way to the start more than 90 degrees
        apart: the point is past the middle of a limb, seen from its start), the point is put where the segment
        from it to its start first reaches ``clearance`` outside (``steps`` samples of the segment, then
        ``bisect`` halvings). That keeps each point on its start's side of a limb; the nearest surface
        (:meth:`push_out`) puts a trouser leg that overlaps the body's leg past its middle on the far side, and
        the leg is stretched around it. Every other point too close gets :meth:`push_out`: among them a point whose
        start is itself inside the body (or within ``clearance`` of it; a placement can put an underarm into the
        torso), which is no place the cloth came from, and a point whose whole segment stays inside. (Such starts are
        about 400 of the tee's 11,944 coarse vertices; walking their ways in vain was most of its walk.)

        Args:
            points_p3: ``(P, 3)`` points (metres).
            starts_p3: ``(P, 3)`` where each started (metres), e.g. the pattern's placement on the body.
            band: as for :meth:`push_out`.

        Returns:
            ``(points_p3, moved_p)``: the new points (a copy) and which moved.

        Raises:
            ValueError: points and starts not both of shape ``(P, 3)``, a negative clearance, ``steps < 1`` or
                ``bisect < 0``.
        """
        points_p3 = np.array(points_p3, dtype=np.float64)
        starts_p3 = np.asarray(starts_p3, dtype=np.float64)
        if points_p3.ndim != 2 or points_p3.shape[1] != 3 or starts_p3.shape != points_p3.shape:
            raise ValueError(f"points and starts must both be (P, 3), got {points_p3.shape} and {starts_p3.shape}")
        if clearance < 0:
            raise ValueError(f"clearance must be >= 0 metres, got {clearance}")
        if steps < 1 or bisect < 0:
            raise ValueError(f"steps must be >= 1 and bisect >= 0, got {steps} and {bisect}")
        moved_p = np.zeros(len(points_p3), dtype=bool)
        if len(points_p3) == 0:
            return points_p3, moved_p
        seen, normal_k3, depth_k = self._first_look(points_p3, clearance, band)
        normal_p3, depth_p = np.zeros_like(points_p3), np.full(len(points_p3), np.inf)
        normal_p3[seen], depth_p[seen] = normal_k3, depth_k
        close = depth_p < clearance
        away = close & (np.einsum("pi,pi->p", starts_p3 - points_p3, normal_p3) < 0)
        if away.any():  # a start inside the body (or within clearance of it) shows no way out: the nearest surface
            ways = np.nonzero(away)[0]
            away[ways[self.signed_distance(starts_p3[ways]) < clearance]] = False
        near = np.nonzero(close & ~away)[0]
        if len(near):  # push_out's first pass from the query above, then its other two passes
            points_p3[near] += (clearance - depth_p[near])[:, None] * normal_p3[near]
            points_p3[near] = self.push_out(points_p3[near], clearance, passes=2)[0]
        moved_p[close] = True
        look = np.nonzero(away)[0]
        if len(look) == 0:
            return points_p3, moved_p
        p_k3, way_k3 = points_p3[look], starts_p3[look] - points_p3[look]
        t_s = np.arange(1, steps + 1) / steps  # (S,) fractions of the way to the start
        along_ks3 = p_k3[:, None, :] + t_s[None, :, None] * way_k3[:, None, :]
        clear_ks = self.signed_distance(along_ks3.reshape(-1, 3)).reshape(len(look), steps) >= clearance
        found = clear_ks.any(axis=1)
        first = np.argmax(clear_ks, axis=1)  # the first sample out (meaningful where found)
        hi = t_s[first]
        lo = np.where(first > 0, t_s[np.maximum(first - 1, 0)], 0.0)  # the last sample still in
        for _ in range(bisect):
            mid = 0.5 * (lo + hi)
            out = self.signed_distance(p_k3 + mid[:, None] * way_k3) >= clearance
            hi, lo = np.where(out, mid, hi), np.where(out, lo, mid)
        points_p3[look[found]] = (p_k3 + hi[:, None] * way_k3)[found]
        stuck = look[~found]
        if len(stuck):
            points_p3[stuck] = self.push_out(points_p3[stuck], clearance)[0]
        return points_p3, moved_p


def inside_body(body: UVMesh, points_p3: np.ndarray, samples: int = 200_000, seed: int = 0) -> np.ndarray:
    """``(P,)`` bool: which ``(P, 3)`` points lie inside the closed ``body`` (see :class:`BodyCollider`)."""
    return BodyCollider(body, samples, seed).inside(points_p3)
