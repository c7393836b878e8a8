"""What the generators are conditioned on: time, class labels, images and sewing-pattern maps.

- :func:`timestep_embedding` / :class:`TimestepEmbedder`: flow time ``t`` in ``[0, 1]``.
- :class:`LabelVocabulary`: class names <-> indices, with a null class for guidance.
- :class:`DinoEncoder`: a frozen DINOv2 (transformers) read from a local folder; tokens for
  the image DiT's cross-attention. ``transformers`` is needed only when it is used.
- :func:`pattern_condition`: the drape UNet's pattern map in one of :data:`CONDITIONS`.
- :class:`OccupancyEncoder`: a strided CNN pyramid over a ``(B, C, 256, 256)`` pattern map
  (occupancy 0/1 or TSDF / 15, and the placement channels), one feature map per UNet level.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from diffgi.models.image_encoder import images_to_unit
from diffgi.pipeline_config import CONDITIONS

if TYPE_CHECKING:
    from transformers import Dinov2Config, Dinov2Model

# the drape UNet's pattern maps: the exact TSDF / truncation, its sign (+-1 occupancy, the paper's
# ablation), or the TSDF and the 3D position each pattern point starts the drape at (3 channels)
CONDITION_CHANNELS = {"tsdf": 1, "occupancy": 1, "tsdf+placement": 4}
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def check_timesteps(t: torch.Tensor | float, batch: int, device: torch.device | None = None) -> torch.Tensor:
    """``t`` as a ``(batch,)`` float tensor; a scalar (or one value) is broadcast.

    Raises:
        ValueError: an integer tensor (DiT-style 0..999 steps) or the wrong length.
    """
    t = torch.as_tensor(t, device=device)
    if not t.is_floating_point():
        raise ValueError(f"t must be a float tensor of flow times in [0, 1], got dtype {t.dtype}")
    if t.numel() == 1:
        return t.reshape(1).expand(batch)
    if t.shape != (batch,):
        raise ValueError(f"t must be ({batch},) for a batch of {batch}, got {tuple(t.shape)}")
    return t


def timestep_embedding(t: torch.Tensor, dim: int, scale: float = 1000.0, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal features ``(B, dim)`` of ``scale * t`` for ``t`` ``(B,)`` in ``[0, 1]``.

    ``scale`` spreads ``[0, 1]`` over the range the DiT/ADM frequencies were made for.
    """
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = scale * t.float()[:, None] * freqs[None]  # (B, half)
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)  # (B, 2 half)
    return F.pad(emb, (0, dim % 2))  # (B, dim)


class TimestepEmbedder(nn.Module):
    """``t`` ``(B,)`` -> ``(B, hidden)``: sinusoidal features through a two-layer MLP (as DiT)."""

    def __init__(self, hidden: int, freq_dim: int = 256) -> None:
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = nn.Sequential(nn.Linear(freq_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        """``(B, hidden)`` embedding of flow times ``t`` ``(B,)``."""
        freq = timestep_embedding(t, self.freq_dim)  # (B, F)
        return self.mlp(freq.to(self.mlp[0].weight.dtype))  # (B, hidden)


class LabelVocabulary:
    """Class names <-> indices ``0..n-1``; index ``n`` is the null (unconditional) class.

    Args:
        names: the class names, unique and non-empty, in index order.
    """

    def __init__(self, names: Sequence[str]) -> None:
        names = list(names)
        if not names:
            raise ValueError("a label vocabulary needs at least one class name")
        bad = [n for n in names if not isinstance(n, str) or not n]
        if bad:
            raise ValueError(f"class names must be non-empty strings, got {bad!r}")
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"class names must be unique; repeated: {', '.join(dupes)}")
        self.names: tuple[str, ...] = tuple(names)
        self._index = {n: i for i, n in enumerate(names)}

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"LabelVocabulary({list(self.names)!r})"

    @property
    def num_classes(self) -> int:
        """The number of real classes (the DiT's ``num_classes``)."""
        return len(self.names)

    @property
    def null_index(self) -> int:
        """The index of the null class, ``num_classes``."""
        return len(self.names)

    def index(self, name: str) -> int:
        """The index of class ``name``; ValueError naming the known classes if unknown."""
        if name not in self._index:
            raise ValueError(f"unknown label {name!r}; known labels: {', '.join(self.names)}")
        return self._index[name]

    def name(self, index: int) -> str:
        """The class name at ``index`` (the null class has none)."""
        if index == self.null_index:
            raise ValueError(f"index {index} is the null class, which has no name")
        if not 0 <= index < len(self.names):
            raise ValueError(f"label index {index} out of range 0..{len(self.names) - 1}")
        return self.names[index]

    def encode(self, names: Sequence[str | None], device: torch.device | str | None = None) -> torch.Tensor:
        """``(B,)`` int64 indices of ``names``; ``None`` gives the null class."""
        return torch.tensor([self.null_index if n is None else self.index(n) for n in names], device=device)

    def decode(self, indices: torch.Tensor | Sequence[int]) -> list[str | None]:
        """Names of ``(B,)`` indices; the null class gives ``None``."""
        return [None if int(i) == self.null_index else self.name(int(i)) for i in indices]


def pattern_condition(tsdf_b1rr: torch.Tensor, mode: str, placement_b3rr: torch.Tensor | None = None) -> torch.Tensor:
    """The drape UNet's pattern map ``(B, C, R, R)`` (``C`` = :data:`CONDITION_CHANNELS`), float32 in ``[-1, 1]``.

    Args:
        tsdf_b1rr: the pattern's TSDF / truncation (positive inside the panels).
        mode: one of :data:`CONDITIONS`.
        placement_b3rr: for ``tsdf+placement``, each pixel's drape start position in the
            generator's position frame (``(P - center) / scale``); clipped to ``[-1, 1]`` and
            set to 0 outside the panels.

    Raises:
        ValueError: an unknown mode, or placement missing (or of the wrong shape) for ``tsdf+placement``.
    """
    if mode not in CONDITIONS:
        raise ValueError(f"condition {mode!r}: choose {', '.join(CONDITIONS)}")
    c = tsdf_b1rr.float()
    if mode == "occupancy":
        return torch.where(c > 0, 1.0, -1.0)
    if mode == "tsdf":
        return c
    if placement_b3rr is None:
        raise ValueError("the tsdf+placement condition needs the panels' placement map (rebuild a latent cache "
                         "made without one)")
    want = (c.shape[0], 3, *c.shape[2:])
    if tuple(placement_b3rr.shape) != want:
        raise ValueError(f"the placement map must be {want}, got {tuple(placement_b3rr.shape)}")
    p = torch.where(c > 0, placement_b3rr.to(c.device).float().clamp(-1, 1), 0.0)
    return torch.cat([c, p], dim=1)


class OccupancyEncoder(nn.Module):
    """A strided CNN pyramid over a pattern map, one feature map per UNet level.

    Stride-2 convolutions bring ``(B, C, S, S)`` down to the latent size, then one
    more per level; level ``l`` gives ``(B, channels[l], latent / 2^l, latent / 2^l)``.

    Args:
        channels: output channels per level, the first at the latent size.
        in_size: the pattern map's side ``S`` (256).
        latent_size: the latent's side (32); ``in_size / latent_size`` must be a power of two.
        in_channels: the pattern map's channels ``C`` (:data:`CONDITION_CHANNELS`).
    """

    def __init__(self, channels: Sequence[int], in_size: int = 256, latent_size: int = 32,
                 in_channels: int = 1) -> None:
        super().__init__()
        ratio = in_size // latent_size
        if in_size % latent_size or ratio & (ratio - 1):
            raise ValueError(f"in_size {in_size} must be a power-of-two multiple of latent_size {latent_size}")
        pre = int(math.log2(ratio))
        stem = [max(4, channels[0] >> (pre - k)) for k in range(1, pre)]  # channels before the latent size
        layers: list[nn.Module] = []
        c = in_channels
        for out in stem:
            layers += [nn.Conv2d(c, out, 3, stride=2, padding=1), nn.SiLU()]
            c = out
        self.stem = nn.Sequential(*layers)
        self.levels = nn.ModuleList()
        for i, out in enumerate(channels):
            stride = 2 if (i > 0 or pre > 0) else 1
            self.levels.append(
                nn.Sequential(
                    nn.Conv2d(c, out, 3, stride=stride, padding=1),
                    nn.SiLU(),
                    nn.Conv2d(out, out, 3, padding=1),
                    nn.SiLU(),
                )
            )
            c = out

    def forward(self, occupancy: torch.Tensor) -> list[torch.Tensor]:
        """Feature maps ``[(B, channels[l], latent / 2^l, latent / 2^l)]`` of ``(B, C, S, S)``."""
        h = self.stem(occupancy)  # (B, c, 2 latent, 2 latent)
        feats = []
        for level in self.levels:
            h = level(h)  # (B, channels[l], latent / 2^l, latent / 2^l)
            feats.append(h)
        return feats


def _require_transformers():
    try:
        import transformers
    except ImportError as exc:
        raise ImportError("DinoEncoder needs the 'transformers' package: pip install transformers") from exc
    return transformers


class DinoEncoder(nn.Module):
    """A frozen DINOv2 that turns front-view normal maps into tokens ``(B, N, C)``.

    ``N = 1 + (image_size / patch)^2`` (class token first). DINOv2-Large at its
    configured 518 px gives ``(B, 1370, 1024)``; pass ``image_size=224`` for 257
    tokens. The module stays in eval mode and carries no gradients.

    Args:
        model: a transformers ``Dinov2Model``.
        image_size: the side images are resized to; defaults to the model config's.
    """

    def __init__(self, model: Dinov2Model, image_size: int | None = None) -> None:
        super().__init__()
        self.model = model
        cfg = model.config
        self.patch_size = int(cfg.patch_size)
        self.image_size = int(image_size if image_size is not None else cfg.image_size)
        if self.image_size <= 0 or self.image_size % self.patch_size:
            raise ValueError(f"image_size {self.image_size} must be a positive multiple of the patch {self.patch_size}")
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.requires_grad_(False)
        self.eval()

    @classmethod
    def from_pretrained(cls, folder: str | os.PathLike[str], image_size: int | None = None) -> DinoEncoder:
        """Load a local transformers DINOv2 folder (``config.json`` + ``model.safetensors``).

        Nothing is downloaded (``local_files_only``) and nothing is unpickled.

        Raises:
            FileNotFoundError: no folder, no ``config.json`` or no safetensors weights.
            ValueError: the folder holds another kind of model.
        """
        transformers = _require_transformers()
        folder = Path(folder)
        if not (folder / "config.json").is_file():
            raise FileNotFoundError(f"{folder}: no config.json; expected a local transformers DINOv2 folder")
        model_type = json.loads((folder / "config.json").read_text(encoding="utf-8")).get("model_type")
        if model_type != "dinov2":
            raise ValueError(f"{folder}: a {model_type!r} model, not a DINOv2 ('dinov2') one")
        if not any((folder / n).is_file() for n in ("model.safetensors", "model.safetensors.index.json")):
            raise FileNotFoundError(f"{folder}: no model.safetensors; DINOv2 weights must be in safetensors format")
        model = transformers.Dinov2Model.from_pretrained(
            str(folder), local_files_only=True, use_safetensors=True, dtype=torch.float32
        )
        return cls(model, image_size=image_size)

    @classmethod
    def from_config(cls, config: Dinov2Config | Mapping[str, Any], image_size: int | None = None) -> DinoEncoder:
        """A randomly initialised DINOv2 of ``config`` (a ``Dinov2Config`` or its keyword arguments)."""
        transformers = _require_transformers()
        if isinstance(config, Mapping):
            config = transformers.Dinov2Config(**config)
        return cls(transformers.Dinov2Model(config), image_size=image_size)

    def train(self, mode: bool = True) -> DinoEncoder:
        """The encoder is frozen: it stays in eval mode whatever ``mode`` says."""
        return super().train(False)

    @property
    def hidden_size(self) -> int:
        """``C``, the token width (1024 for DINOv2-Large): the image DiT's ``cond_dim``."""
        return int(self.model.config.hidden_size)

    @property
    def num_tokens(self) -> int:
        """``N``, tokens per image: the class token plus one per patch."""
        return 1 + (self.image_size // self.patch_size) ** 2

    def preprocess(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Resize and normalise images for DINOv2.

        Args:
            images: uint8 ``(B, H, W, 3)`` (0..255) or float ``(B, 3, H, W)`` in ``[0, 1]``;
                normal maps as colours, ``n * 0.5 + 0.5``.

        Returns:
            ``(B, 3, image_size, image_size)`` float32, ImageNet-normalised, on the model's device.

        Raises:
            ValueError: another shape, dtype or value range.
        """
        x = images_to_unit(images, self.image_size, "bicubic").to(self.mean.device)
        return (x - self.mean) / self.std  # (B, 3, S, S)

    @torch.no_grad()
    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """Last hidden-state tokens ``(B, N, C)`` of preprocessed ``(B, 3, S, S)`` images."""
        if pixel_values.dim() != 4 or pixel_values.shape[1] != 3:
            raise ValueError(f"expected preprocessed (B, 3, S, S) images, got {tuple(pixel_values.shape)}")
        dtype = next(self.model.parameters()).dtype
        out = self.model(pixel_values=pixel_values.to(dtype))
        return out.last_hidden_state  # (B, N, C)

    def encode(self, images: torch.Tensor | np.ndarray) -> torch.Tensor:
        """Tokens ``(B, N, C)`` of raw images (see :meth:`preprocess`)."""
        return self(self.preprocess(images))
