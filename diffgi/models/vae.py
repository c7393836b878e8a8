"""DiffGI-VAE: Stable Diffusion's KL autoencoder (:mod:`diffgi.models.autoencoder`, diffusers' ``AutoencoderKL``
with the same parameter names) on 4-channel geometry images (position 3 + TSDF 1).

256^2 x 4 in, 32 x 32 x 4 latents (three downsamplings). Layouts by name:
``sd15`` is the Stable Diffusion 1.5 VAE (so its weights load), ``small``
the embedded default that decodes fast on a CPU, ``tiny`` for tests.

Weights live in a folder as ``config.json`` (layout and architecture) and
``model.safetensors``; nothing is ever unpickled.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from torch import nn

from diffgi.models.serial import SerialMixin

# the parameters that make the latents (the rest is the decoder): frozen to train the decoder alone
ENCODER_PREFIXES = ("ae.encoder.", "ae.quant_conv.")
LAYOUTS: dict[str, dict] = {
    "sd15": {"block_out_channels": [128, 256, 512, 512], "layers_per_block": 2, "norm_num_groups": 32},
    "small": {"block_out_channels": [16, 48, 96, 128], "layers_per_block": 1, "norm_num_groups": 8},
    "tiny": {"block_out_channels": [8, 8, 16, 16], "layers_per_block": 1, "norm_num_groups": 4},
}


def _autoencoder_config(layout: str, in_channels: int = 4) -> dict:
    if layout not in LAYOUTS:
        raise ValueError(f"unknown VAE layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    arch = LAYOUTS[layout]
    n = len(arch["block_out_channels"])
    return {
        "in_channels": in_channels,
        "out_channels": in_channels,
        "down_block_types": ["DownEncoderBlock2D"] * n,
        "up_block_types": ["UpDecoderBlock2D"] * n,
        "latent_channels": 4,
        **arch,
    }


class DiffGIVAE(SerialMixin, nn.Module):
    """The autoencoder and its layout name.

    ``encode(x)`` takes ``(B, 4, R, R)`` geometry images (positions normalised to
    ``[-1, 1]``, TSDF divided by the truncation) and returns the latent
    distribution; ``decode(z)`` maps ``(B, 4, R/8, R/8)`` latents back.
    """

    def __init__(self, layout: str = "small") -> None:
        super().__init__()
        from diffgi.models.autoencoder import AutoencoderKL

        self.layout = layout
        self.ae = AutoencoderKL(**_autoencoder_config(layout))
        self.register_config(layout=layout)

    def encode(self, x: torch.Tensor):
        """The posterior (:class:`~diffgi.models.autoencoder.DiagonalGaussian`) of ``x`` ``(B, 4, R, R)``."""
        if x.dim() != 4 or x.shape[1] != 4:
            raise ValueError(f"expected (B, 4, R, R) geometry images, got {tuple(x.shape)}")
        if not bool(torch.isfinite(x.sum())):
            raise ValueError("the geometry images hold NaN or infinite values")
        return self.ae.encode(x).latent_dist

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """``(B, 4, R, R)`` reconstructions of latents ``(B, 4, R/8, R/8)``."""
        return self.ae.decode(z).sample

    def forward(self, x: torch.Tensor, sample: bool = True) -> tuple[torch.Tensor, object]:
        """Reconstruct ``x``; returns ``(reconstruction, posterior)``."""
        post = self.encode(x)
        z = post.sample() if sample else post.mode()
        return self.decode(z), post

    @classmethod
    def from_pretrained(cls, folder: str | os.PathLike[str], layout: str | None = None) -> DiffGIVAE:
        """Load a folder written by ``save_pretrained`` (``config.json`` + ``model.safetensors``).

        Args:
            folder: the model folder.
            layout: if given, the layout the caller expects.

        Raises:
            FileNotFoundError: missing folder, config or weights.
            ValueError: another model or layout, or weights that do not fit.
        """
        return super().from_pretrained(folder, expect=None if layout is None else {"layout": layout})

    @classmethod
    def from_sd15(cls, path: str | os.PathLike[str] | None = None) -> DiffGIVAE:
        """The ``sd15`` layout, initialised from a local Stable Diffusion 1.5 VAE folder.

        The first convolution gains an input channel and the last an output
        channel for the TSDF; their new weights (and bias) start at zero, so the
        three position channels behave as the pretrained RGB ones. With no
        ``path``, weights are random (training from scratch reaches the same
        fidelity, per the paper's supplementary).

        Raises:
            FileNotFoundError: ``path`` is not a folder with a diffusers VAE.
        """
        model = cls("sd15")
        if path is None:
            return model
        from diffusers import AutoencoderKL

        path = Path(path)
        if not (path / "config.json").is_file():
            raise FileNotFoundError(f"{path}: no config.json of a diffusers AutoencoderKL")
        rgb = AutoencoderKL.from_pretrained(str(path), use_safetensors=True)
        state = rgb.state_dict()
        own = model.ae.state_dict()
        for key, value in state.items():
            if key not in own:
                raise ValueError(f"{path}: unexpected parameter {key}; is this an SD1.5 VAE?")
            target = own[key]
            if target.shape == value.shape:
                target.copy_(value)
            elif key == "encoder.conv_in.weight":
                target.zero_()
                target[:, : value.shape[1]] = value
            elif key in ("decoder.conv_out.weight", "decoder.conv_out.bias"):
                target.zero_()
                target[: value.shape[0]] = value
            else:
                raise ValueError(f"{path}: {key} has shape {tuple(value.shape)}, expected {tuple(target.shape)}")
        return model
