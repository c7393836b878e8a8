"""A local edit's decode of only the latent cells it re-sampled (``DrapePipeline(region_decode=True)``).

A full drape made with ``keep_for_edits`` is decoded by the runtime's recording decoder, which keeps the decoder's
GroupNorm statistics of its latent (for the last :data:`KEPT_LATENTS` latents). An edit of that drape then decodes
only windows of the latent around the cells it re-sampled, grown by :data:`REGION_HALO` cells
(:func:`~diffgi.models.region_decode.decode_region`, with the kept statistics), and takes every other pixel's position
from the previous drape: the held panels stay exactly where they were.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from diffgi.runtime import torch_threads

if TYPE_CHECKING:
    from diffgi.pipeline import Edit, GarmentResult

KEPT_LATENTS = 2  # results whose decoder statistics ``keep_for_edits`` keeps
REGION_HALO = 4  # latent cells a region decode grows its window by (docs/results.md: 1-3 mm from the whole decode)
REGION_SHARE = 0.6  # windows grown by their halo over more of the latent than this: the whole decode


def _latent_key(z: torch.Tensor) -> str:
    """A key for a latent's values."""
    import hashlib

    return hashlib.sha1(z.detach().contiguous().numpy().tobytes()).hexdigest()


class RegionDecoding:
    """The decode that keeps its statistics, and the windows and positions of a region decode; mixed into
    :class:`~diffgi.pipeline.DrapePipeline` (before its base, whose ``_decode`` it extends)."""

    def _decode(self, z: torch.Tensor, keep: bool = False) -> torch.Tensor:
        """The decoded ``(C, R, R)`` image of a normalised latent; with ``keep``, its GroupNorm statistics kept for
        :meth:`_region_positions` (decoded by the runtime's recording decoder, which costs what the decode does)."""
        if not keep:
            return super()._decode(z)
        from diffgi.models.region_decode import decode_recording

        record = self.runtime.decode_recording or (lambda raw: decode_recording(self.vae.ae, raw))
        with torch.no_grad(), torch_threads(self.network_threads):
            x, stats = record(self._raw(z))
        kept = self.__dict__.setdefault("_norms", {})
        kept[_latent_key(z)] = stats
        while len(kept) > KEPT_LATENTS:
            kept.pop(next(iter(kept)))
        return x[0]

    def _windows(self, mask: torch.Tensor | None, edit: Edit | None) -> list | None:
        """The latent boxes ``(rows, cols)`` a region decode of an edit covers: one per connected piece of its mask,
        merged where their halos meet; ``None``: decode it whole (no mask, no statistics kept for the previous
        latent, or windows that cover most of the latent)."""
        from scipy import ndimage

        from diffgi.models.region_decode import grown, merge_boxes

        if mask is None or edit is None or _latent_key(edit.previous.latent) not in self.__dict__.get("_norms", {}):
            return None
        sel = mask[0, 0].numpy() > 0
        if not sel.any():
            return None
        pieces, _ = ndimage.label(sel)
        boxes = [((s.start, s.stop), (t.start, t.stop)) for s, t in ndimage.find_objects(pieces)]
        boxes = merge_boxes(boxes, REGION_HALO, sel.shape)
        cells = sum((b - a) * (e - c) for (a, b), (c, e) in (grown(x, REGION_HALO, sel.shape) for x in boxes))
        return boxes if cells <= REGION_SHARE * sel.size else None

    def _region_positions(self, z: torch.Tensor, boxes, previous: GarmentResult) -> np.ndarray:
        """``(3, R, R)`` positions (metres): the previous result's, with the boxes decoded from ``z``."""
        from diffgi.models.region_decode import decode_region

        stats = self.__dict__["_norms"][_latent_key(previous.latent)]
        with torch_threads(self.network_threads):
            parts = decode_region(self.vae.ae, self._raw(z), boxes, stats, REGION_HALO)
        pos = previous.gi.position.copy()
        for ((a, b), (c, e)), (x, (r0, c0)) in zip(boxes, parts, strict=True):
            pos[:, a * 8:b * 8, c * 8:e * 8] = self._positions(x[0, :, (a - r0) * 8:(b - r0) * 8,
                                                                 (c - c0) * 8:(e - c0) * 8])
        return pos
