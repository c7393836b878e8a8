"""Geometry images as network tensors: positions normalised to [-1, 1], TSDF divided by the truncation."""

from __future__ import annotations

import numpy as np
import torch

from diffgi.geometry_image import GeometryImage


def to_tensor(gi: GeometryImage) -> torch.Tensor:
    """``(4, R, R)`` float32: ``(P - center) / scale`` and ``tsdf / truncation``."""
    center = np.asarray(gi.meta.center, dtype=np.float32)[:, None, None]
    pos = (gi.position - center) / np.float32(gi.meta.scale)
    return torch.from_numpy(np.concatenate([pos, gi.tsdf[None] / np.float32(gi.meta.truncation)]).astype(np.float32))


def from_tensor(x: torch.Tensor, like: GeometryImage) -> GeometryImage:
    """The inverse of :func:`to_tensor`, with ``like``'s metadata; chart ids follow the new TSDF."""
    a = x.detach().cpu().numpy().astype(np.float32)
    center = np.asarray(like.meta.center, dtype=np.float32)[:, None, None]
    pos = a[:3] * np.float32(like.meta.scale) + center
    tsdf = np.clip(a[3] * like.meta.truncation, -like.meta.truncation, like.meta.truncation).astype(np.float32)
    chart = np.full(tsdf.shape, -1, dtype=np.int32)
    known = like.chart >= 0
    if known.any():
        from scipy import ndimage

        _, (qi, qj) = ndimage.distance_transform_edt(~known, return_indices=True)
        chart = np.where(tsdf > 0, like.chart[qi, qj], -1).astype(np.int32)  # nearest chart of the reference
    return GeometryImage(pos.astype(np.float32), tsdf, chart, like.meta)
