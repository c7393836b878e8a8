"""Vectorised rasterisation of UV triangles and dilation of the position map.

All coordinates are canvas pixels (``x`` right, ``y`` down); pixel ``(i, j)``
is covered by a triangle when its centre ``(j + 0.5, i + 0.5)`` lies inside
(a centre on an edge shared by two faces belongs to one of them). No
per-pixel Python loops: the covered run of every triangle on every pixel row
is found in closed form and expanded with ``repeat``/``cumsum`` arithmetic.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy import ndimage

_CHUNK = 4_000_000  # candidate pixels per batch (bounds peak memory)


def barycentric_coefficients(tri_f32: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Affine coefficients of the barycentric coordinates of each triangle.

    ``w_k(x, y) = c[f, k, 0] * x + c[f, k, 1] * y + c[f, k, 2]``.

    Args:
        tri_f32: ``(F, 3, 2)`` triangle corners in pixels.

    Returns:
        ``(coef_f33, valid_f)``: float64 coefficients, and whether each
        triangle has non-zero area (degenerate ones get zeros).
    """
    a, b, c = tri_f32[:, 0], tri_f32[:, 1], tri_f32[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    valid = np.abs(area2) > 1e-12
    inv = np.where(valid, 1.0 / np.where(valid, area2, 1.0), 0.0)
    coef = np.zeros((len(tri_f32), 3, 3))
    for k, (p, q) in enumerate(((b, c), (c, a), (a, b))):
        # w_k = cross(q - p, X - p) / area2, the sub-triangle opposite corner k.
        coef[:, k, 0] = -(q[:, 1] - p[:, 1]) * inv
        coef[:, k, 1] = (q[:, 0] - p[:, 0]) * inv
        coef[:, k, 2] = ((q[:, 1] - p[:, 1]) * p[:, 0] - (q[:, 0] - p[:, 0]) * p[:, 1]) * inv
    return coef, valid


def _edge_tables(tri: np.ndarray, coef: np.ndarray, resolution: int) -> tuple[np.ndarray, ...]:
    """Per-face tables for the scanline spans.

    Each edge inequality ``w_k = a_k x + b_k y + c_k >= 0`` bounds ``x`` on a
    row by the line ``x = s_k y + t_k``: from the left when ``a_k > 0``, from
    the right when ``a_k < 0``. Horizontal edges (``a_k = 0``) bound the rows.

    Returns:
        ``(ls, lt, rs, rt, r0, r1)``: ``(3, F)`` left/right slopes and
        intercepts (``-inf``/``inf`` where an edge does not bound that side)
        and ``(F,)`` first and last rows.
    """
    ct = coef.transpose(2, 1, 0)  # (3 [a, b, c], 3 [edge k], F)
    a, b, c = ct[0], ct[1], ct[2]
    left, right = a > 0, a < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = -1.0 / a
        ls = np.where(left, b * inv, 0.0)
        lt = np.where(left, c * inv, -np.inf)
        rs = np.where(right, b * inv, 0.0)
        rt = np.where(right, c * inv, np.inf)
    ys = tri[:, :, 1]
    r0 = np.ceil(np.minimum(np.minimum(ys[:, 0], ys[:, 1]), ys[:, 2]) - 0.5)
    r1 = np.floor(np.maximum(np.maximum(ys[:, 0], ys[:, 1]), ys[:, 2]) - 0.5)
    flat_faces = np.flatnonzero(((a == 0) & (b != 0)).any(axis=0))
    if len(flat_faces):
        # a centre on a horizontal edge belongs to the face below it (b > 0)
        fa, fb, fc = a[:, flat_faces], b[:, flat_faces], c[:, flat_faces]
        flat = (fa == 0) & (fb != 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            edge_row = np.ceil(-fc / fb - 0.5)
        first = np.where(flat & (fb > 0), edge_row, -np.inf).max(axis=0)
        last = np.where(flat & (fb < 0), edge_row - 1, np.inf).min(axis=0)
        r0[flat_faces] = np.maximum(r0[flat_faces], first)
        r1[flat_faces] = np.minimum(r1[flat_faces], last)
    r0 = np.clip(r0, 0, resolution).astype(np.int64)
    r1 = np.clip(r1, -1, resolution - 1).astype(np.int64)
    return ls, lt, rs, rt, r0, r1


def scanline_spans(tri: np.ndarray, coef: np.ndarray, resolution: int) -> Iterator[tuple[np.ndarray, ...]]:
    """Covered runs, chunk by chunk: ``(face_p, row_p, j0_p, n_p)``.

    For every triangle and every pixel row it spans, the covered run of pixel
    centres is found in closed form from the three edge inequalities. Ties
    follow a half-open rule, so a centre on an edge shared by two faces
    belongs to one of them: runs are ``[xl, xr)`` in ``x``, and a centre on a
    horizontal edge belongs to the face below it.
    """
    ls, lt, rs, rt, r0, r1 = _edge_tables(tri, coef, resolution)
    valid = (np.abs(coef[:, :, 0]).sum(axis=1) > 0) & (r1 >= r0)
    idx = np.flatnonzero(valid)
    rows = r1[idx] - r0[idx] + 1
    ends = np.cumsum(rows)
    start = 0
    while start < len(idx):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + _CHUNK // 8, side="right")), start + 1)
        nrow, faces = rows[start:stop], idx[start:stop]
        start = stop
        total = int(nrow.sum())
        face = np.repeat(faces, nrow)
        i = np.arange(total) + np.repeat(r0[faces] - (np.cumsum(nrow) - nrow), nrow)
        y = i + 0.5
        xl = np.maximum(np.maximum(ls[0, face] * y + lt[0, face], ls[1, face] * y + lt[1, face]),
                        ls[2, face] * y + lt[2, face])
        xr = np.minimum(np.minimum(rs[0, face] * y + rt[0, face], rs[1, face] * y + rt[1, face]),
                        rs[2, face] * y + rt[2, face])
        j0 = np.maximum(np.ceil(xl - 0.5), 0)
        j1 = np.minimum(np.ceil(xr - 0.5) - 1, resolution - 1)
        good = j1 >= j0
        if good.any():
            yield face[good], i[good], j0[good].astype(np.int64), (j1[good] - j0[good] + 1).astype(np.int64)


def expand_spans(row: np.ndarray, j0: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels of the runs: ``(run_m, row_m, col_m)``."""
    m = int(n.sum())
    run = np.repeat(np.arange(len(n)), n)
    col = np.arange(m) + np.repeat(j0 - (np.cumsum(n) - n), n)
    return run, row[run], col


def _affine(coef: np.ndarray, attrs_fkc: np.ndarray) -> np.ndarray:
    """``(C, 3, F)``: attribute ``c`` of face ``f`` is ``A[c,0,f] x + A[c,1,f] y + A[c,2,f]``."""
    ct = coef.transpose(1, 2, 0)  # (3 [corner k], 3 [x, y, 1], F)
    at = np.asarray(attrs_fkc, dtype=np.float64).transpose(1, 2, 0)  # (3 [corner k], C, F)
    return at[0][:, None] * ct[0][None] + at[1][:, None] * ct[1][None] + at[2][:, None] * ct[2][None]


def rasterize(
    tri_f32: np.ndarray, resolution: int, attrs_fkc: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Rasterise triangles at pixel centres, scanline by scanline.

    Work is proportional to the covered pixels, not to bounding boxes.

    Args:
        tri_f32: ``(F, 3, 2)`` triangle corners in pixels of a ``resolution``
            square canvas.
        resolution: canvas side ``R``.
        attrs_fkc: optional ``(F, 3, C)`` values at the corners (positions).

    Returns:
        ``(face_rr, attr_rrc)``: ``(R, R)`` int32 index of the covering face
        (``-1`` where none) and ``(R, R, C)`` float32 interpolated attributes
        (zero where uncovered), or ``None`` when no attributes were given.
    """
    tri = np.asarray(tri_f32, dtype=np.float64)
    coef, _ = barycentric_coefficients(tri)
    face_out = np.full(resolution * resolution, -1, dtype=np.int32)
    affine = None if attrs_fkc is None else _affine(coef, attrs_fkc)
    n_ch = 0 if affine is None else affine.shape[0]
    attr_out = np.zeros((n_ch, resolution * resolution), np.float32)
    for face, row, j0, n in scanline_spans(tri, coef, resolution):
        run, pi, pj = expand_spans(row, j0, n)
        pix = pi * resolution + pj
        face_out[pix] = face[run]
        if affine is not None:
            f = face[run]
            x, y = pj + 0.5, pi + 0.5
            for ch in range(n_ch):
                attr_out[ch, pix] = affine[ch, 0, f] * x + affine[ch, 1, f] * y + affine[ch, 2, f]
    face_rr = face_out.reshape(resolution, resolution)
    if affine is None:
        return face_rr, None
    return face_rr, np.moveaxis(attr_out.reshape(n_ch, resolution, resolution), 0, -1)


def rasterize_reduced(
    tri_f32: np.ndarray,
    resolution: int,
    factor: int,
    attrs_fkc: np.ndarray,
    want_mask: bool = False,
    coef_f33: np.ndarray | None = None,
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
    """Rasterise on the base grid and average straight into ``factor x factor`` blocks.

    Equivalent to :func:`rasterize` followed by :func:`block_reduce`, but each
    run is split only at block borders: an affine attribute summed over a
    piece of run is its value at the piece's middle times its length, so no
    per-pixel work is done (unless the base-grid mask is asked for).

    Args:
        tri_f32: ``(F, 3, 2)`` corners in base pixels.
        resolution: base grid side ``B``.
        factor: block size; the output side is ``B / factor``.
        attrs_fkc: ``(F, 3, C)`` corner values.
        want_mask: also return the ``(B, B)`` coverage of the base grid.
        coef_f33: the faces' :func:`barycentric_coefficients`, if already known.

    Returns:
        ``(mask_bb, mean_rrc, coverage_rr, face_rr)``: base-grid coverage (or
        ``None``), mean of the covered base pixels of each block (zero where
        none), the covered fraction of each block, and one face covering part
        of each block (``-1`` where none).
    """
    tri = np.asarray(tri_f32, dtype=np.float64)
    coef = barycentric_coefficients(tri)[0] if coef_f33 is None else coef_f33
    r = resolution // factor
    affine = _affine(coef, attrs_fkc)
    n_ch = affine.shape[0]
    mask = np.zeros(resolution * resolution, dtype=bool) if want_mask else None
    sums = np.zeros((n_ch, r * r))
    count = np.zeros(r * r)
    face_w = np.full(r * r, -1, dtype=np.int32)
    for face, row, j0, n in scanline_spans(tri, coef, resolution):
        if mask is not None:
            _, pi, pj = expand_spans(row, j0, n)
            mask[pi * resolution + pj] = True
        b0 = j0 // factor
        pieces = (j0 + n - 1) // factor - b0 + 1
        run = np.repeat(np.arange(len(n)), pieces)
        blk_col = np.arange(len(run)) + np.repeat(b0 - (np.cumsum(pieces) - pieces), pieces)
        s = np.maximum(j0[run], blk_col * factor)
        e = np.minimum(j0[run] + n[run] - 1, blk_col * factor + factor - 1)
        length = (e - s + 1).astype(np.float64)
        xm = 0.5 * (s + e) + 0.5
        y = row[run] + 0.5
        blk = (row[run] // factor) * r + blk_col
        f = face[run]
        count += np.bincount(blk, weights=length, minlength=r * r)
        for ch in range(n_ch):
            val = affine[ch, 0, f] * xm + affine[ch, 1, f] * y + affine[ch, 2, f]
            sums[ch] += np.bincount(blk, weights=length * val, minlength=r * r)
        face_w[blk] = face[run]
    mean = sums / np.maximum(count, 1)
    coverage = np.minimum(count / factor**2, 1.0)
    return (
        None if mask is None else mask.reshape(resolution, resolution),
        np.moveaxis(mean.reshape(n_ch, r, r), 0, -1).astype(np.float32),
        coverage.reshape(r, r).astype(np.float32),
        face_w.reshape(r, r),
    )


def block_reduce(values_rrc: np.ndarray, mask_rr: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Average values over ``factor x factor`` blocks, counting only masked pixels.

    Returns:
        ``(mean, coverage)``: ``(R/f, R/f, C)`` mean of the masked pixels of
        each block (zero where none) and ``(R/f, R/f)`` fraction of masked pixels.
    """
    r = values_rrc.shape[0] // factor
    cnt = mask_rr.reshape(r, factor, r, factor).sum(axis=(1, 3), dtype=np.float32)
    masked = np.where(mask_rr[..., None], values_rrc, 0).astype(np.float32, copy=False)
    s = masked.reshape(r, factor, r, factor, -1).sum(axis=(1, 3))
    mean = s / np.maximum(cnt, 1)[..., None]
    return mean, cnt / factor**2


def dilate(
    pos_rr3: np.ndarray,
    coverage_rr: np.ndarray,
    face_rr: np.ndarray,
    coef_f33: np.ndarray,
    tri_pos_f33: np.ndarray,
    factor: int,
    max_extrapolate: float = 2.0,
) -> np.ndarray:
    """Fill the background of a position map from the charts.

    Pixels not fully covered by charts that lie within ``max_extrapolate``
    pixels of a covered pixel take the *linear extension* of the nearest
    covered face, evaluated at their centre, so that bilinear lookups between
    an inside and an outside pixel land on the surface. The remaining
    background takes the value of the nearest filled pixel (plain dilation).
    A linear extension that strays far from its source (slivers) falls back to
    plain dilation.

    Args:
        pos_rr3: ``(R, R, 3)`` block-mean positions (valid where coverage > 0).
        coverage_rr: ``(R, R)`` covered fraction of each pixel.
        face_rr: ``(R, R)`` a face covering part of each pixel (``-1`` where none).
        coef_f33: barycentric coefficients of the faces in *base* pixels.
        tri_pos_f33: ``(F, 3, 3)`` 3D corners of the faces.
        factor: base pixels per pixel of ``pos_rr3``.
        max_extrapolate: reach of the linear extension, in pixels.

    Returns:
        ``(R, R, 3)`` float32 positions defined everywhere.
    """
    out = pos_rr3.astype(np.float32, copy=True)
    covered = coverage_rr > 0
    if not covered.any():
        return out
    dist, (qi, qj) = ndimage.distance_transform_edt(~covered, return_indices=True)
    near = (coverage_rr < 1.0) & (dist <= max_extrapolate)
    ii, jj = np.nonzero(near)
    src_i, src_j = qi[ii, jj], qj[ii, jj]
    face = face_rr[src_i, src_j]
    x = (jj + 0.5) * factor
    y = (ii + 0.5) * factor
    c = coef_f33[face]
    w = c[:, :, 0] * x[:, None] + c[:, :, 1] * y[:, None] + c[:, :, 2]
    ext = np.einsum("nk,nkc->nc", w, tri_pos_f33[face])
    src = pos_rr3[src_i, src_j]
    edge = tri_pos_f33[face] - np.roll(tri_pos_f33[face], 1, axis=1)
    step = np.linalg.norm(edge, axis=2).max(axis=1)  # the face's longest edge
    reach = (dist[ii, jj] + 1.0) * factor
    span = np.abs(c[:, :, :2]).sum(axis=2).max(axis=1)  # barycentric change per base px
    ok = np.linalg.norm(ext - src, axis=1) <= 3.0 * reach * span * step + 1e-9
    out[ii[ok], jj[ok]] = ext[ok]
    filled = covered.copy()
    filled[ii[ok], jj[ok]] = True
    _, (fi, fj) = ndimage.distance_transform_edt(~filled, return_indices=True)
    return out[fi, fj]
