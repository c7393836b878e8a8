"""Name the charts of a garment generated without a pattern after the panels of its class.

A garment from a label or an image (:mod:`diffgi.free_pipelines`) has charts but no pattern, so nothing says which
chart is the front or a sleeve. A :class:`PanelAtlas` (``panels.json`` in the pipeline folder, made from the training
garments by ``training/panel_atlas.py``) keeps, per class, where each of its panels sits on the body: the mean centre
of its surface (metres, the body frame) and its mean share of the garment's geometry-image pixels. A generated
garment's charts are matched to its class's panels by least total distance between centres
(:func:`scipy.optimize.linear_sum_assignment`), each name used once; a chart farther than ``max_distance`` from
every free panel keeps a plain ``chart_K`` name. For an image, whose class is not given, the class whose panels fit
best (:meth:`PanelAtlas.best_class`) names them.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ATLAS = "panels.json"


@dataclass(frozen=True)
class PanelPlace:
    """Where one panel of a class sits: ``name``; ``center`` ``(x, y, z)`` metres in the body frame; ``share``, its
    mean share of a garment's chart pixels; ``seen``, the share of the class's garments that have it."""

    name: str
    center: tuple[float, float, float]
    share: float
    seen: float


def _place(d: object, where: str) -> PanelPlace:
    if not isinstance(d, dict) or not isinstance(d.get("name"), str) or not d["name"]:
        raise ValueError(f"{where}: each panel needs a name")
    c = d.get("center")
    if not isinstance(c, list) or len(c) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in c):
        raise ValueError(f"{where}: panel {d['name']!r} needs a center of three numbers")
    nums = [d.get("share", 0.0), d.get("seen", 1.0)]
    if not all(isinstance(x, (int, float)) and 0.0 <= x <= 1.0 for x in nums):
        raise ValueError(f"{where}: panel {d['name']!r}: share and seen must be numbers in [0, 1]")
    return PanelPlace(d["name"], (float(c[0]), float(c[1]), float(c[2])), float(nums[0]), float(nums[1]))


@dataclass(frozen=True)
class PanelAtlas:
    """Per class, its panels' places (:class:`PanelPlace`)."""

    classes: dict[str, tuple[PanelPlace, ...]]

    def to_json(self) -> str:
        """The atlas as ``panels.json`` text."""
        return json.dumps({"classes": {k: [{"name": p.name, "center": [round(x, 4) for x in p.center],
                                            "share": round(p.share, 4), "seen": round(p.seen, 4)} for p in v]
                                       for k, v in self.classes.items()}}, indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str, source: str = ATLAS) -> PanelAtlas:
        """Parse ``panels.json``.

        Raises:
            ValueError: not JSON, or entries of the wrong form (named, with ``source``).
        """
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise ValueError(f"{source}: not valid JSON ({exc})") from exc
        classes = d.get("classes") if isinstance(d, dict) else None
        if not isinstance(classes, dict):
            raise ValueError(f"{source}: expected {{\"classes\": {{name: [panels]}}}}")
        out = {}
        for name, places in classes.items():
            if not isinstance(places, list):
                raise ValueError(f"{source}: class {name!r} needs a list of panels")
            out[name] = tuple(_place(p, f"{source}, class {name!r}") for p in places)
        return cls(out)

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> PanelAtlas | None:
        """The atlas of a pipeline folder, or ``None`` when it has none."""
        path = Path(folder) / ATLAS
        return cls.from_json(path.read_text(encoding="utf-8"), str(path)) if path.is_file() else None

    def names(self, label: str, centers_k3: np.ndarray, max_distance: float = 0.15) -> list[str]:
        """Names of ``K`` charts of class ``label`` from their ``(K, 3)`` centres (metres): :func:`name_charts`
        with this class's panels (plain names for a class the atlas does not know)."""
        return name_charts(centers_k3, self.classes.get(label, ()), max_distance)

    def best_class(self, centers_k3: np.ndarray, shares_k: np.ndarray) -> str | None:
        """The class whose panels fit ``K`` charts best: least mean distance between matched centres, where each
        chart's distance counts by its pixel share and an unmatched chart (or panel, by how often it is seen) counts
        as 0.3 m; ``None`` for an empty atlas or no charts."""
        from scipy.optimize import linear_sum_assignment

        if not self.classes or len(centers_k3) == 0:
            return None
        best, cost = None, math.inf
        miss = 0.3
        for name, places in self.classes.items():
            if not places:
                continue
            d = _distances(centers_k3, places)
            rows, cols = linear_sum_assignment(d)
            w = np.asarray(shares_k, dtype=np.float64)
            total = float((w[rows] * np.minimum(d[rows, cols], miss)).sum())
            total += miss * float(w.sum() - w[rows].sum())
            unmatched = set(range(len(places))) - set(cols.tolist())
            total += miss * sum(places[j].seen * places[j].share for j in unmatched)
            if total < cost:
                best, cost = name, total
        return best


def _distances(centers_k3: np.ndarray, places: tuple[PanelPlace, ...]) -> np.ndarray:
    """``(K, P)`` metres between chart centres and panel centres."""
    c = np.asarray(centers_k3, dtype=np.float64).reshape(-1, 3)
    p = np.asarray([q.center for q in places], dtype=np.float64).reshape(-1, 3)
    return np.linalg.norm(c[:, None, :] - p[None, :, :], axis=2)


def name_charts(centers_k3: np.ndarray, places: tuple[PanelPlace, ...], max_distance: float = 0.15) -> list[str]:
    """A name per chart: the panel it is matched to, or ``chart_K`` (``K`` its index) when it is matched to none
    within ``max_distance`` metres (see the module docstring)."""
    from scipy.optimize import linear_sum_assignment

    k = len(centers_k3)
    names = [f"chart_{i}" for i in range(k)]
    if k == 0 or not places:
        return names
    d = _distances(centers_k3, places)
    cost = np.where(d <= max_distance, d, 10.0 * (1.0 + max_distance) + d)  # pairs within reach come first
    for r, c in zip(*linear_sum_assignment(cost), strict=True):
        if d[r, c] <= max_distance:
            names[r] = places[c].name
    return names


def chart_centers(positions_3rr: np.ndarray, chart_rr: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``(K, 3)`` mean position (metres) of each of ``count`` charts' pixels and ``(K,)`` each chart's share of all
    chart pixels, from ``(3, R, R)`` positions and ``(R, R)`` chart ids (``-1``: background)."""
    ids = np.asarray(chart_rr).ravel()
    inside = ids >= 0
    n_k = np.bincount(ids[inside], minlength=count).astype(np.float64)
    p = np.asarray(positions_3rr, dtype=np.float64).reshape(3, -1)[:, inside]
    sums = np.stack([np.bincount(ids[inside], weights=p[a], minlength=count) for a in range(3)], axis=1)
    centers = sums / np.maximum(n_k, 1.0)[:, None]
    return centers, n_k / max(float(n_k.sum()), 1.0)
