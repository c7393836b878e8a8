"""One chart layout per garment family: every panel of a family in the same place on the canvas, at one scale.

A geometry image packs its garment's charts as tightly as they go (:func:`diffgi.charts.pack_charts`), so where a
panel lands depends on the sizes of all the others: across the design-space training garments the canvas centre of
one panel (a dress's back, a hoodie's sleeve) moves by 50 to 120 pixels of 256 from garment to garment. A generator
that makes a garment from nothing but its family must then learn every packing at once, and with a few hundred
garments it mixes them: panels half here, half there, which decode as crumpled sheets. :class:`FamilySlots` gives
each panel of a family a fixed slot instead: the largest box the panel has in any of the family's garments, all the
slots packed once (:func:`~diffgi.charts.pack_charts`) at one scale, and each garment's panel centred in its slot.
A family layout fills less of the canvas than a garment's own packing, in exchange for a canvas whose every region
always holds the same panel: on the design-space set 0.23-0.34 of the canvas for tops, hoodies and dresses (0.5 for
trousers) against 0.58 packed, since the slots must hold each panel's largest version and every optional panel.
At that density the shipped VAE (trained on packed layouts) reconstructs positions about three times worse
(mean error 0.09 against 0.03 m for a hoodie), and 21% of its reconstructions of family-laid-out training garments
are whole garments of their class against 71% packed (``docs/results.md``): a generator on family layouts wants a
VAE trained on them. Slots are a training-data choice: garments generated without a pattern find their charts from
the decoded TSDF (:mod:`diffgi.free_pipelines`), whatever the layout. ``python -m training.latents --layout family``
builds a latent cache in family layouts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from diffgi.charts import ChartPlacement, Layout, chart_uv_stats, mesh_charts, pack_charts
from diffgi.mesh import UVMesh


@dataclass(frozen=True)
class FamilySlots:
    """The slots of one family's panels on a canvas of ``resolution`` base pixels.

    Attributes:
        family: the family's name.
        resolution: the canvas side in base pixels (the geometry image's ``base_resolution``).
        px_per_uv: base pixels per pattern unit (cm), the one scale of every garment of the family.
        padding: base pixels between slots.
        slots: panel name -> ``(x, y, w, h)``: the slot's top-left corner (base pixels) and its size in pattern
            units.
    """

    family: str
    resolution: int
    px_per_uv: float
    padding: float
    slots: dict[str, tuple[float, float, float, float]]

    def layout(self, names: list[str], uv_min_c2: np.ndarray, uv_max_c2: np.ndarray,
               uv_area_c: np.ndarray) -> Layout:
        """The layout of one garment's panels (``names`` with their ``(C, 2)`` UV boxes and ``(C,)`` UV areas):
        each centred in its slot, unturned.

        Raises:
            ValueError: a panel the family has no slot for, or one larger than its slot.
        """
        s = self.px_per_uv
        placements = []
        for k, name in enumerate(names):
            if name not in self.slots:
                raise ValueError(f"the {self.family} layout has no slot for panel {name!r}; rebuild it from garments "
                                 f"that have it")
            x, y, w, h = self.slots[name]
            size = np.asarray(uv_max_c2[k], dtype=np.float64) - np.asarray(uv_min_c2[k], dtype=np.float64)
            if size[0] > w * (1 + 1e-6) or size[1] > h * (1 + 1e-6):
                raise ValueError(f"panel {name!r} ({size[0]:.1f} x {size[1]:.1f}) is larger than its {self.family} "
                                 f"slot ({w:.1f} x {h:.1f}); rebuild the layout from garments that include it")
            offset = (x + s * (w - size[0]) / 2, y + s * (h - size[1]) / 2)
            placements.append(ChartPlacement(name, (float(uv_min_c2[k][0]), float(uv_min_c2[k][1])),
                                             (float(uv_max_c2[k][0]), float(uv_max_c2[k][1])), 0,
                                             (float(offset[0]), float(offset[1]))))
        fill = float(np.sum(uv_area_c) * s**2 / float(self.resolution) ** 2)
        return Layout(self.resolution, float(s), float(self.padding), tuple(placements), fill)

    def mesh_layout(self, mesh: UVMesh) -> Layout:
        """The layout of a drape whose groups are its panels (pattern UVs)."""
        return self.layout(*_uv_boxes(mesh))

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"family": self.family, "resolution": self.resolution, "px_per_uv": self.px_per_uv,
                "padding": self.padding, "slots": {k: list(v) for k, v in self.slots.items()}}

    @classmethod
    def from_dict(cls, d: dict) -> FamilySlots:
        """Inverse of :meth:`to_dict`.

        Raises:
            ValueError: a dict of the wrong form.
        """
        try:
            slots = {str(k): tuple(float(x) for x in v) for k, v in d["slots"].items()}
            out = cls(str(d["family"]), int(d["resolution"]), float(d["px_per_uv"]), float(d["padding"]),
                      slots)  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ValueError(f"not a family layout ({exc})") from exc
        if any(len(v) != 4 or not all(math.isfinite(x) for x in v) for v in out.slots.values()) or \
                not out.px_per_uv > 0:
            raise ValueError(f"not a family layout: slots need four finite numbers and px_per_uv > 0 "
                             f"({out.family})")
        return out


def _uv_boxes(mesh: UVMesh) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """A drape's panel names (its groups) with their ``(C, 2)`` UV box corners and ``(C,)`` UV areas."""
    m, face_chart, names = mesh_charts(mesh, "groups")
    return (list(names), *chart_uv_stats(m, face_chart, len(names)))


def panel_boxes(mesh: UVMesh) -> dict[str, tuple[float, float]]:
    """Each panel's UV box size ``(w, h)`` (pattern units) of a drape whose groups are its panels."""
    names, uv_min, uv_max, _ = _uv_boxes(mesh)
    return {name: (float(b[0] - a[0]), float(b[1] - a[1])) for name, a, b in zip(names, uv_min, uv_max,
                                                                                  strict=True)}


def build_slots(family: str, garments: Iterable[dict[str, tuple[float, float]]], resolution: int = 1024,
                padding: float = 16.0) -> FamilySlots:
    """The slots of a family from its garments' panel boxes (each a dict name -> ``(w, h)``, e.g.
    :func:`panel_boxes`): per panel the largest width and height, packed once at one scale.

    Raises:
        ValueError: no garments, or boxes that cannot be packed.
    """
    sizes: dict[str, list[float]] = {}
    for boxes in garments:
        for name, (w, h) in boxes.items():
            cur = sizes.setdefault(name, [0.0, 0.0])
            cur[0], cur[1] = max(cur[0], float(w)), max(cur[1], float(h))
    if not sizes:
        raise ValueError(f"no garments of family {family!r} to lay out")
    names = sorted(sizes)
    wh = np.asarray([sizes[n] for n in names], dtype=np.float64)
    packed = pack_charts(np.zeros_like(wh), wh, wh.prod(axis=1), names, resolution, padding)
    slots = {c.name: (c.offset[0], c.offset[1], float(wh[k, 0]), float(wh[k, 1]))
             for k, c in enumerate(packed.charts)}
    return FamilySlots(family, int(resolution), packed.px_per_uv, float(padding), slots)


def slots_to_json(slots: dict[str, FamilySlots]) -> str:
    """Family layouts as JSON text (``{"families": {name: slots}}``)."""
    return json.dumps({"families": {k: v.to_dict() for k, v in sorted(slots.items())}}, indent=1) + "\n"


def slots_from_json(text: str, source: str = "family layouts") -> dict[str, FamilySlots]:
    """Inverse of :func:`slots_to_json`.

    Raises:
        ValueError: not JSON or not of that form (named with ``source``).
    """
    try:
        d = json.loads(text)
        return {k: FamilySlots.from_dict(v) for k, v in d["families"].items()}
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError, ValueError) as exc:
        raise ValueError(f"{source}: not family layouts ({exc})") from exc
