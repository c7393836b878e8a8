"""Taubin smoothing: take a decoded drape's pixel-scale roughness out without shrinking the garment.

A learned drape decoded from a geometry image is rough at the scale of its pixels: neighbouring triangles that
tilt against each other, which the plausibility report counts as sharp folds (normals more than 90 degrees apart)
although no cloth folds that tightly. Plain Laplacian smoothing removes that noise but also shrinks the surface
towards its centre. Taubin's lambda|mu smoothing (G. Taubin, "A signal processing approach to fair surface
design", SIGGRAPH 1995) alternates a shrinking step ``x += lam L x`` with an inflating one ``x += mu L x``
(``mu < -lam``): a low-pass filter that keeps the garment's size and its folds wider than a few edges.

``L`` is the uniform graph Laplacian of the mesh (the mean of a vertex's neighbours minus the vertex), over the
welded mesh, so seams are smoothed across like the cloth round them. The drape pipeline runs it before the
isometric relax (:mod:`diffgi.relax`), which then gives the edges back their pattern lengths.
"""

from __future__ import annotations

import numpy as np

LAMBDA = 0.5
MU = -0.53


class TaubinSmooth:
    """Taubin smoothing over one mesh connectivity, built once and applied to many vertex sets.

    Args:
        edges_e2: ``(E, 2)`` the mesh's unique vertex pairs (e.g. :func:`diffgi.relax.rest_edges`).
        vertices: the number of vertices ``V``.
        lam, mu: the two step sizes (``0 < lam < -mu``).

    Raises:
        ValueError: edges outside ``[0, V)`` or step sizes that do not satisfy ``0 < lam < -mu < 1``.
    """

    def __init__(self, edges_e2: np.ndarray, vertices: int, lam: float = LAMBDA, mu: float = MU) -> None:
        import scipy.sparse as sp

        e = np.asarray(edges_e2, dtype=np.int64).reshape(-1, 2)
        if len(e) and (e.min() < 0 or e.max() >= vertices):
            raise ValueError(f"edges name vertices outside [0, {vertices})")
        if not 0 < lam < -mu < 1:
            raise ValueError(f"Taubin smoothing needs 0 < lam < -mu < 1, got lam {lam}, mu {mu}")
        self.vertices, self.lam, self.mu = int(vertices), float(lam), float(mu)
        adj = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                            shape=(vertices, vertices)).tocsr()
        deg = np.asarray(adj.sum(axis=1)).ravel()
        self._mean = sp.diags(1.0 / np.maximum(deg, 1.0)) @ adj  # row-normalised: the neighbours' mean
        self._lonely = deg == 0  # isolated vertices stay where they are

    def __call__(self, verts_v3: np.ndarray, iterations: int) -> np.ndarray:
        """``(V, 3)`` float64 positions after ``iterations`` lambda|mu pairs from ``verts_v3`` (metres).

        Raises:
            ValueError: positions of another shape, or a negative number of iterations.
        """
        from diffgi.relax import checked_positions

        x = checked_positions(verts_v3, self.vertices, iterations).copy()
        for _ in range(iterations):
            for step in (self.lam, self.mu):
                lap = self._mean @ x - x
                lap[self._lonely] = 0.0
                x = x + step * lap
        return x
