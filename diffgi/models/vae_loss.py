"""The DiffGI-VAE loss: L_pos + l_tsdf L_tsdf + l_normal L_normal + l_kl L_kl.

``L_pos`` and ``L_tsdf`` are L1 on the position channels and on the TSDF
channel (already divided by the truncation). ``L_pos`` may weight the
background down (:func:`position_loss`): only the pixels of the charts and a
band around them become mesh vertices, the rest is dilated fill. ``L_normal`` extracts the mesh
of the reconstruction and of the target with differentiable marching squares
(or, for the occupancy ablation, the differentiable tessellation), renders
both as normal maps from four views and takes the L1 of the maps, so its
gradient runs decoder <- DMS <- renderer.
"""

from __future__ import annotations

import torch

from diffgi.dms import extract_batch
from diffgi.render import render_normals
from diffgi.tessellate import tessellate


def extract_meshes(gi: torch.Tensor, extractor: str = "dms") -> list:
    """The meshes of a batch of network-space geometry images ``(B, 4, R, R)``.

    ``dms`` extracts the zero level of the boundary channel with differentiable
    marching squares; ``tessellate`` (the occupancy baseline) triangulates the
    pixels whose boundary channel is positive. Gradients reach the positions
    (and, for DMS, the boundary channel).
    """
    if extractor == "dms":
        return extract_batch(gi[:, 3], gi[:, :3])
    if extractor == "tessellate":
        return [tessellate(g[3] > 0, g[:3]) for g in gi]
    raise ValueError(f"unknown extractor {extractor!r}; choose 'dms' or 'tessellate'")


@torch.no_grad()
def target_normals(target: torch.Tensor, size: int = 128, extractor: str = "dms") -> list[torch.Tensor | None]:
    """The ``(4, size, size, 3)`` normal maps of each target's mesh (``None`` for an empty one)."""
    return [render_normals(m.verts_v3, m.faces_f3, size) if len(m.faces_f3) else None
            for m in extract_meshes(target, extractor)]


def normal_loss(pred: torch.Tensor, target: torch.Tensor, size: int = 128, extractor: str = "dms",
                target_extractor: str | None = None,
                target_maps: list[torch.Tensor | None] | None = None) -> torch.Tensor:
    """Mean L1 between the normal maps of the extracted meshes of ``pred`` and ``target`` ``(B, 4, R, R)``.

    ``target_extractor`` (default: ``extractor``) lets the occupancy ablation
    tessellate its prediction while rendering the same reference surface (the
    DMS mesh of a TSDF target) as the TSDF variant.

    ``target_maps`` (from :func:`target_normals`, e.g. kept between steps:
    targets do not change) saves rendering them again.

    A reconstruction with no inside pixel contributes the L1 of the target's
    maps against an empty image (no gradient reaches it through the mesh).
    """
    targets = target_maps if target_maps is not None else target_normals(target, size, target_extractor or extractor)
    losses = []
    for mesh, ref in zip(extract_meshes(pred, extractor), targets, strict=True):
        img = (render_normals(mesh.verts_v3, mesh.faces_f3, size) if len(mesh.faces_f3)
               else pred.new_zeros(4, size, size, 3))
        ref = ref.to(img.dtype) if ref is not None else torch.zeros_like(img)
        losses.append((img - ref).abs().mean())
    return torch.stack(losses).mean()


def position_loss(pred: torch.Tensor, target: torch.Tensor, boundary: torch.Tensor | None = None,
                  band: float = 0.6, outside: float = 1.0) -> torch.Tensor:
    """Weighted L1 of the position channels of ``pred`` and ``target`` ``(B, 4, R, R)``.

    A pixel whose boundary value (``boundary`` ``(B, R, R)``, default ``target[:, 3]``: the TSDF
    over the truncation) is above ``-band`` weighs 1; one further outside, in the dilated fill that
    no mesh vertex reads, weighs ``outside``. The sum is divided by the total weight, so
    ``outside = 1`` is the plain mean. DMS puts a boundary vertex between an inside pixel and an
    outside neighbour, so ``band`` must reach one pixel out: with the default truncation (15 base
    pixels = 3.75 pixels of a 256 image) 0.6 is 2.25 pixels.

    Raises:
        ValueError: a weight outside [0, 1] or a negative band.
    """
    if not 0.0 <= outside <= 1.0 or band < 0:
        raise ValueError(f"position loss: outside weight {outside} must be in [0, 1] and band {band} >= 0")
    err = (pred[:, :3] - target[:, :3]).abs()
    if outside == 1.0:
        return err.mean()
    b = target[:, 3] if boundary is None else boundary
    w = torch.where(b > -band, 1.0, outside).to(err.dtype)[:, None]  # (B, 1, R, R)
    return (w * err).sum() / (w.sum() * err.shape[1]).clamp_min(1e-12)


def vae_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    posterior,
    l_tsdf: float = 1.0,
    l_normal: float = 0.1,
    l_kl: float = 1e-6,
    render_size: int = 128,
    extractor: str = "dms",
    normal_target: torch.Tensor | None = None,
    target_extractor: str | None = None,
    target_maps: list[torch.Tensor | None] | None = None,
    pos_outside: float = 1.0,
    pos_band: float = 0.6,
) -> dict[str, torch.Tensor]:
    """The loss terms and their weighted sum (key ``"total"``); ``l_normal = 0`` skips the rendering.

    ``normal_target`` (default ``target``) is the image whose mesh, extracted
    with ``target_extractor``, gives the reference normal maps; ``target_maps``
    passes them ready-made (see :func:`normal_loss`). ``pos_outside`` and
    ``pos_band`` weight the position term's background (:func:`position_loss`,
    the band read from ``normal_target``'s TSDF).
    """
    if pred.shape != target.shape or pred.dim() != 4 or pred.shape[1] != 4:
        raise ValueError(f"pred and target must both be (B, 4, R, R), got {tuple(pred.shape)} and "
                         f"{tuple(target.shape)}")
    terms = {
        "pos": position_loss(pred, target, (target if normal_target is None else normal_target)[:, 3], pos_band,
                             pos_outside),
        "tsdf": (pred[:, 3] - target[:, 3]).abs().mean(),
        "kl": posterior.kl().mean() if posterior is not None else pred.new_zeros(()),
    }
    if l_normal > 0:
        ref = target if normal_target is None else normal_target
        terms["normal"] = normal_loss(pred, ref, render_size, extractor, target_extractor, target_maps)
    else:
        terms["normal"] = pred.new_zeros(())
    terms["total"] = terms["pos"] + l_tsdf * terms["tsdf"] + l_normal * terms["normal"] + l_kl * terms["kl"]
    return terms
