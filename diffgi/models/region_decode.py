"""Decode a window of a latent: the preview of a local edit decodes only the cells the edit re-sampled.

A local edit holds every latent cell outside its mask to the last drape's latent, so the decoded image changes
mostly inside the mask's windows (one per edited panel, say). :func:`decode_region` runs the decoder's middle block
(attention over the whole latent) on the whole latent, then its upsampling path on each window grown by a halo of
cells, all in step; its GroupNorms use the whole image's statistics: those of a whole decode of the last drape's
latent (:func:`decode_recording`, kept per latent cell) with the windows' cells replaced by the windows' own
values. The pixels of a window's interior then match a whole decode of the edited latent closely, and outside the
windows the last drape's decoded image stands in.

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


def _cell_sums(x: torch.Tensor, groups: int, cells: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """``x`` ``(1, C, H, W)`` over ``cells`` = ``(h, w)`` latent cells: per group and cell the sum and the sum of
    squares ``(1, G, h, w)`` (summed in ``x``'s precision over a cell, float64 after)."""
    b, c, hh, _ = x.shape
    h, w = cells
    f = hh // h
    per = float(f * f)
    s = F.avg_pool2d(x, f) * per  # (B, C, h, w): a pooling, which the exported graph runs fast
    q = F.avg_pool2d(x * x, f) * per
    s = s.reshape(b, groups, c // groups, h, w).sum(dim=2)
    q = q.reshape(b, groups, c // groups, h, w).sum(dim=2)
    return s.double(), q.double()


def _norm(m: nn.GroupNorm, xs: list[torch.Tensor], name: str, stats: NormStats, windows: list[_Window] | None,
          latent: tuple[int, int]) -> list[torch.Tensor]:
    """GroupNorm ``m`` of each of ``xs`` with the statistics of the whole image.

    ``windows`` ``None``: ``xs`` is ``[the whole image]`` of a ``latent`` = ``(h, w)`` latent; its statistics are
    recorded in ``stats``. Else ``xs`` are those windows of an image and ``stats`` a whole decode's (of another
    latent): the whole image's statistics are the recorded ones with every window's trusted cells replaced by the
    window's own values.
    """
    groups = m.num_groups
    if windows is None:
        s, q = _cell_sums(xs[0], groups, latent)
        stats.sum[name], stats.sq[name] = s, q
        total, total_sq = s.sum(dim=(2, 3)), q.sum(dim=(2, 3))
    else:
        total, total_sq = stats.sum[name].sum(dim=(2, 3)), stats.sq[name].sum(dim=(2, 3))
        for x, win in zip(xs, windows, strict=True):
            per = x.shape[-2] // win.size[0]
            (a, e), (p, d) = win.rows, win.cols
            s, q = _cell_sums(x[:, :, a * per:e * per, p * per:d * per], groups, (e - a, d - p))
            r0, c0 = win.origin
            cut = (slice(None), slice(None), slice(r0 + a, r0 + e), slice(c0 + p, c0 + d))
            total = total - stats.sum[name][cut].sum(dim=(2, 3)) + s.sum(dim=(2, 3))
            total_sq = total_sq - stats.sq[name][cut].sum(dim=(2, 3)) + q.sum(dim=(2, 3))
    count = stats.count[name] * latent[0] * latent[1]
    mean = total / count
    var = (total_sq / count - mean * mean).clamp_min(0.0)
    out = []
    for x in xs:
        b, c, hh, ww = x.shape
        g = x.reshape(b, groups, -1)
        g = (g - mean[..., None].to(x.dtype)) * torch.rsqrt(var[..., None].to(x.dtype) + m.eps)
        out.append(g.reshape(b, c, hh, ww) * m.weight.view(1, -1, 1, 1) + m.bias.view(1, -1, 1, 1))
    return out


def _resnet(r: ResnetBlock, xs: list[torch.Tensor], name: str, stats: NormStats, windows: list[_Window] | None,
            latent: tuple[int, int]) -> list[torch.Tensor]:
    hs = [r.conv1(F.silu(h)) for h in _norm(r.norm1, xs, f"{name}.norm1", stats, windows, latent)]
    hs = [r.conv2(F.silu(h)) for h in _norm(r.norm2, hs, f"{name}.norm2", stats, windows, latent)]
    return [(x if r.conv_shortcut is None else r.conv_shortcut(x)) + h for x, h in zip(xs, hs, strict=True)]


def _middle(ae: AutoencoderKL, z: torch.Tensor) -> torch.Tensor:
    d = ae.decoder
    return d.mid_block(d.conv_in(ae.post_quant_conv(z)))


def _upsampling(ae: AutoencoderKL, xs: list[torch.Tensor], stats: NormStats, windows: list[_Window] | None,
                latent: tuple[int, int]) -> list[torch.Tensor]:
    d = ae.decoder
    for i, block in enumerate(d.up_blocks):
        for j, r in enumerate(block.resnets):
            xs = _resnet(r, xs, f"up{i}.res{j}", stats, windows, latent)
        for s in getattr(block, "upsamplers", ()):
            xs = [s(x) for x in xs]
    return [d.conv_out(F.silu(x)) for x in _norm(d.conv_norm_out, xs, "out", stats, windows, latent)]


@torch.no_grad()
def decode_recording(ae: AutoencoderKL, z_14hw: torch.Tensor) -> tuple[torch.Tensor, NormStats]:
    """The whole decode of ``(1, 4, h, w)`` ``z`` (raw, as :meth:`AutoencoderKL.decode` takes it) and its
    upsampling path's GroupNorm statistics per latent cell: ``((1, C, 8h, 8w), stats)``."""
    stats = NormStats({}, {}, norm_counts(ae))
    latent = (z_14hw.shape[-2], z_14hw.shape[-1])
    return _upsampling(ae, [_middle(ae, z_14hw)], stats, None, latent)[0], stats


def norm_names(ae: AutoencoderKL) -> list[str]:
    """The GroupNorms of the decoder's upsampling path, in the order :func:`decode_recording` meets them."""
    d = ae.decoder
    names = [f"up{i}.res{j}.{n}" for i, block in enumerate(d.up_blocks) for j in range(len(block.resnets))
             for n in ("norm1", "norm2")]
    return [*names, "out"]


def norm_counts(ae: AutoencoderKL) -> dict[str, int]:
    """The values per group and latent cell of each of :func:`norm_names` (``NormStats.count``): its channels per
    group times the pixels of a latent cell at its resolution."""
    d = ae.decoder
    out = {}
    for i, block in enumerate(d.up_blocks):
        for j, r in enumerate(block.resnets):
            for n in ("norm1", "norm2"):
                m = getattr(r, n)
                out[f"up{i}.res{j}.{n}"] = (m.num_channels // m.num_groups) * 4 ** i
    m = d.conv_norm_out
    out["out"] = (m.num_channels // m.num_groups) * 4 ** (len(d.up_blocks) - 1)
    return out


class RecordingDecoder(nn.Module):
    """:func:`decode_recording` as a module with plain outputs (what :mod:`diffgi.runtime` exports): ``z`` ->
    ``(x, sum, sq for each of` :func:`norm_names` ``)``."""

    def __init__(self, ae: AutoencoderKL) -> None:
        super().__init__()
        self.ae = ae
        self.names = norm_names(ae)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x, stats = decode_recording(self.ae, z)
        return (x, *(t.float() for n in self.names for t in (stats.sum[n], stats.sq[n])))

    def stats_of(self, outputs: list[torch.Tensor]) -> tuple[torch.Tensor, NormStats]:
        """The decode and the :class:`NormStats` of :meth:`forward`'s ``outputs``."""
        it = iter(outputs[1:])
        stats = NormStats({}, {}, norm_counts(self.ae))
        for n in self.names:
            stats.sum[n], stats.sq[n] = next(it).double(), next(it).double()
        return outputs[0], stats


TRUSTED = 1  # cells of the halo, beyond the window asked for, whose values count toward the statistics

Box = tuple[tuple[int, int], tuple[int, int]]  # latent cells (rows, cols), end exclusive


def grown(box: Box, halo: int, shape: tuple[int, int]) -> Box:
    """``box`` grown by ``halo`` cells on each side, within a latent of ``shape`` ``(h, w)``."""
    (a, b), (c, e) = box
    return (max(a - halo, 0), min(b + halo, shape[0])), (max(c - halo, 0), min(e + halo, shape[1]))


def merge_boxes(boxes: list[Box], halo: int, shape: tuple[int, int]) -> list[Box]:
    """``boxes`` with those whose halo-grown windows overlap merged into their common bounding box (repeatedly), so
    that no latent cell is decoded, or counted in the statistics, twice."""
    out = list(boxes)
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                (a1, b1), (c1, e1) = grown(out[i], halo, shape)
                (a2, b2), (c2, e2) = grown(out[j], halo, shape)
                if a1 < b2 and a2 < b1 and c1 < e2 and c2 < e1:
                    (p, q), (r, t) = out[i]
                    (u, v), (x, y) = out[j]
                    out[i] = (min(p, u), max(q, v)), (min(r, x), max(t, y))
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out


@torch.no_grad()
def decode_region(ae: AutoencoderKL, z_14hw: torch.Tensor, boxes: list[Box], stats: NormStats,
                  halo: int = 4) -> list[tuple[torch.Tensor, tuple[int, int]]]:
    """Decode the latent cells of each box ``((r0, r1), (c0, c1))`` of ``z`` (raw ``(1, 4, h, w)``), grown by
    ``halo`` cells on each side within the latent; the grown boxes must not overlap (:func:`merge_boxes`).

    Each GroupNorm's statistics are those of a whole decode (``stats``, :func:`decode_recording`, e.g. of the latent
    before an edit) with the cells of the boxes (and :data:`TRUSTED` halo cells) replaced by the windows' own, so
    windows that hold every cell ``z`` changed get nearly the whole image's statistics of ``z``.

    Returns:
        Per box ``(x, (r0, c0))``: its decoded window ``(1, C, 8 h', 8 w')`` and the latent cell of the window's
        top-left corner; pixel ``(i, j)`` of ``x`` is pixel ``(8 r0 + i, 8 c0 + j)`` of a whole decode. Pixels
        within ``8 halo`` of a window edge that is not the image's own see zeros beyond it and are not to be used.

    Raises:
        ValueError: no box, an empty or out-of-range box, overlapping grown boxes, a negative halo, or statistics
            of another latent size.
    """
    _, _, h, w = z_14hw.shape
    if not boxes:
        raise ValueError("no window to decode")
    for (a, b), (c, e) in boxes:
        if not (0 <= a < b <= h and 0 <= c < e <= w) or halo < 0:
            raise ValueError(f"the window rows {(a, b)} x cols {(c, e)} (halo {halo}) is not inside the {h} x {w} "
                             "latent")
    if len(merge_boxes(boxes, halo, (h, w))) != len(boxes):
        raise ValueError("the windows overlap once grown by the halo; merge them first (merge_boxes)")
    if any(tuple(t.shape[-2:]) != (h, w) for t in stats.sum.values()):
        raise ValueError(f"the GroupNorm statistics are of another latent size than {h} x {w}")
    middle = _middle(ae, z_14hw)
    k = min(TRUSTED, halo)
    xs, windows = [], []
    for box in boxes:
        (r0, r1), (c0, c1) = grown(box, halo, (h, w))
        (a, b), (c, e) = grown(box, k, (h, w))
        windows.append(_Window((r0, c0), (r1 - r0, c1 - c0), (a - r0, b - r0), (c - c0, e - c0)))
        xs.append(middle[:, :, r0:r1, c0:c1])
    return [(x, win.origin) for x, win in zip(_upsampling(ae, xs, stats, windows, (h, w)), windows, strict=True)]
