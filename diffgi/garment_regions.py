"""Where on the body a garment of a class lies: the shape test of a garment generated without a pattern.

:mod:`diffgi.wholeness` asks whether a generated surface is one piece of smooth cloth; it cannot tell a pair of
trousers from one crumpled trouser leg. :class:`GarmentRegions` (``regions.safetensors`` in a label or image pipeline
folder, made from the training garments by ``training/panel_atlas.py``) keeps, per class, a voxel grid over the body
frame (5 cm voxels) holding the share of the class's training garments with cloth in each voxel. A surface *fits*
its class (:meth:`GarmentRegions.fit`) when

- ``outside``: at most :data:`FIT_OUTSIDE` of its area lies in voxels where fewer than :data:`RARE` of the class's
  garments have cloth (cloth astray: a sleeve flung out, a sheet across the legs of a top, a crumpled lump), and
- ``missed``: at most :data:`FIT_MISSED` of the class's core (the voxels where at least :data:`CORE` of its
  garments have cloth) holds none of the surface (a missing leg, a missing back).

Cloth is a thin shell, so neither grid is grown: grown by one voxel, both let a crumpled sample pass. Calibration on
the 43 design-space test garments' own geometry images against their family: ``outside`` at most 0.078 (95th
percentile 0.037) and ``missed`` 0.30 at the 95th percentile, so 95% of them fit; the label samples of the DiT
trained on posterior samples had ``outside`` 0.12-0.29 (10th to 90th percentile) and ``missed`` 0.32-0.53.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REGIONS = "regions.safetensors"
VOXEL = 0.05  # metres
RARE = 0.05  # a voxel where fewer than this share of the class's garments have cloth is outside the class
CORE = 0.7  # a voxel where at least this share have cloth is the class's core
FIT_OUTSIDE = 0.10
FIT_MISSED = 0.30


@dataclass(frozen=True)
class RegionFit:
    """How a surface fits the regions of class ``label`` (see the module docstring)."""

    label: str
    outside: float
    missed: float

    @property
    def fits(self) -> bool:
        """At most :data:`FIT_OUTSIDE` of the area outside the class and :data:`FIT_MISSED` of its core missed."""
        return self.outside <= FIT_OUTSIDE and self.missed <= FIT_MISSED

    def to_dict(self) -> dict:
        """The fit as a JSON-ready dict, with ``fits``."""
        return {"label": self.label, "outside": self.outside, "missed": self.missed, "fits": self.fits}


def surface_samples(verts_v3: np.ndarray, faces_f3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(F, 3)`` face centroids (metres) and ``(F,)`` their share of the surface's area."""
    tri = np.asarray(verts_v3, dtype=np.float64)[np.asarray(faces_f3)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = float(area.sum())
    if not total > 0:
        raise ValueError("the surface has no area")
    return tri.mean(axis=1), area / total


@dataclass(frozen=True)
class GarmentRegions:
    """Per class, the share of its garments with cloth in each voxel of one grid.

    Attributes:
        origin: ``(3,)`` metres, the corner of voxel ``(0, 0, 0)`` in the body frame.
        voxel: the voxel's edge in metres.
        classes: class name -> ``(X, Y, Z)`` float32 shares in ``[0, 1]``.
    """

    origin: tuple[float, float, float]
    voxel: float
    classes: dict[str, np.ndarray]

    @property
    def shape(self) -> tuple[int, int, int]:
        """The grid's voxel counts along x, y, z."""
        return next(iter(self.classes.values())).shape if self.classes else (0, 0, 0)

    def _cells(self, points_n3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Voxel indices ``(N, 3)`` of points and which of them fall inside the grid."""
        idx = np.floor((np.asarray(points_n3, dtype=np.float64) - np.asarray(self.origin)) / self.voxel)
        idx = idx.astype(np.int64)
        inside = np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=1)
        return idx, inside

    def occupancy(self, points_n3: np.ndarray) -> np.ndarray:
        """The ``(X, Y, Z)`` boolean grid of the voxels that hold at least one of ``(N, 3)`` points (metres)."""
        idx, inside = self._cells(points_n3)
        grid = np.zeros(self.shape, dtype=bool)
        i = idx[inside]
        grid[i[:, 0], i[:, 1], i[:, 2]] = True
        return grid

    def fit(self, label: str, verts_v3: np.ndarray, faces_f3: np.ndarray) -> RegionFit:
        """How a surface (``(V, 3)`` metres in the body frame, ``(F, 3)`` triangles) fits class ``label``.

        Raises:
            KeyError: a class the regions do not hold.
            ValueError: a surface of no area.
        """
        if label not in self.classes:
            raise KeyError(f"no regions for class {label!r}; known: {', '.join(sorted(self.classes))}")
        share = self.classes[label]
        points, weight = surface_samples(verts_v3, faces_f3)
        idx, inside = self._cells(points)
        allowed = share >= RARE
        ok = np.zeros(len(points), dtype=bool)
        i = idx[inside]
        ok[inside] = allowed[i[:, 0], i[:, 1], i[:, 2]]
        core = share >= CORE
        covered = self.occupancy(points)
        missed = float((core & ~covered).sum() / core.sum()) if core.any() else 0.0
        return RegionFit(label, float(weight[~ok].sum()), missed)

    def fit_of_class(self, label: str | None, verts_v3: np.ndarray, faces_f3: np.ndarray) -> RegionFit | None:
        """:meth:`fit`, or ``None`` where it cannot be checked: no class, a class the regions do not hold, no
        faces."""
        if label is None or label not in self.classes or len(faces_f3) == 0:
            return None
        return self.fit(label, verts_v3, faces_f3)

    def best_fit(self, verts_v3: np.ndarray, faces_f3: np.ndarray) -> RegionFit | None:
        """The fit of the class the surface fits best (least ``outside + missed``); ``None`` without classes."""
        fits = [self.fit(k, verts_v3, faces_f3) for k in self.classes]
        return min(fits, key=lambda f: f.outside + f.missed) if fits else None

    # -- files -----------------------------------------------------------------------------------------------------
    def save(self, folder: str | os.PathLike[str]) -> Path:
        """Write ``folder/regions.safetensors`` atomically (shares as uint8 percent); returns its path."""
        from safetensors.numpy import save_file

        from diffgi.atomic import atomic_path

        path = Path(folder) / REGIONS
        tensors = {k: np.round(v * 100).astype(np.uint8) for k, v in self.classes.items()}
        meta = {"origin": json.dumps([float(x) for x in self.origin]), "voxel": repr(float(self.voxel))}
        with atomic_path(path) as tmp:
            save_file(tensors, str(tmp), metadata=meta)
        return path

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> GarmentRegions | None:
        """The regions of a pipeline folder, or ``None`` when it has none.

        Raises:
            ValueError: a ``regions.safetensors`` that is not one (named).
        """
        from safetensors import SafetensorError, safe_open

        path = Path(folder) / REGIONS
        if not path.is_file():
            return None
        try:
            with safe_open(str(path), framework="numpy") as f:
                meta = f.metadata() or {}
                classes = {k: f.get_tensor(k).astype(np.float32) / 100.0 for k in f.keys()}
            origin = tuple(float(x) for x in json.loads(meta["origin"]))
            voxel = float(meta["voxel"])
        except (SafetensorError, KeyError, ValueError, TypeError, OSError) as exc:
            raise ValueError(f"{path}: not a garment-regions file ({exc}); rebuild it with training/panel_atlas.py") \
                from exc
        shapes = {v.shape for v in classes.values()}
        if len(origin) != 3 or not (voxel > 0 and math.isfinite(voxel)) or len(shapes) > 1 or \
                any(len(s) != 3 for s in shapes):
            raise ValueError(f"{path}: not a garment-regions file (origin, voxel or grid shapes are wrong); rebuild "
                             "it with training/panel_atlas.py")
        return cls(origin, voxel, classes)  # type: ignore[arg-type]

    @classmethod
    def build(cls, garments: Iterable[tuple[str, np.ndarray]], voxel: float = VOXEL,
              margin: int = 2) -> GarmentRegions:
        """The regions of garments given as ``(class, (N, 3) surface points in metres)``: a grid spanning all their
        points with ``margin`` voxels to spare, each class's share of garments with a point in each voxel.

        Raises:
            ValueError: no garments, or a voxel that is not positive.
        """
        if not voxel > 0:
            raise ValueError(f"voxel must be > 0 metres, got {voxel}")
        items = [(label, np.asarray(p, dtype=np.float64).reshape(-1, 3)) for label, p in garments]
        items = [(label, p) for label, p in items if len(p)]
        if not items:
            raise ValueError("no garments with surface points to build regions from")
        lo = np.min([p.min(axis=0) for _, p in items], axis=0) - margin * voxel
        hi = np.max([p.max(axis=0) for _, p in items], axis=0) + margin * voxel
        shape = tuple(int(n) for n in np.ceil((hi - lo) / voxel))
        empty = cls(tuple(float(x) for x in lo), float(voxel), {"_": np.zeros(shape, dtype=np.float32)})
        counts: dict[str, np.ndarray] = {}
        seen: dict[str, int] = {}
        for label, p in items:
            counts.setdefault(label, np.zeros(shape, dtype=np.float64))
            counts[label] += empty.occupancy(p)
            seen[label] = seen.get(label, 0) + 1
        classes = {k: (counts[k] / seen[k]).astype(np.float32) for k in sorted(counts)}
        return cls(empty.origin, empty.voxel, classes)
