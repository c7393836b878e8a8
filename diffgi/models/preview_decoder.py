"""The preview decoder: a small network from the VAE's latent straight to a drape's positions at half the geometry
image's resolution, for the quick first drape of an edit.

The app's preview meshes a drape at half resolution (``DrapePipeline(mesh_resolution=R / 2)``) from the VAE
decoder's positions averaged 2 x 2, so most of the full decoder's work (its last block, at ``R^2``) is averaged
away. This network is trained (``training/train_preview_decoder.py``) to give those averaged positions directly: the
decoder's layout (:class:`~diffgi.models.autoencoder.Decoder`) with one block fewer and narrower widths, about a
sixth of the decoder's time on a CPU. It reads the VAE's raw latent (what the VAE's decoder reads) and gives no TSDF:
the drape takes the pattern's exact one.

Shapes: ``(B, 4, h, w)`` -> ``(B, 3, h 2^(n-1), w 2^(n-1))`` for ``n`` widths, positions in the VAE's frame.
"""

from __future__ import annotations

import torch
from torch import nn

from diffgi.models.autoencoder import Decoder, Upsample
from diffgi.models.serial import SerialMixin


class PreviewDecoder(SerialMixin, nn.Module):
    """A small decoder to positions (see the module docstring).

    Args:
        widths: block widths, narrowest (the output's) first; ``n`` widths upsample ``n - 1`` times.
        layers: resnets per block, less one (as :class:`~diffgi.models.autoencoder.Decoder`).
        groups: GroupNorm groups (every width a multiple of it).
        latent: latent channels.

    Raises:
        ValueError: a width that is not a multiple of ``groups``, or no width.
    """

    def __init__(self, widths: list[int] = (16, 32, 64), layers: int = 1, groups: int = 8, latent: int = 4) -> None:
        super().__init__()
        widths = [int(w) for w in widths]
        if not widths or any(w <= 0 or w % groups for w in widths):
            raise ValueError(f"every width of {widths} must be a positive multiple of groups={groups}")
        self.decoder = Decoder(latent, 3, widths, layers, groups)
        self.register_config(widths=widths, layers=layers, groups=groups, latent=latent)

    @property
    def upscale(self) -> int:
        """Output pixels per latent cell along a side."""
        return 2 ** (len(self.config["widths"]) - 1)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """``(B, latent, h, w)`` raw latents -> ``(B, 3, h s, w s)`` positions (``s`` = :attr:`upscale`)."""
        return self.decoder(z)

    def use_subpixel_upsampling(self, on: bool = True) -> None:
        """Upsample by sub-pixel convolutions without gradients (as the VAE's decoder: the same map, faster)."""
        for m in self.modules():
            if isinstance(m, Upsample):
                m.subpixel = bool(on)
