"""Normal maps of a mesh from four fixed views, differentiable in the vertex positions.

Orthographic cameras look at the reference cube ``[-1, 1]^3`` from the front
(``+z``), back, left (``-x``) and right (``+x``); ``y`` is up in every image.
Visibility (which face each pixel sees, a z-buffer) is found without
gradients by the scanline rasteriser of :mod:`diffgi.raster`; the pixel's
barycentric coordinates and the face normals are then recomputed in torch
from the vertex positions, so gradients reach the vertices through the
interpolated normals (the pure-torch path; the same outputs as a hardware
rasteriser up to edge pixels).

A pixel's value is the unit normal in world coordinates, flipped to face the
camera (garments are thin shells seen from both sides); background is 0.
"""

from __future__ import annotations

import numpy as np
import torch

from diffgi.raster import barycentric_coefficients, expand_spans, scanline_spans

VIEWS = ("front", "back", "left", "right")
# each view: image x axis, image y axis (up), direction towards the camera
_AXES = {
    "front": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "back": ((-1, 0, 0), (0, 1, 0), (0, 0, -1)),
    "left": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
    "right": ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
}


def _visible_faces(screen_v3: np.ndarray, faces_f3: np.ndarray, size: int) -> torch.Tensor:
    """``(size * size,)`` index of the nearest face at each pixel centre (``-1`` for background).

    ``screen_v3`` holds pixel ``x``, pixel ``y`` (down) and depth (larger is nearer).
    """
    tri = screen_v3[faces_f3]  # (F, 3, 3)
    coef, _ = barycentric_coefficients(tri[:, :, :2])
    best = torch.full((size * size,), -torch.inf, dtype=torch.float64)
    face_at = torch.full((size * size,), -1, dtype=torch.int64)
    depth_aff = np.einsum("fk,fkd->fd", tri[:, :, 2], coef)  # depth = a x + b y + c per face
    for face, row, j0, n in scanline_spans(tri[:, :, :2], coef, size):
        run, pi, pj = expand_spans(row, j0, n)
        f = face[run]
        d = torch.from_numpy(depth_aff[f, 0] * (pj + 0.5) + depth_aff[f, 1] * (pi + 0.5) + depth_aff[f, 2])
        pix = torch.from_numpy(pi * size + pj)
        best.scatter_reduce_(0, pix, d, reduce="amax")
        # the nearest face of this chunk wins where it ties the running best (ties: any of them)
        win = d >= best[pix]
        face_at[pix[win]] = torch.from_numpy(f)[win]
    return face_at


def nvdiffrast_available() -> bool:
    """Whether the nvdiffrast backend can run here (the package imports and CUDA is present)."""
    if not torch.cuda.is_available():
        return False
    try:
        import nvdiffrast.torch  # noqa: F401
    except ImportError:
        return False
    return True


def render_normals(
    verts_v3: torch.Tensor, faces_f3: torch.Tensor, size: int = 256, views: tuple[str, ...] = VIEWS,
    smooth: bool = True, backend: str = "auto",
) -> torch.Tensor:
    """Normal maps of a mesh (positions already in the ``[-1, 1]`` reference cube).

    ``backend``: ``torch`` (the scanline z-buffer here, any device),
    ``nvdiffrast`` (CUDA hardware-style rasterisation; depths must stay within
    ``[-2, 2]``) or ``auto`` (nvdiffrast for CUDA tensors when it imports).
    The two agree except on edge pixels (tested where both run).

    Args:
        verts_v3: ``(V, 3)`` float positions (gradients flow to them).
        faces_f3: ``(F, 3)`` int64 triangles.
        size: image side in pixels.
        views: which of ``front``, ``back``, ``left``, ``right``.
        smooth: interpolate area-weighted vertex normals (else flat face normals).
        backend: ``auto``, ``torch`` or ``nvdiffrast``.

    Returns:
        ``(len(views), size, size, 3)`` normals; zero where no face is seen.

    Raises:
        ValueError: bad shapes, dtypes, NaN positions or an unknown view.
    """
    if verts_v3.dim() != 2 or verts_v3.shape[1] != 3 or not verts_v3.is_floating_point():
        raise ValueError(f"verts must be a float (V, 3) tensor, got {tuple(verts_v3.shape)} {verts_v3.dtype}")
    if faces_f3.dim() != 2 or faces_f3.shape[1] != 3:
        raise ValueError(f"faces must be (F, 3), got {tuple(faces_f3.shape)}")
    if not bool(torch.isfinite(verts_v3.sum())):
        raise ValueError("verts hold NaN or infinite values")
    unknown = [v for v in views if v not in _AXES]
    if unknown:
        raise ValueError(f"unknown view(s) {unknown}; choose from {', '.join(VIEWS)}")
    if backend not in ("auto", "torch", "nvdiffrast"):
        raise ValueError(f"unknown backend {backend!r}; choose auto, torch or nvdiffrast")
    if backend == "nvdiffrast" and not nvdiffrast_available():
        raise ValueError("the nvdiffrast backend needs CUDA and the nvdiffrast package (pip install nvdiffrast)")
    faces = faces_f3.to(torch.int64)
    tri = verts_v3[faces]  # (F, 3, 3)
    face_n = torch.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], dim=1)  # area-weighted
    vn = torch.zeros_like(verts_v3).index_add(0, faces.reshape(-1), face_n.repeat_interleave(3, dim=0)) \
        if smooth else None
    if backend == "nvdiffrast" or (backend == "auto" and verts_v3.is_cuda and nvdiffrast_available()):
        return _render_nvdiffrast(verts_v3, faces, face_n, vn, size, views)
    out = []
    for view in views:
        ax, ay, az = (torch.tensor(a, dtype=verts_v3.dtype, device=verts_v3.device) for a in _AXES[view])
        # pixel coordinates: x right, y down; depth towards the camera
        sx = (verts_v3 @ ax + 1.0) * (size / 2)
        sy = (1.0 - verts_v3 @ ay) * (size / 2)
        sz = verts_v3 @ az
        with torch.no_grad():
            screen = torch.stack([sx, sy, sz], dim=1).detach().double().cpu().numpy()
            face_at = _visible_faces(screen, faces.cpu().numpy(), size).to(verts_v3.device)
        img = torch.zeros(size * size, 3, dtype=verts_v3.dtype, device=verts_v3.device)
        pix = torch.nonzero(face_at >= 0).squeeze(1)
        if len(pix):
            f = face_at[pix]
            px = (pix % size).to(verts_v3.dtype) + 0.5
            py = (pix // size).to(verts_v3.dtype) + 0.5
            a, b, c = (faces[f, k] for k in range(3))
            # barycentric coordinates in screen space, recomputed with gradients
            x0, y0, x1, y1, x2, y2 = sx[a], sy[a], sx[b], sy[b], sx[c], sy[c]
            area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
            area = torch.where(area.abs() < 1e-12, torch.full_like(area, 1e-12), area)
            w1 = ((px - x0) * (y2 - y0) - (py - y0) * (x2 - x0)) / area
            w2 = ((x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)) / area
            w0 = 1.0 - w1 - w2
            if smooth:
                n = w0[:, None] * vn[a] + w1[:, None] * vn[b] + w2[:, None] * vn[c]
            else:
                n = face_n[f]
            n = n / n.norm(dim=1, keepdim=True).clamp_min(1e-12)
            facing = torch.sign(n.detach() @ az)
            facing = torch.where(facing == 0, torch.ones_like(facing), facing)
            img = img.index_put((pix,), n * facing[:, None])
        out.append(img.view(size, size, 3))
    return torch.stack(out)


def _render_nvdiffrast(verts_v3, faces, face_n, vn, size: int, views: tuple[str, ...]) -> torch.Tensor:
    """The same maps with nvdiffrast: one orthographic clip-space pass per view."""
    import nvdiffrast.torch as dr

    ctx = dr.RasterizeCudaContext(device=verts_v3.device)
    tri32 = faces.to(torch.int32).contiguous()
    out = []
    for view in views:
        ax, ay, az = (torch.tensor(a, dtype=verts_v3.dtype, device=verts_v3.device) for a in _AXES[view])
        # clip space: x right, y up, depth smaller = nearer; w = 1 (orthographic)
        pos = torch.stack([verts_v3 @ ax, verts_v3 @ ay, -0.5 * (verts_v3 @ az), torch.ones_like(verts_v3[:, 0])], 1)
        rast, _ = dr.rasterize(ctx, pos[None].float().contiguous(), tri32, resolution=[size, size])
        tri_id = rast[0, ..., 3].long() - 1  # (size, size), -1 for background
        if vn is not None:
            n, _ = dr.interpolate(vn[None].float().contiguous(), rast, tri32)
            n = n[0]
        else:
            n = face_n.float()[tri_id.clamp_min(0)]
        n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        facing = torch.sign(n.detach() @ az.float())
        facing = torch.where(facing == 0, torch.ones_like(facing), facing)
        img = torch.where((tri_id >= 0)[..., None], n * facing[..., None], torch.zeros_like(n))
        out.append(img.flip(0).to(verts_v3.dtype))  # nvdiffrast's row 0 is the bottom of the image
    return torch.stack(out)


def normal_consistency(maps_a: torch.Tensor, maps_b: torch.Tensor) -> float:
    """The paper's NC: one minus the mean L1 distance of two sets of normal maps.

    Maps are compared as colours (``(n + 1) / 2``, background black), channel
    by channel, over the pixels that either set sees.
    """
    seen = (maps_a.abs().sum(-1) > 0) | (maps_b.abs().sum(-1) > 0)
    if not bool(seen.any()):
        return 1.0

    def colour(m):
        return torch.where((m.abs().sum(-1, keepdim=True) > 0), (m + 1.0) / 2.0, torch.zeros_like(m))

    l1 = (colour(maps_a.detach()) - colour(maps_b.detach())).abs().mean(-1)[seen]
    return float(1.0 - l1.mean())


def to_rgb(maps: torch.Tensor) -> np.ndarray:
    """``(..., 3)`` normals as uint8 colours (``(n + 1) / 2``), background black."""
    m = maps.detach().cpu().numpy()
    rgb = ((m + 1.0) * 127.5).clip(0, 255).astype(np.uint8)
    rgb[np.abs(m).sum(-1) == 0] = 0
    return rgb
