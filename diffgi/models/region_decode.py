"""Decode a window of a latent: the preview of a local edit decodes only the cells the edit re-sampled.

A local edit holds every latent cell outside its mask to the last drape's latent, so the decoded image changes
mostly inside the mask's window. :func:`decode_region` runs the decoder's middle block (attention over the whole
latent) on the whole latent, then its upsampling path on the window grown by a halo of cells; its GroupNorms use
the whole image's statistics: those of a whole decode of the last drape's latent (:func:`decode_recording`, kept
per latent cell) with the window's cells replaced by the window's own values. The pixels of the window's interior
then match a whole decode of the edited latent closely, and outside it the last drape's decoded image stands in.

Both run the decoder's modules functionally (no hooks, no swapped forwards), so another thread may use the same
decoder meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from diffgi.models.autoencoder import AutoencoderKL, ResnetBlock


@dataclass(frozen=True)
class NormStats:
    """The input statistics of each GroupNorm of the decoder's upsampling path (by its place in it), per latent
    cell of a whole decode: ``sum`` and ``sq`` ``(1, G, h, w)`` the sums of the values and of their squares over
    each cell's pixels (float64), ``count`` the values a cell holds per group."""

    sum: dict[str, torch.Tensor]
    sq: dict[str, torch.Tensor]
    count: dict[str, int]


@dataclass(frozen=True)
class _Window:
    """A decoded window of the latent: its top-left cell ``origin``, its size in cells, and the cells ``rows`` x
    ``cols`` (the window's own) whose values are trusted, not yet reached by the zeros beyond the window."""

    origin: tuple[int, int]
    size: tuple[int, int]
    rows: tuple[int, int]
    cols: tuple[int, int]


def _cell_sums(x: torch.Tensor, groups: int, cells: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor, int]:
    """``x`` ``(1, C, H, W)`` over ``cells`` = ``(h, w)`` latent cells: per group and cell the sum and the sum of
    squares ``(1, G, h, w)`` (float64), and the values per group and cell."""
    b, c, hh, ww = x.shape
    h, w = cells
    f = hh // h
    g = x.double().reshape(b, groups, c // groups, h, f, w, f)
    return g.sum(dim=(2, 4, 6)), (g * g).sum(dim=(2, 4, 6)), (c // groups) * f * f


def _norm(m: nn.GroupNorm, x: torch.Tensor, name: str, stats: NormStats, window: _Window | None,
          latent: tuple[int, int]) -> torch.Tensor:
    """GroupNorm ``m`` of ``x`` with the statistics of the whole image.

    ``window`` ``None``: ``x`` is the whole image of a ``latent`` = ``(h, w)`` latent; its statistics are recorded in
    ``stats``. Else ``x`` is that window of an image and ``stats`` a whole decode's (of another latent): the
    whole image's statistics are the recorded ones with the window's trusted cells replaced by the window's own.
    """
    b, c, hh, ww = x.shape
    groups = m.num_groups
    if window is None:
        s, q, n = _cell_sums(x, groups, latent)
        stats.sum[name], stats.sq[name], stats.count[name] = s, q, n
        total, total_sq = s.sum(dim=(2, 3)), q.sum(dim=(2, 3))
    else:
        per = hh // window.size[0]
        (a, e), (p, d) = window.rows, window.cols
        s, q, _ = _cell_sums(x[:, :, a * per:e * per, p * per:d * per], groups, (e - a, d - p))
        r0, c0 = window.origin
        cut = (slice(None), slice(None), slice(r0 + a, r0 + e), slice(c0 + p, c0 + d))
        total = stats.sum[name].sum(dim=(2, 3)) - stats.sum[name][cut].sum(dim=(2, 3)) + s.sum(dim=(2, 3))
        total_sq = stats.sq[name].sum(dim=(2, 3)) - stats.sq[name][cut].sum(dim=(2, 3)) + q.sum(dim=(2, 3))
    count = stats.count[name] * latent[0] * latent[1]
    mean = total / count
    var = (total_sq / count - mean * mean).clamp_min(0.0)
    g = x.reshape(b, groups, -1)
    g = (g - mean[..., None].to(x.dtype)) * torch.rsqrt(var[..., None].to(x.dtype) + m.eps)
    return g.reshape(b, c, hh, ww) * m.weight.view(1, -1, 1, 1) + m.bias.view(1, -1, 1, 1)


def _resnet(r: ResnetBlock, x: torch.Tensor, name: str, stats: NormStats, window: _Window | None,
            latent: tuple[int, int]) -> torch.Tensor:
    h = r.conv1(F.silu(_norm(r.norm1, x, f"{name}.norm1", stats, window, latent)))
    h = r.conv2(F.silu(_norm(r.norm2, h, f"{name}.norm2", stats, window, latent)))
    return (x if r.conv_shortcut is None else r.conv_shortcut(x)) + h


def _middle(ae: AutoencoderKL, z: torch.Tensor) -> torch.Tensor:
    d = ae.decoder
    return d.mid_block(d.conv_in(ae.post_quant_conv(z)))


def _upsampling(ae: AutoencoderKL, x: torch.Tensor, stats: NormStats, window: _Window | None,
                latent: tuple[int, int]) -> torch.Tensor:
    d = ae.decoder
    for i, block in enumerate(d.up_blocks):
        for j, r in enumerate(block.resnets):
            x = _resnet(r, x, f"up{i}.res{j}", stats, window, latent)
        for s in getattr(block, "upsamplers", ()):
            x = s(x)
    return d.conv_out(F.silu(_norm(d.conv_norm_out, x, "out", stats, window, latent)))


@torch.no_grad()
def decode_recording(ae: AutoencoderKL, z_14hw: torch.Tensor) -> tuple[torch.Tensor, NormStats]:
    """The whole decode of ``(1, 4, h, w)`` ``z`` (raw, as :meth:`AutoencoderKL.decode` takes it) and its
    upsampling path's GroupNorm statistics per latent cell: ``((1, C, 8h, 8w), stats)``."""
    stats = NormStats({}, {}, {})
    latent = (z_14hw.shape[-2], z_14hw.shape[-1])
    return _upsampling(ae, _middle(ae, z_14hw), stats, None, latent), stats


TRUSTED = 1  # cells of the halo, beyond the window asked for, whose values count toward the statistics


@torch.no_grad()
def decode_region(ae: AutoencoderKL, z_14hw: torch.Tensor, rows: tuple[int, int], cols: tuple[int, int],
                  stats: NormStats, halo: int = 4) -> tuple[torch.Tensor, tuple[int, int]]:
    """Decode the latent cells ``rows[0]:rows[1]`` x ``cols[0]:cols[1]`` of ``z`` (raw ``(1, 4, h, w)``), grown by
    ``halo`` cells on each side within the latent.

    Each GroupNorm's statistics are those of a whole decode (``stats``, :func:`decode_recording`, e.g. of the latent
    before an edit) with the cells of the window (and :data:`TRUSTED` halo cells) replaced by the window's own,
    so a window that holds every cell ``z`` changed gets nearly the whole image's statistics of ``z``.

    Returns:
        ``(x, (r0, c0))``: the decoded window ``(1, C, 8 h', 8 w')`` and the latent cell of its top-left corner;
        pixel ``(i, j)`` of ``x`` is pixel ``(8 r0 + i, 8 c0 + j)`` of a whole decode. Pixels within ``8 halo`` of
        a window edge that is not the image's own see zeros beyond it and are not to be used.

    Raises:
        ValueError: an empty or out-of-range window, a negative halo, or statistics of another latent size.
    """
    _, _, h, w = z_14hw.shape
    (a, b), (c, e) = rows, cols
    if not (0 <= a < b <= h and 0 <= c < e <= w) or halo < 0:
        raise ValueError(f"the window rows {rows} x cols {cols} (halo {halo}) is not inside the {h} x {w} latent")
    if any(tuple(t.shape[-2:]) != (h, w) for t in stats.sum.values()):
        raise ValueError(f"the GroupNorm statistics are of another latent size than {h} x {w}")
    r0, r1, c0, c1 = max(a - halo, 0), min(b + halo, h), max(c - halo, 0), min(e + halo, w)
    k = min(TRUSTED, halo)
    window = _Window((r0, c0), (r1 - r0, c1 - c0), (max(a - k, 0) - r0, min(b + k, h) - r0),
                     (max(c - k, 0) - c0, min(e + k, w) - c0))
    x = _middle(ae, z_14hw)[:, :, r0:r1, c0:c1]
    return _upsampling(ae, x, stats, window, (h, w)), (r0, c0)
