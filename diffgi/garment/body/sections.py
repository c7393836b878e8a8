"""Plane sections of a closed body mesh: the loops a tape measure follows.

A plane cuts a closed, manifold mesh in closed loops. Each loop is found exactly from the mesh's topology (the
crossed edges, linked face by face), not by re-joining loose segments, so a section costs a few milliseconds
and never mixes two touching limbs. Units are those of the mesh (metres for the bodies here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Loop:
    """One closed loop of a section.

    Attributes:
        points_n3: ``(N, 3)`` points of the loop in order (on the plane).
        perimeter: its length.
        centroid: ``(3,)`` its centre (the mean of its points weighted by the segments' lengths).
        edges_n2: ``(N, 2)`` the mesh edge (its two vertex indices) each point lies on.
    """

    points_n3: np.ndarray
    perimeter: float
    centroid: np.ndarray
    edges_n2: np.ndarray

    def girth(self, normal=(0.0, 1.0, 0.0)) -> float:
        """What a tape measure reads around the loop: the perimeter of its convex hull in its plane
        (the tape bridges hollows, e.g. between the breasts)."""
        from scipy.spatial import ConvexHull, QhullError

        n = np.asarray(normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
        u = _cross(n, np.array([1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 0.0, 1.0]))
        u /= np.linalg.norm(u)
        p2 = np.stack([self.points_n3 @ u, self.points_n3 @ _cross(n, u)], axis=1)
        try:
            hull = p2[ConvexHull(p2).vertices]
        except QhullError:  # a flat or tiny loop
            return self.perimeter
        return float(np.linalg.norm(_next(hull) - hull, axis=1).sum())


class Slicer:
    """Sections of one mesh; the mesh's edges are indexed once.

    Args:
        verts_v3: ``(V, 3)`` vertices.
        faces_f3: ``(F, 3)`` triangles of a closed manifold mesh.
    """

    def __init__(self, verts_v3: np.ndarray, faces_f3: np.ndarray) -> None:
        self.verts = np.asarray(verts_v3, dtype=np.float64)
        self.faces = np.asarray(faces_f3, dtype=np.int64)
        e = np.sort(np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]]), axis=1)
        n = max(len(self.verts), int(self.faces.max(initial=-1)) + 1)
        key, inverse = np.unique(e[:, 0] * n + e[:, 1], return_inverse=True)  # rows in np.unique(axis=0)'s order
        self.edges = np.stack([key // n, key % n], axis=1)
        self.face_edges = inverse.reshape(3, -1).T  # (F, 3): edge index of each face side
        fy = self.verts[self.faces, 1]
        self._face_y = (fy.min(axis=1), fy.max(axis=1))  # for horizontal sections: faces a height crosses

    def loops(self, normal, offset: float) -> list[Loop]:
        """The loops where the plane ``x . normal = offset`` cuts the mesh (``normal`` need not be unit length)."""
        n = np.asarray(normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
        d = self.verts @ n - offset
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)  # no vertex on the plane: every crossing is an edge's interior
        if n[0] == 0.0 and n[2] == 0.0 and n[1] > 0:  # horizontal: candidates from the faces' height ranges
            lo, hi = self._face_y
            hit = np.flatnonzero((lo <= offset + 1e-12) & (hi >= offset - 1e-12))
            faces = self.faces[hit]
        else:
            hit, faces = None, self.faces
        above = d > 0
        c0, c1, c2 = (above[faces[:, k]] for k in range(3))  # the corners' sides
        crosses = np.flatnonzero((c0 != c1) | (c1 != c2))  # faces the plane crosses: two of their sides each
        if not len(crosses):
            return []
        hit = crosses if hit is None else hit[crosses]
        c0, c1, c2 = c0[crosses], c1[crosses], c2[crosses]
        crossed = np.stack([c0 != c1, c1 != c2, c2 != c0], axis=1)  # side k joins corners k and k + 1, as face_edges
        pairs = self.face_edges[hit][crossed].reshape(-1, 2)  # (H, 2) crossed edges of each face
        used, inv = np.unique(pairs, return_inverse=True)
        a, b = self.edges[used, 0], self.edges[used, 1]
        t = d[a] / (d[a] - d[b])
        points = self.verts[a] + t[:, None] * (self.verts[b] - self.verts[a])  # crossing point of every used edge
        pairs = inv.reshape(-1, 2)
        cycles = _cycles(pairs)
        return [self._loop(points[ids], self.edges[used[ids]]) for ids in cycles]

    @staticmethod
    def _loop(p: np.ndarray, edges: np.ndarray) -> Loop:
        q = _next(p)
        seg = np.linalg.norm(q - p, axis=1)
        mid = 0.5 * (q + p)
        perimeter = float(seg.sum())
        centroid = (mid * seg[:, None]).sum(axis=0) / max(perimeter, 1e-12)
        return Loop(p, perimeter, centroid, edges)

    def horizontal(self, y: float) -> list[Loop]:
        """The loops of the section at height ``y``."""
        return self.loops((0.0, 1.0, 0.0), y)


def _next(p: np.ndarray) -> np.ndarray:
    """Each row's successor round the loop (``np.roll(p, -1, axis=0)``, without its overhead)."""
    return np.concatenate([p[1:], p[:1]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, the same float operations without its overhead."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _cycles(pairs: np.ndarray) -> list[np.ndarray]:
    """The cycles of a graph on nodes ``0 .. n - 1`` whose every node has degree 2, given as ``(H, 2)`` links; each
    cycle's node ids in order."""
    n = int(pairs.max()) + 1
    ends = np.concatenate([pairs, pairs[:, ::-1]])  # (2H, 2): node -> neighbour
    ends = ends[np.argsort(ends[:, 0], kind="stable")]
    nbr = ends[:, 1].reshape(n, 2).tolist() if len(ends) == 2 * n else None
    if nbr is None:
        raise ValueError("the section is not a set of closed loops; is the body mesh closed and manifold?")
    seen = [False] * n
    out = []
    for start in range(n):
        if seen[start]:
            continue
        cycle, prev, cur = [], -1, start
        while not seen[cur]:
            seen[cur] = True
            cycle.append(cur)
            a, b = nbr[cur]
            prev, cur = cur, (a if a != prev else b)
        out.append(np.asarray(cycle, dtype=np.int64))
    return out


def contains(loop: Loop, x: float, z: float) -> bool:
    """Whether the point ``(x, z)`` lies inside the loop seen from above (even-odd rule on its ``(x, z)``)."""
    p = loop.points_n3[:, [0, 2]]
    q = _next(p)
    crosses = (p[:, 1] > z) != (q[:, 1] > z)
    with np.errstate(divide="ignore", invalid="ignore"):
        at = p[:, 0] + (z - p[:, 1]) * (q[:, 0] - p[:, 0]) / (q[:, 1] - p[:, 1])
    return bool(np.count_nonzero(crosses & (at > x)) % 2)


def torso_loop(loops: list[Loop], axis_x: float = 0.0) -> Loop | None:
    """The loop around the body's vertical axis ``x = axis_x`` (it holds the point of that x at its own centre's
    depth), the longest if several do; ``None`` when none does (between the legs)."""
    around = [lp for lp in loops if contains(lp, axis_x, float(lp.centroid[2]))]
    return max(around, key=lambda lp: lp.perimeter) if around else None
