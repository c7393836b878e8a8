"""What the image generator's encoder sees in training: front normal maps, and photo-like renders made from them.

A front normal map (:func:`training.latents.front_normals`: colours ``(n + 1) / 2``, black background) holds the
surface's orientation at every pixel, so a shaded picture of the same view follows from it: a diffuse fabric colour
under a light from the front, a little ambient light, on a plain light backdrop. :func:`photo_like` makes that
render; :func:`augment` gives the encoder either the normal map or such a render, seeded per step, so a generator
trained on them takes both (``resources/examples/images/`` holds one of each).
"""

from __future__ import annotations

import torch


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-8)


def photo_like(images_b3ss: torch.Tensor, colour_b3: torch.Tensor, light_b3: torch.Tensor,
               backdrop_b: torch.Tensor, ambient: float = 0.25) -> torch.Tensor:
    """Shaded renders ``(B, 3, S, S)`` float in ``[0, 1]`` of front normal maps.

    Args:
        images_b3ss: ``(B, 3, S, S)`` uint8 normal maps (``(n + 1) / 2`` colours, black where no surface is seen).
        colour_b3: ``(B, 3)`` the fabric's diffuse colour in ``[0, 1]``.
        light_b3: ``(B, 3)`` directions toward the light (normalised here; ``+Z`` faces the camera).
        backdrop_b: ``(B,)`` grey level of the background in ``[0, 1]``.
        ambient: the share of light that reaches every pixel.

    Raises:
        ValueError: inputs of other shapes.
    """
    b = images_b3ss.shape[0]
    if images_b3ss.dim() != 4 or images_b3ss.shape[1] != 3 or images_b3ss.dtype != torch.uint8:
        raise ValueError(f"normal maps must be (B, 3, S, S) uint8, got {tuple(images_b3ss.shape)} "
                         f"{images_b3ss.dtype}")
    if colour_b3.shape != (b, 3) or light_b3.shape != (b, 3) or backdrop_b.shape != (b,):
        raise ValueError(f"colours and lights must be ({b}, 3) and backdrops ({b},)")
    seen = (images_b3ss > 0).any(dim=1, keepdim=True)  # (B, 1, S, S)
    n = _unit((images_b3ss.float() / 127.5 - 1.0).permute(0, 2, 3, 1))  # (B, S, S, 3)
    lit = (n * _unit(light_b3.float())[:, None, None, :]).sum(-1).clamp_min(0.0)  # (B, S, S)
    shade = ambient + (1.0 - ambient) * lit  # (B, S, S)
    cloth = colour_b3.float()[:, :, None, None] * shade[:, None]  # (B, 3, S, S)
    back = backdrop_b.float()[:, None, None, None].expand_as(cloth)
    return torch.where(seen, cloth, back).clamp(0.0, 1.0)


def random_looks(batch: int, generator: torch.Generator, device: torch.device | str = "cpu"
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(colour (B, 3), light (B, 3), backdrop (B,))`` of :func:`photo_like`, drawn from ``generator``: fabric
    colours in ``[0.2, 0.9]``, a light within about 35 degrees of the view axis, backdrops from mid grey to white."""
    u = torch.rand(batch, 7, generator=generator, device=device)
    colour = 0.2 + 0.7 * u[:, :3]
    light = torch.stack([1.4 * u[:, 3] - 0.7, 1.4 * u[:, 4] - 0.5, torch.ones_like(u[:, 5])], dim=1)
    backdrop = 0.55 + 0.45 * u[:, 6]
    return colour, light, backdrop


def augment(images_b3ss: torch.Tensor, generator: torch.Generator, photo: float = 0.5) -> torch.Tensor:
    """``(B, 3, S, S)`` float in ``[0, 1]``: each normal map as it is, or (with probability ``photo``) its
    photo-like render in a random look (:func:`random_looks`).

    Raises:
        ValueError: ``photo`` outside ``[0, 1]`` or normal maps of another shape.
    """
    if not 0.0 <= photo <= 1.0:
        raise ValueError(f"the photo-like share must be in [0, 1], got {photo}")
    device = images_b3ss.device
    b = images_b3ss.shape[0]
    pick = torch.rand(b, generator=generator, device=device) < photo  # (B,)
    colour, light, backdrop = random_looks(b, generator, device)
    plain = images_b3ss.float() / 255.0
    if not bool(pick.any()):
        return plain
    shaded = photo_like(images_b3ss, colour, light, backdrop)
    return torch.where(pick[:, None, None, None], shaded, plain)
