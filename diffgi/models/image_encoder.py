"""A small convolutional image encoder trained with the image generator: front views -> condition tokens.

The paper conditions its image DiT on the tokens of a frozen DINOv2 (:class:`~diffgi.models.conditioning.
DinoEncoder`, still selectable from a local folder). Those weights cannot be fetched here, and DINOv2-Small alone is
88 MB. :class:`ConvImageEncoder` is the project's own: four stride-2 stages, each a convolution and a residual
block, turn a ``(3, S, S)`` front view into ``(S / 16)^2`` tokens (64 of 192 channels at ``S = 128``: 0.9 M
parameters), plus a learned position per token. It has no pretraining: it learns from the flow-matching loss of the
generator it sits in (:class:`~diffgi.models.dit.ImageDiT`'s ``encoder``), on the project's rendered front normal
maps and their shaded, photo-like renders (:mod:`training.common.image_augment`).

Images follow :func:`diffgi.render.render_normals`'s front view: the camera looks down -Z at the ``[-1, 1]`` square of
the garment's position frame (the body frame: metres, centred 1 m above the floor), so a garment sits where it sits
on the body.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


def _groups(channels: int) -> int:
    return next(g for g in (8, 4, 2, 1) if channels % g == 0)


class _Residual(nn.Module):
    """``x + conv(SiLU(GN(conv(SiLU(GN(x))))))``, the second convolution starting at zero."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.GroupNorm(_groups(channels), channels), nn.SiLU(), nn.Conv2d(channels, channels, 3, padding=1),
            nn.GroupNorm(_groups(channels), channels), nn.SiLU(), nn.Conv2d(channels, channels, 3, padding=1),
        )
        nn.init.zeros_(self.body[-1].weight)
        nn.init.zeros_(self.body[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


def images_to_unit(images: torch.Tensor | np.ndarray, size: int, mode: str = "bilinear") -> torch.Tensor:
    """``(B, 3, size, size)`` float32 in ``[0, 1]`` of uint8 ``(B, H, W, 3)`` or float ``(B, 3, H, W)`` images, resized
    (antialiased ``mode`` interpolation) where they are of another size.

    Raises:
        ValueError: another shape, dtype or value range, or an empty batch.
    """
    x = torch.as_tensor(images)
    if x.dtype == torch.uint8:
        if x.dim() != 4 or x.shape[-1] != 3:
            raise ValueError(f"uint8 images must be (B, H, W, 3) RGB, got {tuple(x.shape)}")
        x = x.permute(0, 3, 1, 2).float() / 255.0  # (B, 3, H, W)
    elif x.is_floating_point():
        if x.dim() != 4 or x.shape[1] != 3:
            raise ValueError(f"float images must be (B, 3, H, W), got {tuple(x.shape)}")
        x = x.float()
        if not bool(torch.isfinite(x).all()) or float(x.min()) < -1e-3 or float(x.max()) > 1 + 1e-3:
            raise ValueError("float images must be finite and in [0, 1]; map normals with n * 0.5 + 0.5")
    else:
        raise ValueError(f"images must be uint8 (B, H, W, 3) or float (B, 3, H, W), got dtype {x.dtype}")
    if x.shape[0] == 0 or min(x.shape[2:]) == 0:
        raise ValueError(f"empty image batch {tuple(x.shape)}")
    if tuple(x.shape[2:]) != (size, size):
        x = F.interpolate(x, size=(size, size), mode=mode, align_corners=False, antialias=True).clamp(0, 1)
    return x


class ConvImageEncoder(nn.Module):
    """Front views ``(B, 3, S, S)`` in ``[0, 1]`` -> tokens ``(B, (S / 16)^2, widths[-1])``.

    Args:
        image_size: ``S``, the side images are resized to (a multiple of 16).
        widths: the channels of the four stride-2 stages.

    Attributes:
        hidden_size: the token width (the image DiT's ``cond_dim``).
        num_tokens: tokens per image.

    Raises:
        ValueError: an image size that is not a positive multiple of 16, or not four positive widths.
    """

    def __init__(self, image_size: int = 128, widths: Sequence[int] = (32, 64, 128, 192)) -> None:
        super().__init__()
        widths = [int(w) for w in widths]
        if image_size <= 0 or image_size % 16:
            raise ValueError(f"image_size must be a positive multiple of 16, got {image_size}")
        if len(widths) != 4 or min(widths) < 1:
            raise ValueError(f"widths must be four positive channel counts, got {widths}")
        self.image_size, self.widths = int(image_size), tuple(widths)
        stages, c_in = [], 3
        for c in widths:
            stages += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), _Residual(c)]
            c_in = c
        self.stages = nn.Sequential(*stages)
        self.norm = nn.LayerNorm(widths[-1])
        self.pos = nn.Parameter(torch.randn(1, self.num_tokens, widths[-1]) * 0.02)

    @property
    def hidden_size(self) -> int:
        """The token width."""
        return self.widths[-1]

    @property
    def num_tokens(self) -> int:
        """Tokens per image: one per 16 x 16 pixels."""
        return (self.image_size // 16) ** 2

    def preprocess(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """``(B, 3, S, S)`` float32 in ``[0, 1]`` on the encoder's device (see :func:`images_to_unit`)."""
        return images_to_unit(images, self.image_size).to(self.pos.device)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """Tokens ``(B, N, C)`` of preprocessed ``(B, 3, S, S)`` images in ``[0, 1]``."""
        if pixels.dim() != 4 or tuple(pixels.shape[1:]) != (3, self.image_size, self.image_size):
            raise ValueError(f"expected (B, 3, {self.image_size}, {self.image_size}) images, got "
                             f"{tuple(pixels.shape)}")
        h = self.stages(pixels.to(self.pos.dtype) * 2.0 - 1.0)  # (B, C, S / 16, S / 16)
        return self.norm(h.flatten(2).transpose(1, 2) + self.pos)  # (B, N, C)

    def encode(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Tokens ``(B, N, C)`` of raw images (uint8 ``(B, H, W, 3)`` or float ``(B, 3, H, W)`` in ``[0, 1]``)."""
        return self(self.preprocess(images))
