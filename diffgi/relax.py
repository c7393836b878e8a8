"""Isometric relax: pull the edges of a garment mesh to their lengths in the flat sewing pattern.

Cloth hardly stretches, so every edge of a draped panel is about as long in
3D as in the pattern (the Newton drapes of the synthetic set: median
``|l / L - 1|`` 0.4%). A decoded geometry image is rough at the scale of its
pixels: the edges of a learned drape are 10% too long in the median and off by
25% in the median absolute (shipped weights, val split). :class:`EdgeRelax`
moves the vertices to make the edges their rest lengths again while staying
near where they started, with a local-global solve (as in as-rigid-as-possible
deformation and projective dynamics, here for edges):

- local: each edge's target vector ``d_e = L_e (x_i - x_j) / |x_i - x_j|``;
- global: ``min_x sum_e |x_i - x_j - d_e|^2 + a sum_v |x_v - x0_v|^2``, i.e.
  ``(A^T A + a I) x = A^T d + a x0`` with ``A`` the ``(E, V)`` edge-difference
  matrix (``A^T A`` is the mesh's graph Laplacian).

The global step is solved inexactly: a few iterations of Jacobi-preconditioned
conjugate gradients warm-started from the previous positions. A drape mesh has
30-50 thousand vertices, whose sparse factorisation alone takes longer than the
whole relax; on five val garments of the synthetic set, 15 steps of 10 CG
iterations scored within 0.01 cm of exact solves (30 steps).

Rest lengths come from the mesh's UVs (pattern centimetres per panel, as the
drape pipeline makes them), so welded seams, whose vertices are shared, are
relaxed across. The anchor ``a`` is given per edge of a vertex
(``anchor * 2E / V``): small values let the surface find its lengths, large
ones keep it where it was.
"""

from __future__ import annotations

import warnings

import numpy as np

from diffgi.mesh import UVMesh


def rest_edges(mesh: UVMesh, uv_scale: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """The unique edges of a mesh and their rest lengths from its UVs.

    Args:
        mesh: a mesh with UVs (one UV per face corner, e.g. pattern cm).
        uv_scale: metres per UV unit (0.01: centimetre UVs).

    Returns:
        ``(edges_e2, rest_e)``: vertex pairs and lengths (metres); an edge of several faces (a welded
        seam) takes the mean of their UV lengths.

    Raises:
        ValueError: a mesh without UVs or faces.
    """
    if not mesh.has_uvs or len(mesh.faces_f3) == 0:
        raise ValueError("the isometric relax needs a mesh with faces and UVs (the rest shape in the pattern)")
    f, fu = mesh.faces_f3, mesh.face_uvs_f3
    pairs = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    uv_pairs = np.concatenate([fu[:, [0, 1]], fu[:, [1, 2]], fu[:, [2, 0]]])
    length = np.linalg.norm(mesh.uvs_t2[uv_pairs[:, 0]] - mesh.uvs_t2[uv_pairs[:, 1]], axis=1) * uv_scale
    pairs = np.sort(pairs, axis=1).astype(np.int64)
    n_v = int(pairs.max()) + 1
    keys, inverse = np.unique(pairs[:, 0] * n_v + pairs[:, 1], return_inverse=True)
    edges = np.stack([keys // n_v, keys % n_v], axis=1)
    rest = np.bincount(inverse, weights=length, minlength=len(edges)) / np.bincount(inverse, minlength=len(edges))
    return edges, rest


def stretch(verts_v3: np.ndarray, edges_e2: np.ndarray, rest_e: np.ndarray) -> np.ndarray:
    """``(E,)`` each edge's length over its rest length (edges of zero rest length are left out)."""
    keep = rest_e > 0
    e = edges_e2[keep]
    return np.linalg.norm(verts_v3[e[:, 0]] - verts_v3[e[:, 1]], axis=1) / rest_e[keep]


def checked_positions(verts_v3: np.ndarray, vertices: int, iterations: int) -> np.ndarray:
    """``verts_v3`` as float64 ``(V, 3)`` positions of a ``vertices``-vertex mesh, for ``iterations >= 0`` steps.

    Raises:
        ValueError: positions of another shape, or a negative number of iterations.
    """
    x = np.asarray(verts_v3, dtype=np.float64)
    if x.shape != (vertices, 3):
        raise ValueError(f"expected ({vertices}, 3) positions for this mesh, got {x.shape}")
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    return x


class EdgeRelax:
    """The isometric relax of one mesh connectivity, built once and applied to many vertex sets.

    Args:
        mesh: the mesh (its faces and UVs; the vertex positions are not used).
        anchor: the pull toward the start positions, per edge of a vertex (> 0).
        uv_scale: metres per UV unit.
        inner: conjugate-gradient iterations per global step.

    Attributes:
        edges_e2, rest_e: the unique edges and their rest lengths (:func:`rest_edges`).
        weight: the anchor per vertex, ``a``.
        system: ``(V, V)`` the global step's matrix ``A^T A + a I`` (SciPy CSR, float64).

    Raises:
        ValueError: a mesh without UVs or faces, an anchor that is not positive or ``inner < 1``.
    """

    def __init__(self, mesh: UVMesh, anchor: float, uv_scale: float = 0.01, inner: int = 10) -> None:
        import scipy.sparse as sp
        import torch

        if not anchor > 0:
            raise ValueError(f"the relax anchor must be > 0, got {anchor}")
        if inner < 1:
            raise ValueError(f"inner must be at least 1 conjugate-gradient iteration, got {inner}")
        self.edges_e2, self.rest_e = rest_edges(mesh, uv_scale)
        self.vertices, self.inner = len(mesh.verts_v3), inner
        n_v, n_e = self.vertices, len(self.edges_e2)
        self.weight = anchor * 2.0 * n_e / max(n_v, 1)
        e = self.edges_e2
        self._i, self._j = torch.from_numpy(e[:, 0]), torch.from_numpy(e[:, 1])
        diag = np.bincount(e.ravel(), minlength=n_v) + self.weight
        rows, cols = np.r_[e[:, 0], e[:, 1], np.arange(n_v)], np.r_[e[:, 1], e[:, 0], np.arange(n_v)]
        system = sp.coo_matrix((np.r_[-np.ones(2 * n_e), diag], (rows, cols)), shape=(n_v, n_v)).tocsr()
        self.system = system  # A^T A + a I, float64 (SciPy CSR)
        with warnings.catch_warnings():  # torch calls its CSR support beta; the product is all that is used
            warnings.simplefilter("ignore", UserWarning)
            self._system = torch.sparse_csr_tensor(torch.from_numpy(system.indptr.astype(np.int64)),
                                                   torch.from_numpy(system.indices.astype(np.int64)),
                                                   torch.from_numpy(system.data.astype(np.float32)), (n_v, n_v))
        self._dinv = torch.from_numpy((1.0 / diag).astype(np.float32))[:, None]
        self._rest = torch.from_numpy(self.rest_e).to(torch.float32)

    def __call__(self, verts_v3: np.ndarray, iterations: int) -> np.ndarray:
        """``(V, 3)`` float64 relaxed positions (metres) after ``iterations`` local-global steps from ``verts_v3``.

        Raises:
            ValueError: positions of another shape, or a negative number of iterations.
        """
        import torch

        x0 = checked_positions(verts_v3, self.vertices, iterations)
        if iterations == 0:
            return x0.copy()
        origin = x0.mean(axis=0)  # float32 around the garment's centre keeps sub-micrometre steps
        start = torch.from_numpy((x0 - origin).astype(np.float32))
        pull = self.weight * start
        x = start.clone()
        with torch.no_grad():
            for _ in range(iterations):
                d = x[self._i] - x[self._j]
                d = d * (self._rest / d.norm(dim=1).clamp_min(1e-12))[:, None]
                b = torch.zeros_like(x).index_add_(0, self._i, d).index_add_(0, self._j, -d) + pull
                x = self._solve(b, x)
        return x.double().numpy() + origin

    def _solve(self, b, x):
        """A few Jacobi-preconditioned CG iterations on ``(A^T A + a I) x = b`` from ``x``, per column."""
        r = b - self._system @ x
        z = r * self._dinv
        p, rz = z, (r * z).sum(0)
        for _ in range(self.inner):
            q = self._system @ p
            alpha = rz / (p * q).sum(0).clamp_min(1e-30)
            x = x + alpha * p
            r = r - alpha * q
            z = r * self._dinv
            rz_next = (r * z).sum(0)
            p = z + (rz_next / rz.clamp_min(1e-30)) * p
            rz = rz_next
        return x
