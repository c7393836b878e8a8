"""Geometry images as network tensors: positions normalised to [-1, 1], TSDF divided by the truncation.

Two position frames:

- ``garment``: each garment's own bounding box (``gi.meta.center`` / ``scale``),
  right for reconstruction of arbitrary meshes (GarmageSet, ABO);
- ``body``: one fixed frame around the standard mannequin (:data:`BODY_FRAME`,
  metres, Y up, feet on ``y = 0``), so a generator learns where on the body a
  garment hangs and a drape comes back in metres without knowing its box.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from diffgi.geometry_image import BODY_FRAME, GeometryImage

FRAMES = ("garment", "body")


def frame_of(gi: GeometryImage, frame: str) -> tuple[tuple[float, float, float], float]:
    """The ``(center, scale)`` of a frame for ``gi``."""
    if frame not in FRAMES:
        raise ValueError(f"unknown position frame {frame!r}; choose {' or '.join(FRAMES)}")
    return (tuple(gi.meta.center), float(gi.meta.scale)) if frame == "garment" else BODY_FRAME


def to_tensor(gi: GeometryImage, frame: str = "garment") -> torch.Tensor:
    """``(4, R, R)`` float32: ``(P - center) / scale`` in the chosen frame and ``tsdf / truncation``."""
    c, s = frame_of(gi, frame)
    center = np.asarray(c, dtype=np.float32)[:, None, None]
    pos = (gi.position - center) / np.float32(s)
    return torch.from_numpy(np.concatenate([pos, gi.tsdf[None] / np.float32(gi.meta.truncation)]).astype(np.float32))


def in_frame(gi: GeometryImage, frame: str) -> GeometryImage:
    """``gi`` with its metadata's centre and scale set to the frame (the arrays unchanged)."""
    c, s = frame_of(gi, frame)
    return dataclasses.replace(gi, meta=dataclasses.replace(gi.meta, center=tuple(c), scale=float(s)))


def from_tensor(x: torch.Tensor, like: GeometryImage) -> GeometryImage:
    """The inverse of :func:`to_tensor`, with ``like``'s metadata; chart ids follow the new TSDF.

    For the ``body`` frame pass ``in_frame(like, "body")``.
    """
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
