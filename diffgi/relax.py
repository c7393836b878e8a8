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


def block3(matrix):
    """A SciPy CSR matrix with three copies of ``matrix`` on its diagonal: one product of it with a ``(3 n,)`` vector
    (the three coordinates of ``(3, n)`` positions, one after the other) does the three columns' in a single call."""
    import scipy.sparse as sp

    m = matrix.tocsr()
    n_rows, n_cols, nnz = m.shape[0], m.shape[1], m.nnz
    indptr = np.concatenate([m.indptr[:-1] + k * nnz for k in range(3)] + [[3 * nnz]])
    indices = np.concatenate([m.indices + k * n_cols for k in range(3)])
    return sp.csr_matrix((np.tile(m.data, 3), indices, indptr), shape=(3 * n_rows, 3 * n_cols))


class EdgeRelax:
    """The isometric relax of one mesh connectivity, built once and applied to many vertex sets.

    Runs in float32 on SciPy sparse products, one thread, the positions laid out coordinate by coordinate
    (``(3, V)`` flattened): each sparse product does all three columns in one call, and every vector operation
    runs over contiguous memory. The local step gathers the edge vectors as a product with the ``(E, V)``
    edge-difference matrix ``A`` and scatters them back as one with ``A^T`` (`benchmarks/bench_relax.py` compares
    it with the same solve in torch).

    Args:
        mesh: the mesh (its faces and UVs; the vertex positions are not used).
        anchor: the pull toward the start positions, per edge of a vertex (> 0).
        uv_scale: metres per UV unit.
        inner: conjugate-gradient iterations per global step.

    Attributes:
        edges_e2, rest_e: the unique edges and their rest lengths (:func:`rest_edges`).
        weight: the anchor per vertex, ``a``.
        system: ``(V, V)`` the global step's matrix ``A^T A + a I`` (SciPy CSR, float64).
        inner: conjugate-gradient iterations per global step.

    Raises:
        ValueError: a mesh without UVs or faces, an anchor that is not positive or ``inner < 1``.
    """

    def __init__(self, mesh: UVMesh, anchor: float, uv_scale: float = 0.01, inner: int = 10) -> None:
        import scipy.sparse as sp

        if not anchor > 0:
            raise ValueError(f"the relax anchor must be > 0, got {anchor}")
        if inner < 1:
            raise ValueError(f"inner must be at least 1 conjugate-gradient iteration, got {inner}")
        self.edges_e2, self.rest_e = rest_edges(mesh, uv_scale)
        self.vertices, self.inner = len(mesh.verts_v3), inner
        n_v, n_e = self.vertices, len(self.edges_e2)
        self.weight = anchor * 2.0 * n_e / max(n_v, 1)
        e = self.edges_e2
        diag = np.bincount(e.ravel(), minlength=n_v) + self.weight
        rows, cols = np.r_[e[:, 0], e[:, 1], np.arange(n_v)], np.r_[e[:, 1], e[:, 0], np.arange(n_v)]
        self.system = sp.coo_matrix((np.r_[-np.ones(2 * n_e), diag], (rows, cols)), shape=(n_v, n_v)).tocsr()
        diff = sp.csr_matrix((np.tile(np.array([1.0, -1.0], np.float32), n_e), e.ravel(), 2 * np.arange(n_e + 1)),
                             shape=(n_e, n_v))  # A: row e is x_i - x_j of edge e = (i, j)
        self._diff, self._gather = block3(diff), block3(diff.T.tocsr())  # A and A^T, three columns each
        self._system = block3(self.system.astype(np.float32))
        self._dinv = np.tile((1.0 / diag).astype(np.float32), 3)
        self._rest = self.rest_e.astype(np.float32)

    def __call__(self, verts_v3: np.ndarray, iterations: int, inner: int | None = None) -> np.ndarray:
        """``(V, 3)`` float64 relaxed positions (metres) after ``iterations`` local-global steps from ``verts_v3``,
        each global step ``inner`` conjugate-gradient iterations (default :attr:`inner`).

        Raises:
            ValueError: positions of another shape, a negative number of iterations or ``inner < 1``.
        """
        x0 = checked_positions(verts_v3, self.vertices, iterations)
        inner = self.inner if inner is None else int(inner)
        if inner < 1:
            raise ValueError(f"inner must be at least 1 conjugate-gradient iteration, got {inner}")
        if iterations == 0:
            return x0.copy()
        n_v, n_e = self.vertices, len(self.edges_e2)
        origin = x0.mean(axis=0)  # float32 around the garment's centre keeps sub-micrometre steps
        x = np.ascontiguousarray((x0 - origin).T, dtype=np.float32).ravel()  # (3 V,): x's, then y's, then z's
        pull = self.weight * x
        scale = np.empty(n_e, dtype=np.float32)
        for _ in range(iterations):
            d = (self._diff @ x).reshape(3, n_e)  # edge vectors
            np.sqrt(np.einsum("ce,ce->e", d, d), out=scale)
            np.maximum(scale, 1e-12, out=scale)
            np.divide(self._rest, scale, out=scale)
            d *= scale  # each edge's target: its rest length along its direction
            b = self._gather @ d.ravel()
            b += pull
            x = self._solve(b, x, inner)
        return x.reshape(3, n_v).T.astype(np.float64) + origin

    def _solve(self, b: np.ndarray, x: np.ndarray, inner: int) -> np.ndarray:
        """``inner`` Jacobi-preconditioned CG iterations on ``(A^T A + a I) x = b`` from ``x``, per coordinate
        (``(3 V,)`` float32 vectors, coordinate by coordinate; the step sizes broadcast over ``(3, V)`` views)."""
        n_v = self.vertices
        x = x.copy()
        r = b - self._system @ x
        z = r * self._dinv
        p = z.copy()
        x3, r3, z3, p3 = (v.reshape(3, n_v) for v in (x, r, z, p))
        rz = np.einsum("cv,cv->c", r3, z3)
        step = np.empty_like(x3)
        for _ in range(inner):
            q3 = (self._system @ p).reshape(3, n_v)
            alpha = (rz / np.maximum(np.einsum("cv,cv->c", p3, q3), 1e-30))[:, None]
            x3 += np.multiply(alpha, p3, out=step)
            r3 -= np.multiply(alpha, q3, out=step)
            np.multiply(r, self._dinv, out=z)
            rz_next = np.einsum("cv,cv->c", r3, z3)
            p3 *= (rz_next / np.maximum(rz, 1e-30))[:, None]
            p3 += z3
            rz = rz_next
        return x
