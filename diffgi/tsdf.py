"""2D truncated signed distance fields of chart regions.

Sign convention: positive inside a chart, negative outside. Distances are in
pixels of the grid they are evaluated on, clamped at ``+-truncation``.

Two methods:
- :func:`edt_tsdf`: Euclidean distance transform of a rasterised mask (the
  paper's method); the zero level is within half a pixel of the true contour.
- :func:`exact_tsdf`: exact distance from each pixel centre to the boundary
  segments (vector outlines, or the boundary edges of a mesh chart in UV),
  evaluated only inside the truncation band, with the values next to the
  outline snapped so that the interpolated zero level lies on the outline.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

_WINDOW_BATCH = 2_000_000  # (segment, pixel) pairs per batch in exact_tsdf


def edt_tsdf(mask_rr: np.ndarray, truncation: float) -> np.ndarray:
    """Signed distance of a binary mask by EDT, in pixels.

    A pixel's distance to the contour is its distance to the nearest pixel of
    the other class minus half a pixel (the contour runs between centres).

    Args:
        mask_rr: ``(R, R)`` bool, ``True`` inside.
        truncation: clamp in pixels.

    Returns:
        ``(R, R)`` float32 signed distance.
    """
    mask = np.asarray(mask_rr, dtype=bool)
    if not mask.any():
        return np.full(mask.shape, -truncation, dtype=np.float32)
    if mask.all():
        return np.full(mask.shape, truncation, dtype=np.float32)
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    sdf = np.where(mask, inside - 0.5, 0.5 - outside)
    return np.clip(sdf, -truncation, truncation).astype(np.float32)


def downsample(field_rr: np.ndarray, factor: int) -> np.ndarray:
    """Box-filter a field by an integer factor (area average, no aliasing of a linear field).

    A box average of ``factor x factor`` base pixels is centred exactly on the
    coarse pixel's centre, so a locally linear TSDF keeps its zero level.
    """
    if factor == 1:
        return field_rr.astype(np.float32, copy=True)
    r = field_rr.shape[0] // factor
    return field_rr.reshape(r, factor, r, factor).mean(axis=(1, 3)).astype(np.float32)


def subdivide_segments(segments_s22: np.ndarray, max_length: float) -> np.ndarray:
    """Split segments so that none is longer than ``max_length``; ``(S', 2, 2)``."""
    seg = np.asarray(segments_s22, dtype=np.float64).reshape(-1, 2, 2)
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    n = np.maximum(np.ceil(length / max_length).astype(np.int64), 1)
    owner = np.repeat(np.arange(len(seg)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    t0 = (k / n[owner])[:, None]
    t1 = ((k + 1) / n[owner])[:, None]
    a, d = seg[owner, 0], seg[owner, 1] - seg[owner, 0]
    return np.stack([a + t0 * d, a + t1 * d], axis=1)


def point_segment_distance(p_n2: np.ndarray, seg_nk22: np.ndarray) -> np.ndarray:
    """Distance from each point to each of its ``k`` candidate segments; ``(N, k)``."""
    a = seg_nk22[:, :, 0]
    d = seg_nk22[:, :, 1] - a
    ap = p_n2[:, None, :] - a
    dd = (d * d).sum(axis=2)
    t = np.clip((ap * d).sum(axis=2) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    diff = ap - t[..., None] * d
    return np.sqrt((diff * diff).sum(axis=2))


def exact_tsdf(
    segments_s22: np.ndarray, inside_rr: np.ndarray, truncation: float, snap: bool = True
) -> np.ndarray:
    """Exact signed distance from pixel centres to boundary segments, in pixels.

    Each segment (split to at most one pixel long) measures its distance to
    the pixel centres of a small window around it, wide enough to reach every
    centre closer than ``truncation``; each pixel keeps the smallest. With
    ``snap`` (the default) the values next to the outline are then adjusted by
    :func:`snap_zero_level`, so that the zero level of the bilinear
    (marching-squares) reconstruction passes through the outline's true
    crossings of the grid, corners included.

    Args:
        segments_s22: ``(S, 2, 2)`` boundary segments ``(x, y)`` in pixels of
            the ``R x R`` grid (``x`` right, ``y`` down).
        inside_rr: ``(R, R)`` bool, whether each pixel centre is inside.
        truncation: clamp in pixels.
        snap: place the zero level exactly on the outline (see above).

    Returns:
        ``(R, R)`` float32 signed distance; exact within the band (up to the
        snapping next to the outline), ``+-truncation`` beyond.
    """
    inside = np.asarray(inside_rr, dtype=bool)
    res = inside.shape[0]
    dist = np.full(res * res, float(truncation))
    seg = subdivide_segments(segments_s22, 1.0)
    if len(seg):
        longest = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).max()
        # a centre within `truncation` of a segment lies in this window from its corner
        width = int(np.ceil(2 * truncation + longest + 1)) + 1
        off = np.arange(width)
        step = max(1, _WINDOW_BATCH // width**2)
        for s0 in range(0, len(seg), step):
            _window_distances(seg[s0 : s0 + step], off, res, float(truncation), dist)
    sdf = np.where(inside, dist.reshape(res, res), -dist.reshape(res, res))
    if snap and len(seg):
        sdf = snap_zero_level(sdf, segments_s22, inside)
    return np.clip(sdf, -truncation, truncation).astype(np.float32)


def _window_distances(seg: np.ndarray, off: np.ndarray, res: int, truncation: float, dist: np.ndarray) -> None:
    """Lower ``dist`` (flat ``R * R``) to each segment's distance over its window of pixel centres."""
    lo = seg.min(axis=1)
    jj = np.floor(lo[:, 0] - truncation - 0.5).astype(np.int64)[:, None] + off  # (S, W)
    ii = np.floor(lo[:, 1] - truncation - 0.5).astype(np.int64)[:, None] + off
    a = seg[:, 0]
    d = seg[:, 1] - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)[:, None, None]
    px = (jj + 0.5 - a[:, :1])[:, None, :]  # (S, 1, W): x offsets from the start
    py = (ii + 0.5 - a[:, 1:])[:, :, None]  # (S, W, 1)
    dx, dy = d[:, 0, None, None], d[:, 1, None, None]
    t = np.clip((px * dx + py * dy) / dd, 0.0, 1.0)
    ex, ey = px - t * dx, py - t * dy
    dval = np.sqrt(ex * ex + ey * ey)  # (S, W, W)
    i_b = np.broadcast_to(ii[:, :, None], dval.shape)
    j_b = np.broadcast_to(jj[:, None, :], dval.shape)
    ok = (dval < truncation) & (i_b >= 0) & (i_b < res) & (j_b >= 0) & (j_b < res)
    np.minimum.at(dist, i_b[ok] * res + j_b[ok], dval[ok])


def polygon_mask(segments_s22: np.ndarray, resolution: int) -> np.ndarray:
    """Even-odd inside test of pixel centres against closed outlines given as segments.

    Args:
        segments_s22: ``(S, 2, 2)`` segments of one or more closed outlines, in pixels.
        resolution: grid side ``R``.

    Returns:
        ``(R, R)`` bool, ``True`` where the pixel centre is inside.
    """
    seg = np.asarray(segments_s22, dtype=np.float64).reshape(-1, 2, 2)
    y0, y1 = seg[:, 0, 1], seg[:, 1, 1]
    lo, hi = np.minimum(y0, y1), np.maximum(y0, y1)
    # rows whose centre y = i + 0.5 satisfies lo <= y < hi
    i0 = np.clip(np.ceil(lo - 0.5).astype(np.int64), 0, resolution)
    i1 = np.clip(np.ceil(hi - 0.5).astype(np.int64), 0, resolution)
    n = np.maximum(i1 - i0, 0)
    owner = np.repeat(np.arange(len(seg)), n)
    rows = i0[owner] + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    yc = rows + 0.5
    a, b = seg[owner, 0], seg[owner, 1]
    t = (yc - a[:, 1]) / (b[:, 1] - a[:, 1])
    x = a[:, 0] + t * (b[:, 0] - a[:, 0])
    col = np.clip(np.floor(x - 0.5).astype(np.int64) + 1, 0, resolution)
    toggles = np.zeros((resolution, resolution + 1), dtype=np.int32)
    np.add.at(toggles, (rows, col), 1)
    return (np.cumsum(toggles, axis=1)[:, :resolution] % 2).astype(bool)


def grid_crossings(segments_s22: np.ndarray, inside_rr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the outline crosses the grid edges between pixel centres of opposite sign.

    Args:
        segments_s22: ``(S, 2, 2)`` outline segments in pixels.
        inside_rr: ``(R, R)`` inside test of the pixel centres.

    Returns:
        ``(a_n, b_n, t_n)``: flat indices of the two pixel centres of each
        crossed grid edge and the fraction ``t`` from ``a`` to ``b`` at which the
        outline crosses it (the crossing nearest ``a`` if there are several).
        Grid edges whose crossing is not found numerically are left out.
    """
    inside = np.asarray(inside_rr, dtype=bool)
    res = inside.shape[0]
    flat = np.arange(res * res).reshape(res, res)
    h = inside[:, :-1] != inside[:, 1:]
    v = inside[:-1, :] != inside[1:, :]
    a = np.concatenate([flat[:, :-1][h], flat[:-1, :][v]])
    b = np.concatenate([flat[:, 1:][h], flat[1:, :][v]])
    if len(a) == 0:
        return a, b, np.zeros(0)
    pa = np.stack([a % res + 0.5, a // res + 0.5], axis=1)
    pb = np.stack([b % res + 0.5, b // res + 0.5], axis=1)
    seg = subdivide_segments(segments_s22, 0.5)
    tree = cKDTree(seg.mean(axis=1))
    k = min(16, len(seg))
    _, idx = tree.query((pa + pb) / 2, k=k, distance_upper_bound=1.0)
    idx = idx.reshape(len(a), -1)
    ok = idx < len(seg)
    s = seg[np.where(ok, idx, 0)]  # (N, k, 2, 2)
    d = (pb - pa)[:, None, :]
    e = s[:, :, 1] - s[:, :, 0]
    w = s[:, :, 0] - pa[:, None, :]
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    hit = ok & (np.abs(den) > 1e-15) & (t >= 0) & (t <= 1) & (u >= -1e-12) & (u <= 1 + 1e-12)
    t = np.where(hit, t, np.inf).min(axis=1)
    found = np.isfinite(t)
    return a[found], b[found], t[found]


def snap_zero_level(
    sdf_rr: np.ndarray, segments_s22: np.ndarray, inside_rr: np.ndarray, weight: float = 1e3
) -> np.ndarray:
    """Adjust the values next to the outline so that linear interpolation crosses zero on it.

    A Euclidean distance is not linear near corners, so interpolating it
    between two pixel centres misplaces the zero crossing there (up to ~0.2 px
    at a right angle). This solves, in the least-squares sense, for values at
    the pixels of every crossed grid edge such that ``(1 - t) phi_a + t phi_b =
    0`` at the true crossing ``t``, while staying close to the distances
    (weight 1 against ``weight`` for the crossings). Away from corners the
    distances already satisfy this and barely move.

    Returns:
        ``(R, R)`` float32 field, equal to ``sdf_rr`` away from the outline.
    """
    from scipy.sparse import coo_matrix, identity
    from scipy.sparse.linalg import spsolve

    a, b, t = grid_crossings(segments_s22, inside_rr)
    out = np.asarray(sdf_rr, dtype=np.float64).copy()
    if len(a) == 0:
        return out.astype(np.float32)
    nodes, inv = np.unique(np.concatenate([a, b]), return_inverse=True)
    ia, ib = inv[: len(a)], inv[len(a):]
    rows = np.repeat(np.arange(len(a)), 2)
    cols = np.stack([ia, ib], axis=1).ravel()
    vals = np.stack([1.0 - t, t], axis=1).ravel()
    c = coo_matrix((vals, (rows, cols)), shape=(len(a), len(nodes))).tocsr()
    target = out.ravel()[nodes]
    lhs = (weight**2) * (c.T @ c) + identity(len(nodes), format="csr")
    phi = spsolve(lhs.tocsc(), target)
    # keep every value on its side of zero (the inside test decides the sign)
    sign = np.where(inside_rr.ravel()[nodes], 1.0, -1.0)
    phi = sign * np.maximum(sign * phi, 1e-6)
    flat = out.ravel()
    flat[nodes] = phi
    return flat.reshape(out.shape).astype(np.float32)
