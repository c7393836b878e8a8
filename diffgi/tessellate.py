"""The occupancy baseline: Omages-style tessellation of valid pixels.

Every valid pixel centre (occupancy > 0.5, or TSDF > 0) is a vertex; each
2x2 block of pixels gives two triangles when all four are valid and one when
exactly three are (the triangle of the three). Vertex positions are the
position map itself, so the differentiable form carries gradients to the
positions (the occupancy is a discrete choice, as in the paper's ablation).
Faces are counter-clockwise in UV, like :mod:`diffgi.dms`.
"""

from __future__ import annotations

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
        A :class:`~diffgi.dms.DMSMesh` (``boundary_v`` marks vertices on
        boundary edges of the tessellation); empty when nothing is valid.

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
    with torch.no_grad():
        flat = valid.reshape(-1)
        idx = torch.nonzero(flat).squeeze(1)
        vid = torch.full((r * r,), -1, dtype=torch.int64)
        vid[idx] = torch.arange(len(idx))
        vid = vid.view(r, r)
        v8 = valid.to(torch.uint8)
        case = v8[:-1, :-1] + 2 * v8[:-1, 1:] + 4 * v8[1:, 1:] + 8 * v8[1:, :-1]
        corners = (vid[:-1, :-1], vid[:-1, 1:], vid[1:, 1:], vid[1:, :-1])
        faces = []
        for code, tris in _CASES.items():
            sel = case == code
            ids = [c[sel] for c in corners]
            faces += [torch.stack([ids[a], ids[b], ids[c]], dim=1) for a, b, c in tris]
        faces_f3 = torch.cat(faces) if faces else torch.zeros(0, 3, dtype=torch.int64)
        boundary = _boundary_vertices(faces_f3, len(idx))
        xy = _pixel_centres(1, r, position.dtype).index_select(0, idx)
        chart_v = (
            torch.full((len(idx),), -1, dtype=torch.int64) if chart is None
            else torch.as_tensor(chart).reshape(-1).to(torch.int64)[idx]
        )
    verts = position.permute(1, 2, 0).reshape(-1, 3).index_select(0, idx)
    return DMSMesh(verts, faces_f3, xy, chart_v, boundary, r)


def _boundary_vertices(faces_f3: torch.Tensor, n_verts: int) -> torch.Tensor:
    """Vertices on edges used by exactly one face."""
    out = torch.zeros(n_verts, dtype=torch.bool)
    if len(faces_f3) == 0:
        return out
    e = torch.cat([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]])
    key = torch.minimum(e[:, 0], e[:, 1]) * n_verts + torch.maximum(e[:, 0], e[:, 1])
    uniq, counts = torch.unique(key, return_counts=True)
    once = uniq[counts == 1]
    out[once // n_verts] = True
    out[once % n_verts] = True
    return out
