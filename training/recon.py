"""Reconstruction scores of a VAE on geometry images: the paper's Table 1 and 2 columns.

A prediction's mesh is extracted the way its variant is trained (DMS of the
decoded TSDF, or the tessellation of the decoded occupancy); the reference is
always the DMS mesh of the ground-truth TSDF image, so both variants are
measured against the same surface. Scores are in the reference cube of each
garment (its geometry image's normalisation, which the metrics re-normalise
to the mesh's own bounding box).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from diffgi import metrics
from diffgi.models.vae_loss import extract_meshes

COLUMNS = ("CD (1e-3)", "EMD", "JSD (1e-3)", "NC")


def extractor_of(boundary: str) -> str:
    """The mesh extraction of a boundary representation."""
    return {"tsdf": "dms", "occupancy": "tessellate"}[boundary]


@dataclass(frozen=True)
class ScoreSettings:
    """How finely to score: surface samples (the paper uses 100K), EMD on or off, NC image size."""

    samples: int = 100_000
    with_emd: bool = True
    nc_size: int = 256


@torch.no_grad()
def reconstruct(vae, x_b4rr: torch.Tensor) -> torch.Tensor:
    """Decode the posterior mode of ``x`` ``(B, 4, R, R)`` (deterministic reconstruction)."""
    was = vae.training
    vae.eval()
    try:
        return vae.decode(vae.encode(x_b4rr).mode())
    finally:
        vae.train(was)


@torch.no_grad()
def score_batch(pred_b4rr: torch.Tensor, ref_b4rr: torch.Tensor, boundary: str = "tsdf",
                settings: ScoreSettings = ScoreSettings()) -> list[dict[str, float]]:
    """Per-garment scores of reconstructions against their TSDF references.

    Returns one row per garment with the :data:`COLUMNS` plus ``F1``, ``HD``
    and ``empty`` (1.0 when the reconstruction has no surface, its other
    scores then NaN).
    """
    preds = extract_meshes(pred_b4rr.float().cpu(), extractor_of(boundary))
    refs = extract_meshes(ref_b4rr.float().cpu(), "dms")
    rows = []
    for p, r in zip(preds, refs, strict=True):
        rv, rf = r.verts_v3.double().numpy(), r.faces_f3.numpy()
        if len(rf) == 0:
            raise ValueError("a reference geometry image has no inside pixel; the dataset is broken")
        if len(p.faces_f3) == 0:
            rows.append({**{c: math.nan for c in COLUMNS}, "F1": math.nan, "HD": math.nan, "empty": 1.0})
            continue
        pv, pf = p.verts_v3.double().numpy(), p.faces_f3.numpy()
        s = metrics.compare_meshes(pv, pf, rv, rf, n=settings.samples, with_emd=settings.with_emd)
        nc = metrics.normal_consistency(pv, pf, rv, rf, settings.nc_size)
        rows.append({"CD (1e-3)": s.cd * 1e3, "EMD": s.emd, "JSD (1e-3)": s.jsd * 1e3, "NC": nc, "F1": s.f1,
                     "HD": s.hd, "empty": 0.0})
    return rows


def mean_scores(rows: list[dict[str, float]]) -> dict[str, float]:
    """Column means over the garments with a surface, and the fraction ``empty``."""
    if not rows:
        raise ValueError("no scores to average")
    out = {}
    for key in rows[0]:
        vals = np.array([r[key] for r in rows], dtype=float)
        ok = vals[np.isfinite(vals)]
        out[key] = float(ok.mean()) if len(ok) else math.nan
    out["empty"] = float(np.mean([r["empty"] for r in rows]))
    return out


def markdown_table(rows: list[tuple[str, dict[str, float]]], columns: tuple[str, ...] = COLUMNS,
                   first: str = "Model") -> str:
    """A Markdown table, one row per ``(name, means)``."""
    lines = ["| " + " | ".join((first, *columns)) + " |", "|" + "---|" * (len(columns) + 1)]
    for name, means in rows:
        cells = [f"{means[c]:.3f}" if np.isfinite(means[c]) else "n/a" for c in columns]
        lines.append("| " + " | ".join((name, *cells)) + " |")
    return "\n".join(lines)
