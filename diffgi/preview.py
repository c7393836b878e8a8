"""A picture of a geometry image a person can look at: position | TSDF | charts.

- Position: XYZ normalised by the image's bounding box to RGB; background dimmed.
- TSDF: blue inside, red outside, fading to white at the zero level, with the
  zero level and the truncation drawn as dark lines.
- Charts: one colour per chart.
"""

from __future__ import annotations

import os

import numpy as np

from diffgi.geometry_image import GeometryImage
from diffgi.image_io import write_image

_PALETTE = np.array(
    [
        [230, 159, 0], [86, 180, 233], [0, 158, 115], [240, 228, 66], [0, 114, 178],
        [213, 94, 0], [204, 121, 167], [120, 120, 120], [153, 102, 51], [102, 204, 153],
    ],
    dtype=np.float32,
)


def _edges(mask: np.ndarray) -> np.ndarray:
    e = np.zeros_like(mask)
    e[:-1] |= mask[:-1] != mask[1:]
    e[:, :-1] |= mask[:, :-1] != mask[:, 1:]
    return e


def preview_image(gi: GeometryImage, tile: int = 512) -> np.ndarray:
    """Render the preview as ``(tile, 3 * tile + 2 * gap, 3)`` uint8 RGB.

    Each tile is the geometry image scaled (nearest) to at least ``tile`` pixels.
    """
    r = gi.resolution
    scale = max(1, int(np.ceil(tile / r)))
    inside = gi.tsdf > 0
    pos = gi.position.transpose(1, 2, 0)
    lo = pos[inside].min(axis=0) if inside.any() else pos.reshape(-1, 3).min(axis=0)
    hi = pos[inside].max(axis=0) if inside.any() else pos.reshape(-1, 3).max(axis=0)
    rgb = np.clip((pos - lo) / np.maximum(hi - lo, 1e-12), 0, 1) * 255
    rgb = np.where(inside[..., None], rgb, rgb * 0.25 + 20)

    t = np.clip(gi.tsdf / gi.meta.truncation, -1, 1)[..., None]
    blue, red, white = np.array([40, 90, 200.0]), np.array([200, 60, 40.0]), np.array([250, 250, 250.0])
    tsdf_rgb = np.where(t > 0, white + t * (blue - white), white + (-t) * (red - white))

    charts = np.full((r, r, 3), 30.0)
    ids = gi.chart
    charts[ids >= 0] = _PALETTE[ids[ids >= 0] % len(_PALETTE)]

    tiles = []
    for img in (rgb, tsdf_rgb, charts):
        big = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
        tiles.append(big)
    # contour lines drawn at the upscaled resolution for crisp edges
    t_big = np.repeat(np.repeat(gi.tsdf, scale, axis=0), scale, axis=1)
    zero = _edges(t_big > 0)
    band = _edges(t_big >= gi.meta.truncation - 1e-3) | _edges(t_big <= -gi.meta.truncation + 1e-3)
    tiles[1][band] = (150, 150, 150)
    tiles[1][zero] = (0, 0, 0)
    tiles[0][zero] = (255, 255, 255)
    gap = np.full((tiles[0].shape[0], 8, 3), 255.0)
    out = np.concatenate([tiles[0], gap, tiles[1], gap, tiles[2]], axis=1)
    return out.astype(np.uint8)


def save_png(path: str | os.PathLike[str], rgb_hw3: np.ndarray) -> None:
    """Write an ``(H, W, 3)`` uint8 image as PNG atomically (OpenImageIO)."""
    import OpenImageIO as oiio

    h, w = rgb_hw3.shape[:2]
    write_image(path, rgb_hw3.astype(np.uint8), oiio.ImageSpec(w, h, 3, oiio.UINT8))


def save_preview(gi: GeometryImage, path: str | os.PathLike[str], tile: int = 512) -> None:
    """Render :func:`preview_image` and write it as PNG."""
    save_png(path, preview_image(gi, tile))
