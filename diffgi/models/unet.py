"""UNet-Tiny: the occupancy-conditioned drape generator (flow-matching velocity on 32 x 32 x 4 latents).

A small UNet with skip connections (the paper's choice for this task: the pattern map already
fixes the layout, so local features matter more than global attention). A strided CNN pyramid
(:class:`~diffgi.models.conditioning.OccupancyEncoder`) reads the ``(B, 1, 256, 256)`` sewing
pattern map, occupancy in ``{0, 1}`` or TSDF / 15 in ``[-1, 1]``, and its features are projected
and added at every level: 32 x 32, 16 x 16, 8 x 8 (before each skip is taken) and the 4 x 4
bottleneck. Contract ``model(x, t, occupancy=...)`` -> velocity ``(B, 4, 32, 32)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from diffgi.models.conditioning import OccupancyEncoder, TimestepEmbedder, check_timesteps
from diffgi.models.serial import SerialMixin


class ResBlock(nn.Module):
    """GroupNorm-SiLU-conv twice, time embedding added in between; the second conv starts at zero."""

    def __init__(self, c_in: int, c_out: int, t_dim: int, groups: int) -> None:
        super().__init__()
        self.norm1 = nn.GroupNorm(groups, c_in)
        self.conv1 = nn.Conv2d(c_in, c_out, 3, padding=1)
        self.t_proj = nn.Linear(t_dim, c_out)
        self.norm2 = nn.GroupNorm(groups, c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        nn.init.zeros_(self.conv2.weight)
        nn.init.zeros_(self.conv2.bias)

    def forward(self, x: torch.Tensor, temb: torch.Tensor) -> torch.Tensor:
        """``(B, c_out, H, W)`` of ``x`` ``(B, c_in, H, W)`` and ``temb`` ``(B, t_dim)``."""
        h = self.conv1(F.silu(self.norm1(x)))  # (B, c_out, H, W)
        h = h + self.t_proj(F.silu(temb))[:, :, None, None]  # (B, c_out, H, W)
        h = self.conv2(F.silu(self.norm2(h)))  # (B, c_out, H, W)
        return self.skip(x) + h  # (B, c_out, H, W)


class SelfAttention2d(nn.Module):
    """Multi-head self-attention over the pixels of a small map; the output projection starts at zero."""

    def __init__(self, channels: int, num_heads: int, groups: int) -> None:
        super().__init__()
        if channels % num_heads:
            raise ValueError(f"bottleneck channels {channels} must divide by num_heads {num_heads}")
        self.num_heads = num_heads
        self.norm = nn.GroupNorm(groups, channels)
        self.qkv = nn.Conv2d(channels, 3 * channels, 1)
        self.proj = nn.Conv2d(channels, channels, 1)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, C, H, W)`` -> ``(B, C, H, W)``."""
        b, c, hh, ww = x.shape
        h = self.num_heads
        qkv = self.qkv(self.norm(x)).view(b, 3, h, c // h, hh * ww).permute(1, 0, 2, 4, 3)  # 3 x (B, h, HW, C/h)
        out = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])  # (B, h, HW, C/h)
        return x + self.proj(out.permute(0, 1, 3, 2).reshape(b, c, hh, ww))  # (B, C, H, W)


class UNetTiny(SerialMixin, nn.Module):
    """A small UNet over latents, conditioned on a sewing-pattern map at every level.

    Args:
        channels: UNet widths per level, the last the bottleneck; level ``l`` has side
            ``latent_size / 2^l`` (32, 16, 8 skip levels and a 4 x 4 bottleneck by default).
        occ_channels: the occupancy encoder's widths, one per level.
        in_channels: latent channels (4); the velocity has as many.
        latent_size: latent side (32).
        cond_size: pattern map side (256).
        cond_channels: pattern map channels (1: TSDF or occupancy; 4: TSDF and placement).
        layers_per_block: residual blocks per level (the decoder has one more, as in ADM).
        groups: GroupNorm groups (must divide every width).
        attention: self-attention at the bottleneck.
        num_heads: its heads.
    """

    def __init__(
        self,
        channels: Sequence[int] = (64, 96, 128, 160),
        occ_channels: Sequence[int] = (32, 48, 64, 96),
        in_channels: int = 4,
        latent_size: int = 32,
        cond_size: int = 256,
        cond_channels: int = 1,
        layers_per_block: int = 1,
        groups: int = 8,
        attention: bool = True,
        num_heads: int = 4,
    ) -> None:
        super().__init__()
        channels, occ_channels = tuple(channels), tuple(occ_channels)
        if len(channels) < 2 or len(occ_channels) != len(channels):
            raise ValueError(f"need >= 2 levels and one occupancy width per level, got {channels} and {occ_channels}")
        if latent_size % 2 ** (len(channels) - 1):
            raise ValueError(f"latent_size {latent_size} does not halve {len(channels) - 1} times")
        if any(c % groups for c in channels):
            raise ValueError(f"groups {groups} must divide every width in {channels}")
        if cond_channels < 1:
            raise ValueError(f"cond_channels must be at least 1, got {cond_channels}")
        self.in_channels, self.latent_size, self.cond_size = in_channels, latent_size, cond_size
        self.cond_channels = cond_channels
        t_dim = 4 * channels[0]
        self.time_embed = TimestepEmbedder(t_dim)
        self.occ_encoder = OccupancyEncoder(occ_channels, in_size=cond_size, latent_size=latent_size,
                                            in_channels=cond_channels)
        self.inject = nn.ModuleList(nn.Conv2d(o, c, 1) for o, c in zip(occ_channels, channels, strict=True))
        self.conv_in = nn.Conv2d(in_channels, channels[0], 3, padding=1)
        skip_levels = channels[:-1]
        self.down = nn.ModuleList(
            nn.ModuleList(ResBlock(c, c, t_dim, groups) for _ in range(layers_per_block)) for c in skip_levels
        )
        self.downsample = nn.ModuleList(
            nn.Conv2d(c, c_next, 3, stride=2, padding=1) for c, c_next in zip(skip_levels, channels[1:], strict=True)
        )
        mid = channels[-1]
        self.mid1 = ResBlock(mid, mid, t_dim, groups)
        self.mid_attn = SelfAttention2d(mid, num_heads, groups) if attention else nn.Identity()
        self.mid2 = ResBlock(mid, mid, t_dim, groups)
        self.upsample = nn.ModuleList(
            nn.Conv2d(c_next, c, 3, padding=1) for c, c_next in zip(skip_levels, channels[1:], strict=True)
        )
        self.up = nn.ModuleList(
            nn.ModuleList(ResBlock(2 * c if i == 0 else c, c, t_dim, groups) for i in range(layers_per_block + 1))
            for c in skip_levels
        )
        self.norm_out = nn.GroupNorm(groups, channels[0])
        self.conv_out = nn.Conv2d(channels[0], in_channels, 3, padding=1)
        nn.init.zeros_(self.conv_out.weight)  # a new model predicts zero velocity
        nn.init.zeros_(self.conv_out.bias)
        self.register_config(
            channels=channels,
            occ_channels=occ_channels,
            in_channels=in_channels,
            latent_size=latent_size,
            cond_size=cond_size,
            cond_channels=cond_channels,
            layers_per_block=layers_per_block,
            groups=groups,
            attention=attention,
            num_heads=num_heads,
        )

    def _check(self, x: torch.Tensor, occupancy: torch.Tensor) -> None:
        s, c = self.latent_size, self.in_channels
        if x.dim() != 4 or tuple(x.shape[1:]) != (c, s, s):
            raise ValueError(f"expected latents (B, {c}, {s}, {s}), got {tuple(x.shape)}")
        n, k = self.cond_size, self.cond_channels
        if occupancy.dim() != 4 or tuple(occupancy.shape) != (x.shape[0], k, n, n):
            raise ValueError(
                f"occupancy must be ({x.shape[0]}, {k}, {n}, {n}) to match the latents, got {tuple(occupancy.shape)}"
            )
        if not occupancy.is_floating_point():
            raise ValueError(f"occupancy must be a float map (0/1 occupancy or TSDF / 15), got {occupancy.dtype}")
        if occupancy.numel() and not bool(occupancy.abs().max() <= 1 + 1e-4):  # also False for NaN
            raise ValueError("occupancy values must be finite and in [-1, 1]: 0/1 occupancy or TSDF divided by 15")

    def forward(self, x: torch.Tensor, t: torch.Tensor, occupancy: torch.Tensor) -> torch.Tensor:
        """Velocity ``(B, C, S, S)``.

        Args:
            x: latents ``(B, C, S, S)`` (``S = latent_size``).
            t: flow times ``(B,)`` in ``[0, 1]`` (a scalar is broadcast).
            occupancy: pattern maps ``(B, cond_channels, cond_size, cond_size)`` in ``[-1, 1]``.
        """
        self._check(x, occupancy)
        t = check_timesteps(t, x.shape[0], x.device)  # (B,)
        temb = self.time_embed(t)  # (B, T)
        occ = self.occ_encoder(occupancy.to(self.conv_in.weight.dtype))  # [(B, O_l, S / 2^l, S / 2^l)]
        h = self.conv_in(x)  # (B, C_0, S, S)
        skips = []
        for level, blocks in enumerate(self.down):
            h = h + self.inject[level](occ[level])  # (B, C_l, S / 2^l, S / 2^l)
            for block in blocks:
                h = block(h, temb)  # (B, C_l, S / 2^l, S / 2^l)
            skips.append(h)
            h = self.downsample[level](h)  # (B, C_{l+1}, S / 2^(l+1), S / 2^(l+1))
        h = h + self.inject[-1](occ[-1])  # (B, C_L, S / 2^L, S / 2^L): the bottleneck
        h = self.mid2(self.mid_attn(self.mid1(h, temb)), temb)  # (B, C_L, S / 2^L, S / 2^L)
        for level in reversed(range(len(self.up))):
            h = self.upsample[level](F.interpolate(h, scale_factor=2.0, mode="nearest"))  # (B, C_l, S/2^l, S/2^l)
            h = torch.cat([h, skips[level]], dim=1)  # (B, 2 C_l, S / 2^l, S / 2^l)
            for block in self.up[level]:
                h = block(h, temb)  # (B, C_l, S / 2^l, S / 2^l)
        return self.conv_out(F.silu(self.norm_out(h)))  # (B, C, S, S)


UNET_PRESETS: dict[str, Callable[..., UNetTiny]] = {
    "UNet-Tiny": lambda **kw: UNetTiny(channels=(64, 96, 128, 160), occ_channels=(32, 48, 64, 96), **kw),
    "UNet-Test": lambda **kw: UNetTiny(channels=(8, 8, 16, 16), occ_channels=(4, 4, 8, 8), groups=4, num_heads=2, **kw),
}


def unet_from_preset(name: str, **kwargs: object) -> UNetTiny:
    """A :class:`UNetTiny` of preset ``name``; ValueError for an unknown name."""
    if name not in UNET_PRESETS:
        raise ValueError(f"unknown UNet preset {name!r}; choose one of {', '.join(UNET_PRESETS)}")
    return UNET_PRESETS[name](**kwargs)
