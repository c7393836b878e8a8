"""Differentiable marching squares (DMS): geometry image -> triangle mesh with gradients.

The inside region (TSDF > 0) of the grid of pixel centres is triangulated
cell by cell (tables in :mod:`diffgi.dms_tables`). Vertices are the inside
pixel centres and the zero crossings on grid edges between pixels of
opposite sign, placed at

    x = phi_a / (phi_a - phi_b + eps * sgn(phi_a - phi_b))

from ``a`` (``sgn`` is a constant for autograd). Their 3D positions are
bilinear lookups into the position map at those subpixel points (on a grid
edge this is the linear blend of its two pixels).

Case selection and topology run under ``torch.no_grad()``; only the
interpolation carries gradients, to both the TSDF and the position map. An
empty field gives an empty mesh of the right shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from diffgi.dms_tables import TRIANGLES
from diffgi.mesh import UVMesh


@dataclass
class DMSMesh:
    """A mesh extracted from a geometry image.

    Attributes:
        verts_v3: ``(V, 3)`` positions (differentiable).
        faces_f3: ``(F, 3)`` int64, counter-clockwise in UV.
        xy_v2: ``(V, 2)`` canvas points in pixels of the grid (pixel ``(i, j)``
            has its centre at ``(j + 0.5, i + 0.5)``); differentiable.
        chart_v: ``(V,)`` int64 chart id (``-1`` if no chart map was given).
        boundary_v: ``(V,)`` bool, ``True`` for vertices on the zero level.
        resolution: the grid side ``R``.
    """

    verts_v3: torch.Tensor
    faces_f3: torch.Tensor
    xy_v2: torch.Tensor
    chart_v: torch.Tensor
    boundary_v: torch.Tensor
    resolution: int

    @property
    def uv_v2(self) -> torch.Tensor:
        """``(V, 2)`` UVs in the OBJ convention: ``u = x / R``, ``v = 1 - y / R``."""
        u = self.xy_v2[:, 0] / self.resolution
        v = 1.0 - self.xy_v2[:, 1] / self.resolution
        return torch.stack([u, v], dim=1)

    @property
    def face_chart_f(self) -> torch.Tensor:
        """``(F,)`` chart id of each face (that of its first vertex)."""
        return self.chart_v[self.faces_f3[:, 0]] if len(self.faces_f3) else self.chart_v[:0]

    def position_blend(self):
        """``(V, R R)`` sparse matrix taking the flat position map (pixel ``i R + j``) to the vertices.

        For a fixed TSDF the vertices are bilinear blends of pixel positions
        (corners: one pixel; crossings: the two ends of their grid edge), so
        ``blend @ position.reshape(3, -1).T`` reproduces ``verts_v3``.
        """
        from scipy.sparse import csr_matrix

        r = self.resolution
        xy = self.xy_v2.detach().cpu().double().numpy() - 0.5  # pixel-centre coordinates
        j0 = np.clip(np.floor(xy[:, 0]), 0, r - 1).astype(np.int64)
        i0 = np.clip(np.floor(xy[:, 1]), 0, r - 1).astype(np.int64)
        fx = np.clip(xy[:, 0] - j0, 0.0, 1.0)
        fy = np.clip(xy[:, 1] - i0, 0.0, 1.0)
        j1, i1 = np.minimum(j0 + 1, r - 1), np.minimum(i0 + 1, r - 1)
        rows = np.repeat(np.arange(len(xy)), 4)
        cols = np.stack([i0 * r + j0, i0 * r + j1, i1 * r + j0, i1 * r + j1], 1).ravel()
        vals = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], 1).ravel()
        return csr_matrix((vals, (rows, cols)), shape=(len(xy), r * r))

    def to_uvmesh(self, chart_names: list[str] | None = None) -> UVMesh:
        """A detached :class:`~diffgi.mesh.UVMesh` with one group per chart (for OBJ export).

        Args:
            chart_names: names of the chart ids; faces of unknown charts go to
                a group ``"chart_<id>"`` (``"surface"`` when there are no ids).
        """
        faces = self.faces_f3.detach().cpu().numpy()
        fc = self.face_chart_f.detach().cpu().numpy()
        ids = np.unique(fc)
        names = []
        for k in ids:
            if chart_names is not None and 0 <= k < len(chart_names):
                names.append(chart_names[k])
            else:
                names.append("surface" if k < 0 else f"chart_{k}")
        return UVMesh(
            verts_v3=self.verts_v3.detach().cpu().double().numpy(),
            faces_f3=faces,
            uvs_t2=self.uv_v2.detach().cpu().double().numpy(),
            face_uvs_f3=faces.copy(),
            face_groups_f=np.searchsorted(ids, fc),
            group_names=names,
        )


def _check(tsdf: torch.Tensor, position: torch.Tensor, chart: torch.Tensor | None) -> None:
    if not (torch.is_tensor(tsdf) and torch.is_tensor(position)):
        raise ValueError("tsdf and position must be torch tensors")
    if not (tsdf.is_floating_point() and position.is_floating_point()):
        raise ValueError(f"tsdf and position must be floating point, got {tsdf.dtype} and {position.dtype}")
    if tsdf.dim() != 3 or tsdf.shape[1] != tsdf.shape[2] or tsdf.shape[1] < 2:
        raise ValueError(f"tsdf must have shape (B, R, R) with R >= 2, got {tuple(tsdf.shape)}")
    b, r = tsdf.shape[0], tsdf.shape[1]
    if tuple(position.shape) != (b, 3, r, r):
        raise ValueError(f"position must have shape ({b}, 3, {r}, {r}), got {tuple(position.shape)}")
    if chart is not None and tuple(chart.shape) != (b, r, r):
        raise ValueError(f"chart must have shape ({b}, {r}, {r}), got {tuple(chart.shape)}")
    with torch.no_grad():
        # a sum is finite exactly when every term is (for values far below overflow)
        if not bool(torch.isfinite(tsdf.sum() + position.sum())):
            raise ValueError("tsdf or position holds NaN or infinite values")


def _topology(inside: torch.Tensor) -> dict[str, torch.Tensor]:
    """Vertex ids and faces from the inside mask ``(B, R, R)`` (no gradients involved).

    The batch is laid out as one tall ``(B R, R)`` grid whose flat index is
    ``b R^2 + i R + j``; edges and cells that would join two images are
    masked out. Returns the flat indices of the corner vertices, of both ends
    of every crossed grid edge (horizontal ones first), and the faces. Runs in
    NumPy, which is faster than torch for this many small integer steps.
    """
    b, r, _ = inside.shape
    tall = inside.reshape(b * r, r).cpu().numpy()
    flat = tall.reshape(-1)
    corner = np.flatnonzero(flat)
    n_corner = len(corner)
    cid = np.full(b * r * r, -1, dtype=np.int64)
    cid[corner] = np.arange(n_corner)
    h_cross = tall[:, :-1] != tall[:, 1:]  # (BR, R-1)
    v_cross = tall[:-1, :] != tall[1:, :]  # (BR-1, R)
    v_cross[r - 1 :: r] = False  # rows whose lower neighbour is another image
    h_a = np.flatnonzero(h_cross)
    h_a = h_a + h_a // (r - 1)  # (row, col) in an (R-1)-wide grid -> flat pixel index
    v_a = np.flatnonzero(v_cross)
    n_h = len(h_a)
    hid = np.full(h_cross.size, -1, dtype=np.int64)
    hid[np.flatnonzero(h_cross)] = np.arange(n_h) + n_corner
    vid = np.full(v_cross.size, -1, dtype=np.int64)
    vid[v_a] = np.arange(len(v_a)) + n_corner + n_h
    ins = tall.view(np.uint8)
    case = ins[:-1, :-1] + 2 * ins[:-1, 1:] + 4 * ins[1:, 1:] + 8 * ins[1:, :-1]  # (BR-1, R-1)
    case[r - 1 :: r] = 0
    case = case.reshape(-1)
    # fully inside cells: two triangles straight from the corner ids
    full = np.flatnonzero(case == 15)
    p = full + full // (r - 1)  # cell (row, col) -> its top-left pixel
    faces_full = cid[p[:, None] + np.array([0, r + 1, 1, 0, r, r + 1])].reshape(-1, 3)
    # cells on the zero level: through the tables
    part = np.flatnonzero((case > 0) & (case < 15))
    p = part + part // (r - 1)
    ph = part  # the top edge of cell (i, j) is horizontal edge (i, j): same (R-1)-wide index
    pv = p  # the left edge of cell (i, j) is vertical edge (i, j): same R-wide index as its pixel
    local = np.concatenate(
        [cid[p[:, None] + np.array([0, 1, r + 1, r])], hid[ph[:, None] + np.array([0, r - 1])],
         vid[pv[:, None] + np.array([1, 0])]], axis=1
    )[:, [0, 1, 2, 3, 4, 6, 5, 7]]  # (N, 8) global ids of the local vertices (-1 where absent)
    tri = TRIANGLES[case[part]]  # (N, 4, 3)
    used = tri[:, :, 0] >= 0
    cell = np.broadcast_to(np.arange(len(part))[:, None], used.shape)[used]
    faces_part = np.take_along_axis(local[cell], tri[used], axis=1)
    ends_a = np.concatenate([h_a, v_a])
    ends_b = np.concatenate([h_a + 1, v_a + r])
    return {
        "corner": torch.from_numpy(corner),
        "a": torch.from_numpy(ends_a),
        "b": torch.from_numpy(ends_b),
        "n_h": torch.tensor(n_h),
        "faces": torch.from_numpy(np.concatenate([faces_full, faces_part])),
    }


_GRIDS: dict[tuple, torch.Tensor] = {}


def _pixel_centres(b: int, r: int, dtype: torch.dtype, device: torch.device | str = "cpu") -> torch.Tensor:
    """``(B R R, 2)`` canvas ``(x, y)`` of every pixel centre, cached per shape."""
    key = (b, r, dtype, torch.device(device))
    if key not in _GRIDS:
        ar = torch.arange(r, dtype=dtype, device=device)
        ii, jj = torch.meshgrid(ar, ar, indexing="ij")
        grid = torch.stack([jj + 0.5, ii + 0.5], dim=-1).reshape(-1, 2)
        _GRIDS.clear()  # keep one shape: training and the app reuse theirs
        _GRIDS[key] = grid.repeat(b, 1)
    return _GRIDS[key]


def _crossing(phi_a: torch.Tensor, phi_b: torch.Tensor, eps: float) -> torch.Tensor:
    """Fraction from ``a`` to the zero crossing; ``sgn`` is treated as a constant."""
    diff = phi_a - phi_b
    sgn = torch.sign(diff.detach())
    return phi_a / (diff + eps * sgn)


def extract_batch(
    tsdf: torch.Tensor,
    position: torch.Tensor,
    chart: torch.Tensor | None = None,
    eps: float = 1e-5,
) -> list[DMSMesh]:
    """Extract one mesh per image of a batch.

    Args:
        tsdf: ``(B, R, R)`` signed distance (any positive scale; only signs and
            ratios matter), positive inside.
        position: ``(B, 3, R, R)`` position maps.
        chart: optional ``(B, R, R)`` integer chart ids.
        eps: regulariser of the crossing formula.

    Returns:
        ``B`` :class:`DMSMesh` objects sharing the autograd graph.

    Raises:
        ValueError: wrong types, dtypes or shapes, or NaN/inf values.
    """
    _check(tsdf, position, chart)
    b, r = tsdf.shape[0], tsdf.shape[1]
    with torch.no_grad():
        inside = tsdf.detach() > 0
        dev = tsdf.device
        topo = {k: v.to(dev) for k, v in _topology(inside).items()}
        c, ends_a, ends_b = topo["corner"], topo["a"], topo["b"]
        n_h = int(topo["n_h"])
        centres = _pixel_centres(b, r, tsdf.dtype, dev)
        xy_c = centres.index_select(0, c)
        xy_a = centres.index_select(0, ends_a)
        step = torch.zeros(len(ends_a), 2, dtype=tsdf.dtype, device=dev)  # direction a -> b on the canvas
        step[:n_h, 0] = 1.0
        step[n_h:, 1] = 1.0
    phi = tsdf.reshape(-1)
    pos = position.permute(0, 2, 3, 1).reshape(-1, 3)  # (B * R * R, 3)
    t = _crossing(phi.index_select(0, ends_a), phi.index_select(0, ends_b), eps)  # (E,)
    p_e = torch.lerp(pos.index_select(0, ends_a), pos.index_select(0, ends_b), t.unsqueeze(1))
    verts = torch.cat([pos.index_select(0, c), p_e])
    xy = torch.cat([xy_c, xy_a + t.unsqueeze(1) * step])
    with torch.no_grad():
        batch = torch.zeros(0, dtype=torch.int64, device=dev) if b == 1 else torch.cat([c, ends_a]) // (r * r)
        boundary = torch.zeros(len(verts), dtype=torch.bool, device=dev)
        boundary[len(c) :] = True
        if chart is None:
            chart_v = torch.full((len(verts),), -1, dtype=torch.int64, device=dev)
        else:
            ch = chart.reshape(-1).to(device=dev, dtype=torch.int64)
            # an edge vertex takes the chart of its inside end
            chart_e = torch.where(inside.reshape(-1)[ends_a], ch[ends_a], ch[ends_b])
            chart_v = torch.cat([ch[c], chart_e])
    return _split(verts, xy, topo["faces"], batch, chart_v, boundary, b, r)


def _split(verts, xy, faces, batch, chart_v, boundary, b, r) -> list[DMSMesh]:
    if b == 1:
        return [DMSMesh(verts, faces, xy, chart_v, boundary, r)]
    with torch.no_grad():
        order = torch.argsort(batch, stable=True)
        counts = torch.bincount(batch, minlength=b)
        new_index = torch.empty_like(order)
        new_index[order] = torch.arange(len(order), device=order.device)
        starts = torch.cumsum(counts, 0) - counts
        faces_sorted = new_index[faces]
        face_batch = batch[faces[:, 0]]
    out = []
    for k in range(b):
        sel = order[starts[k] : starts[k] + counts[k]]
        f = faces_sorted[face_batch == k] - starts[k]
        out.append(DMSMesh(verts[sel], f, xy[sel], chart_v[sel], boundary[sel], r))
    return out


def extract(
    tsdf: torch.Tensor | np.ndarray,
    position: torch.Tensor | np.ndarray,
    chart: torch.Tensor | np.ndarray | None = None,
    eps: float = 1e-5,
) -> DMSMesh:
    """Extract the mesh of one geometry image.

    Args:
        tsdf: ``(R, R)`` signed distance, positive inside.
        position: ``(3, R, R)`` position map.
        chart: optional ``(R, R)`` chart ids.
        eps: regulariser of the crossing formula (``0`` for the plain ratio).

    Returns:
        The :class:`DMSMesh`; empty (``V = F = 0``) when nothing is inside.
    """
    tsdf_t = torch.as_tensor(tsdf)
    pos_t = torch.as_tensor(position)
    chart_t = None if chart is None else torch.as_tensor(chart)
    if tsdf_t.dim() != 2 or pos_t.dim() != 3:
        raise ValueError(f"expected tsdf (R, R) and position (3, R, R), got {tuple(tsdf_t.shape)} "
                         f"and {tuple(pos_t.shape)}")
    return extract_batch(tsdf_t[None], pos_t[None], None if chart_t is None else chart_t[None], eps)[0]
