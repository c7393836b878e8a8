"""The KL autoencoder of Stable Diffusion (diffusers' ``AutoencoderKL``), written out for the one configuration used
here: ``DownEncoderBlock2D`` / ``UpDecoderBlock2D`` blocks, GroupNorm + SiLU, one single-head attention block in
each middle block, quant and post-quant 1x1 convolutions.

Why not import it: ``from diffusers import AutoencoderKL`` imports every model diffusers has (its autoencoders
package imports all forty of them, its UNets every transformer) and ``torch._dynamo``, 7 s on this project's
CPU machine before a single weight is read, in every process that decodes a drape (the app's drape process, each
CLI call). This module's parameters carry the same names, in the same order, as diffusers', so weights saved with
either load into the other (``tests/diffgi/models/test_autoencoder.py`` checks the outputs against diffusers').

Shapes: ``encode`` takes ``(B, C, H, W)`` and returns the posterior over ``(B, latent, H / 2^(n-1), W / 2^(n-1))``
latents for ``n`` blocks; ``decode`` maps latents back to ``(B, C, H, W)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

EPS = 1e-6  # GroupNorm epsilon of every norm (diffusers' resnet_eps for this autoencoder)


class DiagonalGaussian:
    """The encoder's posterior: a diagonal Gaussian over the latents.

    Args:
        parameters: ``(B, 2 * latent, h, w)`` means then log-variances (clamped to ``[-30, 20]``).
    """

    def __init__(self, parameters: torch.Tensor) -> None:
        self.mean, logvar = torch.chunk(parameters, 2, dim=1)
        self.logvar = torch.clamp(logvar, -30.0, 20.0)
        self.std = torch.exp(0.5 * self.logvar)
        self.var = torch.exp(self.logvar)

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(B, latent, h, w)`` a draw: ``mean + std * N(0, 1)``."""
        noise = torch.randn(self.mean.shape, generator=generator, device=self.mean.device, dtype=self.mean.dtype)
        return self.mean + self.std * noise

    def mode(self) -> torch.Tensor:
        """``(B, latent, h, w)`` the mean."""
        return self.mean

    def kl(self) -> torch.Tensor:
        """``(B,)`` the KL divergence to the standard normal, summed over the latent's elements."""
        return 0.5 * torch.sum(torch.pow(self.mean, 2) + self.var - 1.0 - self.logvar, dim=[1, 2, 3])


@dataclass
class EncoderOutput:
    """``latent_dist``: the posterior (as diffusers' ``AutoencoderKLOutput``)."""

    latent_dist: DiagonalGaussian


@dataclass
class DecoderOutput:
    """``sample``: ``(B, C, H, W)`` the decoded images (as diffusers' ``DecoderOutput``)."""

    sample: torch.Tensor


class ResnetBlock(nn.Module):
    """norm, SiLU, 3x3 conv, twice, plus the input (through a 1x1 conv when the width changes)."""

    def __init__(self, c_in: int, c_out: int, groups: int) -> None:
        super().__init__()
        self.norm1 = nn.GroupNorm(groups, c_in, eps=EPS)
        self.conv1 = nn.Conv2d(c_in, c_out, 3, padding=1)
        self.norm2 = nn.GroupNorm(groups, c_out, eps=EPS)
        self.dropout = nn.Dropout(0.0)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.nonlinearity = nn.SiLU()
        self.conv_shortcut = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.conv1(self.nonlinearity(self.norm1(x)))  # (B, c_out, H, W)
        h = self.conv2(self.dropout(self.nonlinearity(self.norm2(h))))
        if self.conv_shortcut is not None:
            x = self.conv_shortcut(x)
        return x + h


class Attention(nn.Module):
    """Single-head self-attention over the pixels, with a residual."""

    def __init__(self, c: int, groups: int) -> None:
        super().__init__()
        self.group_norm = nn.GroupNorm(groups, c, eps=EPS)
        self.to_q = nn.Linear(c, c)
        self.to_k = nn.Linear(c, c)
        self.to_v = nn.Linear(c, c)
        self.to_out = nn.ModuleList([nn.Linear(c, c), nn.Dropout(0.0)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        s = x.view(b, c, h * w).transpose(1, 2)  # (B, HW, C)
        s = self.group_norm(s.transpose(1, 2)).transpose(1, 2)
        q, k, v = (layer(s).view(b, -1, 1, c).transpose(1, 2) for layer in (self.to_q, self.to_k, self.to_v))
        s = F.scaled_dot_product_attention(q, k, v, dropout_p=0.0, is_causal=False)  # (B, 1, HW, C)
        s = s.transpose(1, 2).reshape(b, -1, c).to(q.dtype)
        s = self.to_out[1](self.to_out[0](s))
        return s.transpose(-1, -2).reshape(b, c, h, w) + x


class MidBlock(nn.Module):
    """resnet, attention, resnet at the lowest resolution."""

    def __init__(self, c: int, groups: int) -> None:
        super().__init__()
        self.attentions = nn.ModuleList([Attention(c, groups)])
        self.resnets = nn.ModuleList([ResnetBlock(c, c, groups), ResnetBlock(c, c, groups)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.resnets[1](self.attentions[0](self.resnets[0](x)))


class Downsample(nn.Module):
    """Pad right and bottom by one, then a stride-2 3x3 conv: ``(B, C, H, W) -> (B, C, H/2, W/2)``."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, stride=2, padding=0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(F.pad(x, (0, 1, 0, 1), mode="constant", value=0))


# The 3x3 taps that fall on each input row (column) for an output row of phase 0 (even) or 1 (odd) after a nearest
# 2x upsampling: phase 0 reads input rows i - 1 (tap 0) and i (taps 1 + 2), phase 1 rows i (taps 0 + 1) and i + 1.
_PHASE_TAPS = ((1.0, 0.0, 0.0), (0.0, 1.0, 1.0)), ((1.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class Upsample(nn.Module):
    """Nearest 2x, then a 3x3 conv: ``(B, C, H, W) -> (B, C, 2H, 2W)``.

    With :attr:`subpixel` (inference; see :meth:`AutoencoderKL.use_subpixel_upsampling`) the same map is four
    2x2 convolutions on the input, one per output phase, interleaved: 16 rather than 36 multiply-adds per input
    pixel and channel pair, the same result to float rounding (about 1e-6). Training keeps the plain form.
    """

    def __init__(self, c: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c, c, 3, padding=1)
        self.subpixel = False
        self._phases: tuple[tuple[int, int], list[torch.Tensor]] | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[0] >= 64:
            x = x.contiguous()
        if self.subpixel and not (torch.is_grad_enabled() and (x.requires_grad or self.conv.weight.requires_grad)):
            return self._subpixel(x)
        return self.conv(F.interpolate(x, scale_factor=2.0, mode="nearest"))

    def _phase_kernels(self) -> list[torch.Tensor]:
        """The four ``(C, C, 2, 2)`` kernels (phase ``2 a + b``), remade when the conv's weight changes."""
        w = self.conv.weight
        key = (w.data_ptr(), w._version)
        if self._phases is None or self._phases[0] != key:
            taps = [w.new_tensor(t) for t in _PHASE_TAPS]
            self._phases = key, [torch.einsum("ak,oikl,bl->oiab", taps[a], w.detach(), taps[b])
                                 for a in range(2) for b in range(2)]
        return self._phases[1]

    def _subpixel(self, x: torch.Tensor) -> torch.Tensor:
        b, _, h, w = x.shape
        xp = F.pad(x, (1, 1, 1, 1))
        k = self._phase_kernels()
        rows = [torch.stack([F.conv2d(xp[:, :, a:a + h + 1, c:c + w + 1], k[2 * a + c], self.conv.bias)
                             for c in range(2)], dim=-1) for a in range(2)]  # 2 x (B, C, H, W, 2)
        return torch.stack(rows, dim=3).reshape(b, -1, 2 * h, 2 * w)  # (B, C, H, 2, W, 2) -> (B, C, 2H, 2W)


class Block(nn.Module):
    """``layers`` resnets, then a down- or upsampling (none in the last block of a path)."""

    def __init__(self, c_in: int, c_out: int, layers: int, groups: int, resample: str | None) -> None:
        super().__init__()
        self.resnets = nn.ModuleList([ResnetBlock(c_in if i == 0 else c_out, c_out, groups) for i in range(layers)])
        if resample == "down":
            self.downsamplers = nn.ModuleList([Downsample(c_out)])
        elif resample == "up":
            self.upsamplers = nn.ModuleList([Upsample(c_out)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for resnet in self.resnets:
            x = resnet(x)
        for sampler in getattr(self, "downsamplers", getattr(self, "upsamplers", ())):
            x = sampler(x)
        return x


class Encoder(nn.Module):
    """``(B, C, H, W) -> (B, 2 * latent, h, w)`` the posterior's parameters."""

    def __init__(self, c_in: int, latent: int, widths: list[int], layers: int, groups: int) -> None:
        super().__init__()
        self.conv_in = nn.Conv2d(c_in, widths[0], 3, padding=1)
        self.down_blocks = nn.ModuleList([
            Block(widths[max(i - 1, 0)], w, layers, groups, "down" if i < len(widths) - 1 else None)
            for i, w in enumerate(widths)])
        self.mid_block = MidBlock(widths[-1], groups)
        self.conv_norm_out = nn.GroupNorm(groups, widths[-1], eps=EPS)
        self.conv_act = nn.SiLU()
        self.conv_out = nn.Conv2d(widths[-1], 2 * latent, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.conv_in(x)  # (B, w0, H, W)
        for block in self.down_blocks:
            x = block(x)  # halves H and W but in the last block
        x = self.mid_block(x)  # (B, w[-1], h, w)
        return self.conv_out(self.conv_act(self.conv_norm_out(x)))


class Decoder(nn.Module):
    """``(B, latent, h, w) -> (B, C, H, W)``; one resnet more per block than the encoder."""

    def __init__(self, latent: int, c_out: int, widths: list[int], layers: int, groups: int) -> None:
        super().__init__()
        rev = widths[::-1]
        self.conv_in = nn.Conv2d(latent, rev[0], 3, padding=1)
        self.up_blocks = nn.ModuleList([  # registered before the middle block, as diffusers does (parameter order)
            Block(rev[max(i - 1, 0)], w, layers + 1, groups, "up" if i < len(rev) - 1 else None)
            for i, w in enumerate(rev)])
        self.mid_block = MidBlock(rev[0], groups)
        self.conv_norm_out = nn.GroupNorm(groups, widths[0], eps=EPS)
        self.conv_act = nn.SiLU()
        self.conv_out = nn.Conv2d(widths[0], c_out, 3, padding=1)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = self.mid_block(self.conv_in(z))  # (B, w[-1], h, w)
        for block in self.up_blocks:
            x = block(x)  # doubles H and W but in the last block
        return self.conv_out(self.conv_act(self.conv_norm_out(x)))  # (B, C, H, W)


class AutoencoderKL(nn.Module):
    """The autoencoder (diffusers' parameter names; see the module docstring).

    Args:
        in_channels, out_channels: image channels.
        block_out_channels: the width of each block; ``n`` blocks downsample ``n - 1`` times.
        layers_per_block: resnets per encoder block (the decoder has one more).
        norm_num_groups: GroupNorm groups.
        latent_channels: latent channels.
        down_block_types, up_block_types: only ``DownEncoderBlock2D`` and ``UpDecoderBlock2D`` (diffusers' config
            keys, accepted so a diffusers config reads as it is).
    """

    def __init__(self, in_channels: int = 3, out_channels: int = 3, block_out_channels: list[int] = (64,),
                 layers_per_block: int = 1, norm_num_groups: int = 32, latent_channels: int = 4,
                 down_block_types: list[str] | None = None, up_block_types: list[str] | None = None) -> None:
        super().__init__()
        widths = list(block_out_channels)
        for name, kinds, want in (("down", down_block_types, "DownEncoderBlock2D"),
                                  ("up", up_block_types, "UpDecoderBlock2D")):
            if kinds is not None and (len(kinds) != len(widths) or set(kinds) != {want}):
                raise ValueError(f"{name}_block_types must be {len(widths)} x {want!r}, got {kinds}")
        if any(w % norm_num_groups for w in widths):
            raise ValueError(f"every block width {widths} must be a multiple of norm_num_groups={norm_num_groups}")
        self.encoder = Encoder(in_channels, latent_channels, widths, layers_per_block, norm_num_groups)
        self.decoder = Decoder(latent_channels, out_channels, widths, layers_per_block, norm_num_groups)
        self.quant_conv = nn.Conv2d(2 * latent_channels, 2 * latent_channels, 1)
        self.post_quant_conv = nn.Conv2d(latent_channels, latent_channels, 1)

    def encode(self, x: torch.Tensor) -> EncoderOutput:
        """The posterior of ``x`` ``(B, C, H, W)``."""
        return EncoderOutput(DiagonalGaussian(self.quant_conv(self.encoder(x))))

    def decode(self, z: torch.Tensor) -> DecoderOutput:
        """``(B, C, H, W)`` images of latents ``z``."""
        return DecoderOutput(self.decoder(self.post_quant_conv(z)))

    def use_subpixel_upsampling(self, on: bool = True) -> None:
        """Decode without gradients by the decoder's sub-pixel upsampling convolutions (:class:`Upsample`):
        the same images to float rounding, about 1.3x faster on a CPU. Off (the default) it matches diffusers
        bit for bit."""
        for m in self.modules():
            if isinstance(m, Upsample):
                m.subpixel = bool(on)
