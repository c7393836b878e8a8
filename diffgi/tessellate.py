"""The occupancy baseline: Omages-style tessellation of valid pixels.

Every valid pixel centre (occupancy > 0.5, or TSDF > 0) is a vertex; each
2x2 block of pixels gives two triangles when all four are valid and one when
exactly three are (the triangle of the three). Vertex positions are the
position map itself, so the differentiable form carries gradients to the
positions (the occupancy is a discrete choice, as in the paper's ablation).
Faces are counter-clockwise in UV, like :mod:`diffgi.dms`.
"""

from __future__ import annotations

import numpy as np
import torch

from diffgi.dms import DMSMesh, _pixel_centres

# triangles per 2x2 case (bits: 1 TL, 2 TR, 4 BR, 8 BL), local corners 0..3 as in dms_tables
_CASES = {
    15: ((0, 2, 1), (0, 3, 2)),
    7: ((0, 2, 1),),  # TL TR BR
    11: ((0, 3, 1),),  # TL TR BL
    13: ((0, 3, 2),),  # TL BR BL
    14: ((1, 3, 2),),  # TR BR BL
}


def tessellate(valid: torch.Tensor, position: torch.Tensor, chart: torch.Tensor | None = None) -> DMSMesh:
    """Tessellate the valid pixels of one geometry image.

    Args:
        valid: ``(R, R)`` bool occupancy.
        position: ``(3, R, R)`` position map (gradients flow to it).
        chart: optional ``(R, R)`` chart ids.

    Returns:
        A :class:`~diffgi.dms.DMSMesh` (``boundary_v`` marks vertices on the
        tessellation's open boundary); empty when nothing is valid.

    Raises:
        ValueError: shapes or dtypes that do not match.
    """
    valid = torch.as_tensor(valid)
    position = torch.as_tensor(position)
    if valid.dtype != torch.bool or valid.dim() != 2 or valid.shape[0] != valid.shape[1]:
        raise ValueError(f"valid must be a square (R, R) bool tensor, got {tuple(valid.shape)} {valid.dtype}")
    r = valid.shape[0]
    if tuple(position.shape) != (3, r, r) or not position.is_floating_point():
        raise ValueError(f"position must be a float (3, {r}, {r}) tensor, got {tuple(position.shape)}")
    if not bool(torch.isfinite(position.sum())):
        raise ValueError("position holds NaN or infinite values")
    dev = position.device
    m = valid.cpu().numpy()
    idx = np.flatnonzero(m)
    vid = np.full(r * r, -1, dtype=np.int64)
    vid[idx] = np.arange(len(idx))
    v8 = m.view(np.uint8)
    case = (v8[:-1, :-1] + 2 * v8[:-1, 1:] + 4 * v8[1:, 1:] + 8 * v8[1:, :-1]).reshape(-1)
    faces = []
    for code, tris in _CASES.items():
        cells = np.flatnonzero(case == code)
        p = cells + cells // (r - 1)  # top-left pixel of each cell
        corner = (vid[p], vid[p + 1], vid[p + r + 1], vid[p + r])
        faces += [np.stack([corner[a], corner[b], corner[c]], axis=1) for a, b, c in tris]
    faces_f3 = torch.from_numpy(np.concatenate(faces)).to(dev)
    idx_t = torch.from_numpy(idx).to(dev)
    boundary = torch.from_numpy(_boundary_pixels(case, r).reshape(-1)[idx]).to(dev)
    with torch.no_grad():
        xy = _pixel_centres(1, r, position.dtype, dev).index_select(0, idx_t)
        chart_v = (
            torch.full((len(idx),), -1, dtype=torch.int64, device=dev) if chart is None
            else torch.as_tensor(chart).reshape(-1).to(device=dev, dtype=torch.int64)[idx_t]
        )
    verts = position.permute(1, 2, 0).reshape(-1, 3).index_select(0, idx_t)
    return DMSMesh(verts, faces_f3, xy, chart_v, boundary, r)


def _boundary_pixels(case: np.ndarray, r: int) -> np.ndarray:
    """``(R, R)`` valid pixels not surrounded by the triangles around them.

    A pixel is interior when each of its four cells is full, or holds the
    single triangle whose missing corner is diagonally opposite the pixel.
    """
    c = case.reshape(r - 1, r - 1)
    covers = {  # cell covers the neighbourhood of its corner ...
        "tl": (c == 15) | (c == 11),
        "tr": (c == 15) | (c == 7),
        "br": (c == 15) | (c == 14),
        "bl": (c == 15) | (c == 13),
    }
    interior = np.zeros((r, r), dtype=bool)
    interior[1:-1, 1:-1] = covers["br"][:-1, :-1] & covers["bl"][:-1, 1:] & covers["tr"][1:, :-1] & covers["tl"][1:, 1:]
    return ~interior
