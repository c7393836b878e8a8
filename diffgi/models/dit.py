"""Diffusion transformers (DiT, Peebles & Xie 2023) that predict flow-matching velocities on latents.

- :class:`LabelDiT`: AdaLN-Zero DiT conditioned on a class label (the paper's DiT-B/2).
- :class:`ImageDiT`: the same trunk with a cross-attention layer per block attending to
  condition tokens ``(B, N, C_cond)`` (DINOv2-Large tokens, the paper's DiT-L/2); the mean
  token joins the time embedding in the AdaLN conditioning. Its tokens come from a frozen DINOv2 or
  from its own small image encoder (:mod:`diffgi.models.image_encoder`), trained with it.

The contract is ``model(x, t, labels=...)`` / ``model(x, t, tokens=...)`` with latents ``x``
``(B, 4, 32, 32)`` and flow times ``t`` ``(B,)`` in ``[0, 1]``; both return a velocity shaped
like ``x``. The final layer and every AdaLN modulation start at zero, so a new model outputs
exactly zero. Sizes by name in :data:`DIT_PRESETS`, e.g. ``DIT_PRESETS["DiT-B/2"](LabelDiT, num_classes=8)``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from diffgi.models.conditioning import TimestepEmbedder, check_timesteps
from diffgi.models.serial import SerialMixin


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``x * (1 + scale) + shift`` for tokens ``(B, N, D)`` and per-sample ``(B, D)`` modulations."""
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


def sincos_pos_embed_2d(dim: int, grid: int) -> torch.Tensor:
    """Fixed 2D sine-cosine position embedding ``(grid * grid, dim)``, row-major; ``dim % 4 == 0``."""
    omega = 1.0 / 10000 ** (torch.arange(dim // 4, dtype=torch.float64) / (dim / 4))  # (D/4,)
    rows, cols = torch.meshgrid(*[torch.arange(grid, dtype=torch.float64)] * 2, indexing="ij")
    out_c = cols.reshape(-1, 1) * omega  # (G^2, D/4)
    out_r = rows.reshape(-1, 1) * omega  # (G^2, D/4)
    return torch.cat([out_c.sin(), out_c.cos(), out_r.sin(), out_r.cos()], dim=1).float()  # (G^2, D)


class Attention(nn.Module):
    """Multi-head attention of tokens ``x`` over ``context`` (itself when ``None``)."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, N, D)`` attended tokens of ``x`` ``(B, N, D)`` over ``context`` ``(B, M, D)``."""
        b, n, d = x.shape
        ctx = x if context is None else context  # (B, M, D)
        h = self.num_heads
        q = self.q(x).view(b, n, h, d // h).transpose(1, 2)  # (B, h, N, D/h)
        k, v = self.kv(ctx).view(b, ctx.shape[1], 2, h, d // h).permute(2, 0, 3, 1, 4)  # 2 x (B, h, M, D/h)
        out = F.scaled_dot_product_attention(q, k, v)  # (B, h, N, D/h)
        return self.proj(out.transpose(1, 2).reshape(b, n, d))  # (B, N, D)


class DiTBlock(nn.Module):
    """AdaLN-Zero block: self-attention, optional cross-attention, MLP; gates from ``c``."""

    def __init__(self, hidden: int, num_heads: int, mlp_ratio: float, cross: bool = False) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(hidden, num_heads)
        self.norm_cross = nn.LayerNorm(hidden, eps=1e-6) if cross else None
        self.cross_attn = Attention(hidden, num_heads) if cross else None
        self.norm2 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        width = int(hidden * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(hidden, width), nn.GELU(approximate="tanh"), nn.Linear(width, hidden))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 6 * hidden))

    def forward(self, x: torch.Tensor, c: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, N, D)`` tokens after the block, conditioning ``c`` ``(B, D)``, ``context`` ``(B, M, D)``."""
        shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = self.adaLN_modulation(c).chunk(6, dim=1)  # 6 x (B, D)
        x = x + gate_a.unsqueeze(1) * self.attn(modulate(self.norm1(x), shift_a, scale_a))  # (B, N, D)
        if self.cross_attn is not None:
            x = x + self.cross_attn(self.norm_cross(x), context)  # (B, N, D)
        return x + gate_m.unsqueeze(1) * self.mlp(modulate(self.norm2(x), shift_m, scale_m))  # (B, N, D)


class FinalLayer(nn.Module):
    """AdaLN-modulated LayerNorm and a linear map from tokens to ``p * p * C`` patch values."""

    def __init__(self, hidden: int, patch_size: int, out_channels: int) -> None:
        super().__init__()
        self.norm_final = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(hidden, patch_size * patch_size * out_channels)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 2 * hidden))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """``(B, N, p * p * C)`` of tokens ``(B, N, D)`` and conditioning ``(B, D)``."""
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=1)  # 2 x (B, D)
        return self.linear(modulate(self.norm_final(x), shift, scale))  # (B, N, p * p * C)


class _DiT(SerialMixin, nn.Module):
    """The shared trunk: patch embedding, fixed positions, time embedding, blocks, final layer."""

    def __init__(
        self,
        input_size: int,
        patch_size: int,
        in_channels: int,
        hidden_size: int,
        depth: int,
        num_heads: int,
        mlp_ratio: float,
        cross: bool,
    ) -> None:
        super().__init__()
        if input_size % patch_size:
            raise ValueError(f"input_size {input_size} is not a multiple of patch_size {patch_size}")
        if hidden_size % num_heads or hidden_size % 4:
            raise ValueError(f"hidden_size {hidden_size} must divide by num_heads {num_heads} and by 4")
        self.input_size, self.patch_size, self.in_channels = input_size, patch_size, in_channels
        self.x_embedder = nn.Conv2d(in_channels, hidden_size, patch_size, stride=patch_size)
        self.t_embedder = TimestepEmbedder(hidden_size)
        grid = input_size // patch_size
        self.register_buffer("pos_embed", sincos_pos_embed_2d(hidden_size, grid)[None], persistent=False)
        self.blocks = nn.ModuleList(DiTBlock(hidden_size, num_heads, mlp_ratio, cross) for _ in range(depth))
        self.final_layer = FinalLayer(hidden_size, patch_size, in_channels)

    def _init_weights(self) -> None:
        """DiT's initialisation: Xavier linears, zero AdaLN modulations and final layer."""
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        w = self.x_embedder.weight
        nn.init.xavier_uniform_(w.view(w.shape[0], -1))
        nn.init.zeros_(self.x_embedder.bias)
        for layer in self.t_embedder.mlp[0], self.t_embedder.mlp[2]:
            nn.init.normal_(layer.weight, std=0.02)
        for block in self.blocks:
            nn.init.zeros_(block.adaLN_modulation[-1].weight)
            nn.init.zeros_(block.adaLN_modulation[-1].bias)
            if block.cross_attn is not None:  # PixArt-alpha: cross-attention starts as a no-op
                nn.init.zeros_(block.cross_attn.proj.weight)
        for layer in self.final_layer.adaLN_modulation[-1], self.final_layer.linear:
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def _check_x(self, x: torch.Tensor) -> None:
        want = (self.in_channels, self.input_size, self.input_size)
        if x.dim() != 4 or tuple(x.shape[1:]) != want:
            raise ValueError(f"expected latents (B, {', '.join(map(str, want))}), got {tuple(x.shape)}")

    def unpatchify(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, N, p * p * C)`` patch tokens -> ``(B, C, H, W)``."""
        p, c, g = self.patch_size, self.in_channels, self.input_size // self.patch_size
        x = x.reshape(x.shape[0], g, g, p, p, c)  # (B, g, g, p, p, C)
        return torch.einsum("nhwpqc->nchpwq", x).reshape(x.shape[0], c, g * p, g * p)  # (B, C, H, W)

    def _trunk(self, x: torch.Tensor, c: torch.Tensor, context: torch.Tensor | None = None) -> torch.Tensor:
        """Velocity ``(B, C, H, W)`` of latents ``(B, C, H, W)`` under conditioning ``c`` ``(B, D)``."""
        h = self.x_embedder(x).flatten(2).transpose(1, 2) + self.pos_embed  # (B, N, D), N = (H / p)^2
        for block in self.blocks:
            h = block(h, c, context)  # (B, N, D)
        h = self.final_layer(h, c)  # (B, N, p * p * C)
        return self.unpatchify(h)  # (B, C, H, W)


def _drop_mask(batch: int, prob: float, device: torch.device, generator: torch.Generator | None) -> torch.Tensor:
    if not 0.0 <= prob <= 1.0:
        raise ValueError(f"drop probability must be in [0, 1], got {prob}")
    return torch.rand(batch, device=device, generator=generator) < prob  # (B,) bool


class LabelDiT(_DiT):
    """AdaLN-Zero DiT conditioned on class labels; index ``num_classes`` is the null class.

    Args:
        num_classes: real classes; the embedding table has ``num_classes + 1`` rows.
        input_size: latent side (32).
        patch_size: patch side (2 for ``/2``).
        in_channels: latent channels (4); the velocity has as many.
        hidden_size, depth, num_heads, mlp_ratio: the transformer's size.
    """

    def __init__(
        self,
        num_classes: int,
        input_size: int = 32,
        patch_size: int = 2,
        in_channels: int = 4,
        hidden_size: int = 768,
        depth: int = 12,
        num_heads: int = 12,
        mlp_ratio: float = 4.0,
    ) -> None:
        if num_classes < 1:
            raise ValueError(f"num_classes must be at least 1, got {num_classes}")
        super().__init__(input_size, patch_size, in_channels, hidden_size, depth, num_heads, mlp_ratio, cross=False)
        self.num_classes = num_classes
        self.y_embedder = nn.Embedding(num_classes + 1, hidden_size)
        self._init_weights()
        nn.init.normal_(self.y_embedder.weight, std=0.02)
        self.register_config(
            num_classes=num_classes,
            input_size=input_size,
            patch_size=patch_size,
            in_channels=in_channels,
            hidden_size=hidden_size,
            depth=depth,
            num_heads=num_heads,
            mlp_ratio=mlp_ratio,
        )

    @property
    def null_index(self) -> int:
        """The null (unconditional) class index, ``num_classes``."""
        return self.num_classes

    def null_labels(self, batch: int, device: torch.device | str | None = None) -> torch.Tensor:
        """``(batch,)`` null labels, the unconditional branch of classifier-free guidance."""
        return torch.full((batch,), self.num_classes, dtype=torch.long, device=device)

    def drop_labels(self, labels: torch.Tensor, prob: float, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(B,)`` labels with each replaced by the null class with probability ``prob`` (training)."""
        mask = _drop_mask(labels.shape[0], prob, labels.device, generator)  # (B,)
        return torch.where(mask, torch.full_like(labels, self.num_classes), labels)  # (B,)

    def forward(self, x: torch.Tensor, t: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Velocity ``(B, C, H, W)``.

        Args:
            x: latents ``(B, C, H, W)``.
            t: flow times ``(B,)`` in ``[0, 1]`` (a scalar is broadcast).
            labels: ``(B,)`` integer class indices in ``0..num_classes`` (the last is null).
        """
        self._check_x(x)
        b = x.shape[0]
        t = check_timesteps(t, b, x.device)  # (B,)
        if labels.shape != (b,) or labels.is_floating_point() or labels.dtype == torch.bool:
            raise ValueError(f"labels must be ({b},) integer class indices, got {tuple(labels.shape)} {labels.dtype}")
        if b and (int(labels.min()) < 0 or int(labels.max()) > self.num_classes):
            raise ValueError(f"labels must be in 0..{self.num_classes} ({self.num_classes} = null class)")
        c = self.t_embedder(t) + self.y_embedder(labels)  # (B, D)
        return self._trunk(x, c)  # (B, C, H, W)


class ImageDiT(_DiT):
    """DiT with cross-attention to condition tokens; all-zero tokens are the null condition.

    The tokens come from outside (a frozen DINOv2, :class:`~diffgi.models.conditioning.DinoEncoder`) or from the
    network's own image encoder (``encoder``: the arguments of a
    :class:`~diffgi.models.image_encoder.ConvImageEncoder`, trained with it; its width is then ``cond_dim``).

    Args:
        cond_dim: token width ``C_cond`` (1024 for DINOv2-Large).
        input_size, patch_size, in_channels, hidden_size, depth, num_heads, mlp_ratio: as :class:`LabelDiT`.
        encoder: the built-in image encoder's arguments (``None``: tokens come from outside).

    Raises:
        ValueError: an ``encoder`` whose token width is not ``cond_dim``.
    """

    def __init__(
        self,
        cond_dim: int = 1024,
        input_size: int = 32,
        patch_size: int = 2,
        in_channels: int = 4,
        hidden_size: int = 1024,
        depth: int = 24,
        num_heads: int = 16,
        mlp_ratio: float = 4.0,
        encoder: dict | None = None,
    ) -> None:
        super().__init__(input_size, patch_size, in_channels, hidden_size, depth, num_heads, mlp_ratio, cross=True)
        self.cond_dim = cond_dim
        self.encoder = None
        if encoder is not None:
            from diffgi.models.image_encoder import ConvImageEncoder

            self.encoder = ConvImageEncoder(**encoder)
            if self.encoder.hidden_size != cond_dim:
                raise ValueError(f"the image encoder makes {self.encoder.hidden_size}-wide tokens, but cond_dim is "
                                 f"{cond_dim}")
        self.token_proj = nn.Sequential(
            nn.Linear(cond_dim, hidden_size), nn.GELU(approximate="tanh"), nn.Linear(hidden_size, hidden_size)
        )
        self.pool_proj = nn.Sequential(nn.Linear(cond_dim, hidden_size), nn.SiLU(), nn.Linear(hidden_size, hidden_size))
        self._init_weights()  # the encoder has no linear layers: it keeps its own initialisation
        self.register_config(
            cond_dim=cond_dim,
            input_size=input_size,
            patch_size=patch_size,
            in_channels=in_channels,
            hidden_size=hidden_size,
            depth=depth,
            num_heads=num_heads,
            mlp_ratio=mlp_ratio,
            encoder=None if self.encoder is None else {"image_size": self.encoder.image_size,
                                                       "widths": list(self.encoder.widths)},
        )

    def encode_images(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Condition tokens ``(B, N, cond_dim)`` of front views (uint8 ``(B, H, W, 3)`` or float ``(B, 3, H, W)`` in
        ``[0, 1]``) by the built-in encoder.

        Raises:
            ValueError: a network without a built-in encoder (its tokens come from a DINOv2), or bad images.
        """
        if self.encoder is None:
            raise ValueError("this image DiT has no image encoder of its own; its tokens come from a DINOv2")
        return self.encoder.encode(images)

    @staticmethod
    def null_tokens(tokens: torch.Tensor) -> torch.Tensor:
        """All-zero tokens like ``tokens`` ``(B, N, C)``: the unconditional branch of guidance."""
        return torch.zeros_like(tokens)

    @staticmethod
    def keep_mask(batch: int, prob: float, device: torch.device | str,
                  generator: torch.Generator | None = None) -> torch.Tensor:
        """``(B,)`` bool: which samples keep their condition when each is dropped with probability ``prob``
        (``forward``'s ``keep``, for a network that encodes its own images)."""
        return ~_drop_mask(batch, prob, torch.device(device), generator)

    @staticmethod
    def drop_tokens(tokens: torch.Tensor, prob: float, generator: torch.Generator | None = None) -> torch.Tensor:
        """``(B, N, C)`` tokens with each sample's set zeroed with probability ``prob`` (training)."""
        keep = ~_drop_mask(tokens.shape[0], prob, tokens.device, generator)  # (B,)
        return tokens * keep.to(tokens.dtype)[:, None, None]  # (B, N, C)

    def forward(self, x: torch.Tensor, t: torch.Tensor, tokens: torch.Tensor | None = None,
                images: torch.Tensor | None = None, keep: torch.Tensor | None = None) -> torch.Tensor:
        """Velocity ``(B, C, H, W)``.

        Args:
            x: latents ``(B, C, H, W)``.
            t: flow times ``(B,)`` in ``[0, 1]`` (a scalar is broadcast).
            tokens: condition tokens ``(B, N, cond_dim)``, e.g. :class:`~diffgi.models.conditioning.DinoEncoder`'s.
            images: instead of ``tokens``, ``(B, 3, S, S)`` front views in ``[0, 1]`` for the built-in encoder
                (training: the gradient reaches it).
            keep: ``(B,)`` which samples keep their condition (the others get the null tokens: guidance dropout).

        Raises:
            ValueError: neither or both of ``tokens`` and ``images``, or inputs of the wrong shape.
        """
        self._check_x(x)
        b = x.shape[0]
        t = check_timesteps(t, b, x.device)  # (B,)
        if (tokens is None) == (images is None):
            raise ValueError("give the image DiT either tokens or images")
        if images is not None:
            tokens = self.encode_images(images)  # (B, N, C_cond)
        if tokens.dim() != 3 or tokens.shape[0] != b or tokens.shape[2] != self.cond_dim or tokens.shape[1] == 0:
            raise ValueError(f"tokens must be ({b}, N, {self.cond_dim}) with N >= 1, got {tuple(tokens.shape)}")
        tokens = tokens.to(self.pos_embed.dtype)  # (B, M, C_cond)
        if keep is not None:
            if keep.shape != (b,):
                raise ValueError(f"keep must be ({b},), got {tuple(keep.shape)}")
            tokens = tokens * keep.to(tokens.dtype)[:, None, None]
        c = self.t_embedder(t) + self.pool_proj(tokens.mean(dim=1))  # (B, D)
        context = self.token_proj(tokens)  # (B, M, D)
        return self._trunk(x, c, context)  # (B, C, H, W)


DiTFactory = Callable[..., _DiT]
DIT_PRESETS: dict[str, DiTFactory] = {
    "DiT-Tiny": lambda cls=LabelDiT, **kw: cls(hidden_size=64, depth=2, num_heads=2, patch_size=2, **kw),
    "DiT-S/2": lambda cls=LabelDiT, **kw: cls(hidden_size=384, depth=12, num_heads=6, patch_size=2, **kw),
    "DiT-B/2": lambda cls=LabelDiT, **kw: cls(hidden_size=768, depth=12, num_heads=12, patch_size=2, **kw),
    "DiT-L/2": lambda cls=LabelDiT, **kw: cls(hidden_size=1024, depth=24, num_heads=16, patch_size=2, **kw),
}


def dit_from_preset(name: str, cls: type[_DiT] = LabelDiT, **kwargs: object) -> _DiT:
    """A ``cls`` (:class:`LabelDiT` or :class:`ImageDiT`) of preset size ``name``.

    Raises:
        ValueError: an unknown preset name.
    """
    if name not in DIT_PRESETS:
        raise ValueError(f"unknown DiT preset {name!r}; choose one of {', '.join(DIT_PRESETS)}")
    return DIT_PRESETS[name](cls, **kwargs)
