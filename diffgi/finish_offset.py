"""What a drape's finish (smoothing, relax, push-out) did, as a displacement per geometry-image pixel, so that the
preview of a local edit can start from it.

A full drape's finish moves its vertices from the decoded positions by up to a few centimetres (the relax pulls the
edges to the pattern's lengths, the push-out lifts the cloth off the body). A preview skips the finish to be quick,
so without help its held panels would show the unfinished decode: the garment jumps when the preview appears and
again when the full drape replaces it. :func:`finish_offset` spreads the finish's per-vertex displacement back onto
the pixels the vertices blend (the transpose of the mesh plan's blend, normalised), filled outward to every pixel
from the nearest one a vertex uses; :func:`carried` gives it at a preview's mesh resolution, to add to the preview's
positions before they are meshed.
"""

from __future__ import annotations

import numpy as np


def finish_offset(blend, decoded_v3: np.ndarray, finished_v3: np.ndarray, resolution: int) -> np.ndarray:
    """``(3, r, r)`` float32 metres: the finish's displacement at each pixel of the mesh's position map.

    Args:
        blend: the mesh plan's ``(V, r r)`` sparse blend of pixels into vertices.
        decoded_v3: ``(V, 3)`` the vertices before the finish (``blend @`` the decoded positions).
        finished_v3: ``(V, 3)`` the vertices after it.
        resolution: ``r``.

    Each pixel a vertex blends gets the blend-weighted mean displacement of its vertices; every other pixel that
    of the nearest such pixel (so a panel that grows in an edit carries its edge's displacement on).
    """
    from scipy import ndimage

    d = np.asarray(finished_v3, dtype=np.float64) - np.asarray(decoded_v3, dtype=np.float64)
    bt = blend.T.tocsr()
    weight = np.asarray(bt @ np.ones(len(d))).reshape(resolution, resolution)
    spread = np.asarray(bt @ d).reshape(resolution, resolution, 3)
    used = weight > 1e-9
    out = np.zeros((resolution, resolution, 3))
    if not used.any():
        return out.transpose(2, 0, 1).astype(np.float32)
    out[used] = spread[used] / weight[used, None]
    if not used.all():
        _, (rows, cols) = ndimage.distance_transform_edt(~used, return_indices=True)
        out = out[rows, cols]
    return np.ascontiguousarray(out.transpose(2, 0, 1), dtype=np.float32)


def carried(offset_3rr: np.ndarray, resolution: int) -> np.ndarray:
    """``(3, resolution, resolution)`` an offset map at another power-of-two resolution: averaged over the pixels a
    coarse pixel covers, or repeated into the pixels a fine one splits into.

    Raises:
        ValueError: resolutions whose ratio is not a whole number.
    """
    from diffgi.plan_ahead import downsample

    have = offset_3rr.shape[-1]
    if have >= resolution:
        return downsample(offset_3rr, resolution)
    f = resolution // have
    if f * have != resolution:
        raise ValueError(f"a {have}^2 offset map does not repeat into {resolution}^2 pixels")
    return np.repeat(np.repeat(offset_3rr, f, axis=1), f, axis=2)


def upsampled(offset_3rr: np.ndarray, resolution: int) -> np.ndarray:
    """``(3, resolution, resolution)`` float32: a coarser offset map interpolated bilinearly between its pixel
    centres (held beyond the outer ones), for a finish made on a coarser mesh and carried onto the full one.

    Raises:
        ValueError: a map that is not coarser by a whole factor.
    """
    from scipy import ndimage

    have = offset_3rr.shape[-1]
    f = resolution // have
    if f < 1 or f * have != resolution:
        raise ValueError(f"a {have}^2 offset map does not upsample to {resolution}^2 pixels")
    if f == 1:
        return np.asarray(offset_3rr, dtype=np.float32)
    return ndimage.zoom(np.asarray(offset_3rr, dtype=np.float32), (1, f, f), order=1, mode="nearest",
                        grid_mode=True).astype(np.float32)
