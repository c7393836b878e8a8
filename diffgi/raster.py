"""Vectorised rasterisation of UV triangles and dilation of the position map.

All coordinates are canvas pixels (``x`` right, ``y`` down); pixel ``(i, j)``
is covered by a triangle when its centre ``(j + 0.5, i + 0.5)`` lies inside
(edges inclusive). No per-pixel Python loops: the covered run of every
triangle on every pixel row is found in closed form and expanded with
``repeat``/``cumsum`` arithmetic.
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


def _runs(tri: np.ndarray, resolution: int, attrs_fkc: np.ndarray | None) -> Iterator[tuple]:
    """Covered pixels, chunk by chunk: ``(face_m, i_m, j_m, attr_mc)``.

    For every triangle and every pixel row it spans, the covered run of pixels
    is found from the three edge inequalities, then runs are expanded into
    pixels; attributes are affine in ``(x, y)`` within a face, so each run
    needs one evaluation and a per-pixel step.
    """
    coef, valid = barycentric_coefficients(tri)
    # attribute = ax * x + ay * y + a0, per face and channel: (F, C, 3)
    affine = None if attrs_fkc is None else np.einsum("fkc,fkd->fcd", attrs_fkc, coef)
    idx = np.flatnonzero(valid)
    r0 = np.clip(np.ceil(tri[idx, :, 1].min(axis=1) - 0.5), 0, resolution).astype(np.int64)
    r1 = np.clip(np.floor(tri[idx, :, 1].max(axis=1) - 0.5), -1, resolution - 1).astype(np.int64)
    rows = np.maximum(r1 - r0 + 1, 0)
    ends = np.cumsum(rows)
    start = 0
    tol = 1e-9
    while start < len(idx):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + _CHUNK // 8, side="right")), start + 1)
        nrow = rows[start:stop]
        total = int(nrow.sum())
        faces = idx[start:stop]
        row0 = r0[start:stop]
        start = stop
        if total == 0:
            continue
        face = np.repeat(faces, nrow)
        i = np.repeat(row0, nrow) + np.arange(total) - np.repeat(np.cumsum(nrow) - nrow, nrow)
        y = i + 0.5
        c = coef[face]  # (P, 3, 3)
        a = c[:, :, 0]
        rest = c[:, :, 1] * y[:, None] + c[:, :, 2]  # w_k = a_k * x + rest_k >= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = -rest / a
        xl = np.where(a > 0, bound, -np.inf).max(axis=1)
        xr = np.where(a < 0, bound, np.inf).min(axis=1)
        flat_ok = np.where(a == 0, rest >= -tol, True).all(axis=1)
        j0 = np.maximum(np.ceil(xl - 0.5 - tol), 0)
        j1 = np.minimum(np.floor(xr - 0.5 + tol), resolution - 1)
        good = flat_ok & np.isfinite(j0) & np.isfinite(j1)
        n = np.where(good, np.maximum(j1 - j0 + 1, 0), 0).astype(np.int64)
        j0 = np.where(n > 0, j0, 0).astype(np.int64)
        m = int(n.sum())
        if m == 0:
            continue
        run_start = np.cumsum(n) - n  # index of each run's first pixel
        seq = np.arange(m)
        pi = np.repeat(i, n)
        pj = seq + np.repeat(j0 - run_start, n)
        pf = np.repeat(face, n)
        attr = None
        if affine is not None:
            aff = affine[face]  # (P, C, 3)
            # value at pixel p of a run = first + (p - run_start) * ax
            first = aff[:, :, 0] * (j0 - run_start + 0.5)[:, None] + aff[:, :, 1] * y[:, None] + aff[:, :, 2]
            seqf = seq.astype(np.float64)
            attr = [np.repeat(first[:, ch], n) + seqf * np.repeat(aff[:, ch, 0], n) for ch in range(aff.shape[1])]
        yield pf, pi, pj, attr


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
        (``-1`` where none; on a shared edge the later face wins) and
        ``(R, R, C)`` float32 interpolated attributes (zero where uncovered),
        or ``None`` when no attributes were given.
    """
    tri = np.asarray(tri_f32, dtype=np.float64)
    face_out = np.full(resolution * resolution, -1, dtype=np.int32)
    n_ch = 0 if attrs_fkc is None else attrs_fkc.shape[2]
    attr_out = np.zeros((n_ch, resolution * resolution), np.float32)
    for pf, pi, pj, attr in _runs(tri, resolution, attrs_fkc):
        pix = pi * resolution + pj
        face_out[pix] = pf
        for ch in range(n_ch):
            attr_out[ch, pix] = attr[ch]
    face_rr = face_out.reshape(resolution, resolution)
    if attrs_fkc is None:
        return face_rr, None
    return face_rr, np.moveaxis(attr_out.reshape(n_ch, resolution, resolution), 0, -1)


def rasterize_reduced(
    tri_f32: np.ndarray, resolution: int, factor: int, attrs_fkc: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rasterise on the base grid and average straight into ``factor x factor`` blocks.

    Equivalent to :func:`rasterize` followed by :func:`block_reduce`, without
    materialising the base-grid attribute image.

    Args:
        tri_f32: ``(F, 3, 2)`` corners in base pixels.
        resolution: base grid side ``B``.
        factor: block size; the output side is ``B / factor``.
        attrs_fkc: ``(F, 3, C)`` corner values.

    Returns:
        ``(mask_bb, mean_rrc, coverage_rr, face_rr)``: base-grid coverage,
        mean of the covered base pixels of each block (zero where none), the
        covered fraction of each block, and one face covering part of each
        block (``-1`` where none).
    """
    tri = np.asarray(tri_f32, dtype=np.float64)
    r = resolution // factor
    n_ch = attrs_fkc.shape[2]
    mask = np.zeros(resolution * resolution, dtype=bool)
    sums = np.zeros((n_ch, r * r))
    count = np.zeros(r * r)
    face_w = np.full(r * r, -1, dtype=np.int32)
    for pf, pi, pj, attr in _runs(tri, resolution, attrs_fkc):
        mask[pi * resolution + pj] = True
        blk = (pi // factor) * r + pj // factor
        count += np.bincount(blk, minlength=r * r)
        for ch in range(n_ch):
            sums[ch] += np.bincount(blk, weights=attr[ch], minlength=r * r)
        face_w[blk] = pf
    # pixels on an edge shared by two faces were counted twice: renormalise by
    # the true coverage, which the base mask holds.
    cov = mask.reshape(r, factor, r, factor).sum(axis=(1, 3), dtype=np.float64).ravel()
    mean = sums / np.maximum(count, 1)
    return (
        mask.reshape(resolution, resolution),
        np.moveaxis(mean.reshape(n_ch, r, r), 0, -1).astype(np.float32),
        (cov / factor**2).reshape(r, r).astype(np.float32),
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
