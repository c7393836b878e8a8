"""Is a drape plausible? The report a designer's eye gives, in numbers: is the cloth stretched or crushed, folded
flat on itself, through the body, or torn open at a seam.

Measured against the pattern, per panel and for the whole garment:

- area ratio: each panel's 3D area over its flat area (cloth barely stretches: 0.9-1.1 is plausible; a panel
  crushed into a tangle or pulled apart leaves that range);
- edge stretch: every mesh edge's 3D length over its length in the pattern, its 50th/95th/99th percentiles
  (p95 <= 1.15);
- sharp folds: the share of interior edges whose two triangles meet at more than :data:`SHARP_DEG` degrees between
  their normals (cloth folded back on itself, <= 3%);
- inside the body: the share of vertices inside the mannequin (<= 1%);
- layered: the share of vertices, away from their panel's edges (more than :data:`EDGE_BAND_CM`), that lie within
  :data:`LAYER_MM` of another panel (<= 10%): two panels draped through or onto each other (both legs of trousers
  on one leg, a sleeve inside the bodice); pockets and collars lie on other panels, hence the allowance;
- seam gap: the distances between sewn points (mm), when the drape knows them.

:func:`plausibility` works on any drape with pattern UVs (a physics drape, a learned one, an imported mesh); the
data generator rejects samples with it, the CLI and the app show it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from diffgi.mesh import UVMesh

SHARP_DEG = 90.0
LAYER_MM = 6.0
EDGE_BAND_CM = 3.0
LIMITS = {"area_low": 0.9, "area_high": 1.1, "stretch_p95": 1.15, "sharp_folds": 0.03, "inside_body": 0.01,
          "layered": 0.10}


class CheckStopped(Exception):
    """A plausibility check stopped between its parts because its ``cancel`` said so."""


@dataclass(frozen=True)
class Plausibility:
    """A drape's plausibility report (see the module docstring).

    Attributes:
        area_ratio: per panel name, 3D area / flat area.
        stretch: ``{"p50", "p95", "p99"}`` percentiles of edge length, 3D / pattern.
        sharp_folds: share of interior edges folded by more than :data:`SHARP_DEG`.
        layered: share of vertices lying on another panel away from the seams (see the module docstring).
        inside_body: share of vertices inside the body (``nan`` when no body was given).
        seam_gap_mm: ``{"mean", "max"}`` of the distances between sewn points (empty when not known).
        problems: one line per limit a drape breaks (empty: plausible).
    """

    area_ratio: dict[str, float]
    stretch: dict[str, float]
    sharp_folds: float
    layered: float
    inside_body: float
    seam_gap_mm: dict[str, float] = field(default_factory=dict)
    problems: tuple[str, ...] = ()

    @property
    def plausible(self) -> bool:
        """Whether every limit holds."""
        return not self.problems

    def lines(self) -> list[str]:
        """The report as short lines for a terminal or a status panel."""
        worst = min(self.area_ratio.items(), key=lambda kv: -abs(np.log(max(kv[1], 1e-9))))
        out = [f"{'plausible' if self.plausible else 'IMPLAUSIBLE'} drape",
               f"panel area 3D/flat: {min(self.area_ratio.values()):.2f}-{max(self.area_ratio.values()):.2f} "
               f"(furthest from 1: {worst[0]} {worst[1]:.2f})",
               f"edge stretch p50/p95/p99: {self.stretch['p50']:.3f} / {self.stretch['p95']:.3f} / "
               f"{self.stretch['p99']:.3f}",
               f"sharp folds: {100 * self.sharp_folds:.1f}% of edges",
               f"layered on another panel: {100 * self.layered:.1f}% of vertices"]
        if np.isfinite(self.inside_body):
            out.append(f"inside the body: {100 * self.inside_body:.2f}% of vertices")
        if self.seam_gap_mm:
            out.append(f"seam gap: mean {self.seam_gap_mm['mean']:.1f} mm, max {self.seam_gap_mm['max']:.1f} mm")
        return out + [f"problem: {p}" for p in self.problems]

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"plausible": self.plausible, "area_ratio": self.area_ratio, "stretch": self.stretch,
                "sharp_folds": self.sharp_folds, "layered": self.layered,
                "inside_body": None if not np.isfinite(self.inside_body) else self.inside_body,
                "seam_gap_mm": self.seam_gap_mm, "problems": list(self.problems)}


def _areas(tri_f33: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(tri_f33[:, 1] - tri_f33[:, 0], tri_f33[:, 2] - tri_f33[:, 0]), axis=1)


def fold_share(verts_v3: np.ndarray, faces_f3: np.ndarray) -> float:
    """Share of interior edges (two faces) whose face normals differ by more than :data:`SHARP_DEG`."""
    tri = verts_v3[faces_f3]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-18)
    e = np.sort(np.concatenate([faces_f3[:, [0, 1]], faces_f3[:, [1, 2]], faces_f3[:, [2, 0]]]), axis=1)
    face = np.tile(np.arange(len(faces_f3)), 3)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, face = e[order], face[order]
    same = (e[1:] == e[:-1]).all(axis=1)
    a, b = face[:-1][same], face[1:][same]
    if not len(a):
        return 0.0
    cos = np.einsum("ij,ij->i", n[a], n[b])
    return float(np.mean(cos < np.cos(np.radians(SHARP_DEG))))


def _layered_share(mesh: UVMesh) -> float:
    """Share of vertices more than :data:`EDGE_BAND_CM` from their panel's boundary that have a vertex of another
    panel within :data:`LAYER_MM`."""
    from scipy.spatial import cKDTree

    v, f, g = mesh.verts_v3, mesh.faces_f3, mesh.face_groups_f
    owner = np.full(len(v), -1, dtype=np.int64)
    owner[f.ravel()] = np.repeat(g, 3)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1).astype(np.int64)
    groups = int(g.max()) + 1 if len(g) else 1
    key = (edges[:, 0] * len(v) + edges[:, 1]) * groups + np.tile(g, 3)  # an edge within one panel, as one number
    uniq, count = np.unique(key, return_counts=True)
    once = uniq[count == 1] // groups  # the panel's boundary edges
    boundary = np.unique(np.concatenate([once // len(v), once % len(v)]))
    used = np.unique(f)
    if len(boundary) == 0 or len(np.unique(g)) < 2:
        return 0.0
    near_edge = cKDTree(v[boundary]).query(v[used], distance_upper_bound=EDGE_BAND_CM / 100)[0] < np.inf
    inner = used[~near_edge]
    if not len(inner):
        return 0.0
    # the pairs of vertices within LAYER_MM of each other that belong to different panels (one tree query)
    pairs = cKDTree(v[used]).query_pairs(r=LAYER_MM / 1000, output_type="ndarray")
    other = np.zeros(len(v), dtype=bool)
    if len(pairs):
        a, b = used[pairs[:, 0]], used[pairs[:, 1]]
        apart = owner[a] != owner[b]
        other[a[apart]] = other[b[apart]] = True
    return float(other[inner].mean()) * len(inner) / len(used)


def plausibility(mesh: UVMesh, body: UVMesh | None = None, seam_gap_m: np.ndarray | None = None,
                 uv_per_cm: float = 1.0, collider=None, cancel: Callable[[], bool] | None = None) -> Plausibility:
    """The plausibility report of a drape.

    Args:
        mesh: the drape (metres) with pattern UVs (``uv_per_cm`` UV units per cm; 1 for the project's drapes) and
            one group per panel.
        body: the mannequin (a closed, outward-wound mesh), for the share of vertices inside it.
        seam_gap_m: distances between sewn points (metres), if known.
        uv_per_cm: UV units per centimetre.
        collider: a :class:`~diffgi.garment.collision.BodyCollider` of the body, instead of ``body`` (built once,
            it makes the report of a live drape cost milliseconds).
        cancel: asked between the parts of the check (each a few tens of milliseconds for a 46k-vertex drape);
            ``True`` stops it (the app's drape process stops a check when a newer edit waits).

    Raises:
        ValueError: a mesh without UVs or faces.
        CheckStopped: ``cancel`` said so.
    """

    def go_on() -> None:
        if cancel is not None and cancel():
            raise CheckStopped("the plausibility check was stopped")

    if not mesh.has_uvs or len(mesh.faces_f3) == 0:
        raise ValueError("the drape has no pattern UVs (or no faces); its plausibility is measured against the "
                         "pattern")
    tri3 = mesh.verts_v3[mesh.faces_f3] * 100.0  # cm
    tri2 = mesh.uvs_t2[mesh.face_uvs_f3] / uv_per_cm
    a3, a2 = _areas(tri3), _areas(np.concatenate([tri2, np.zeros(tri2.shape[:2] + (1,))], axis=2))
    ratio = {}
    for g, name in enumerate(mesh.group_names):
        sel = mesh.face_groups_f == g
        if sel.any() and a2[sel].sum() > 0:
            ratio[name] = float(a3[sel].sum() / a2[sel].sum())
    l3 = np.linalg.norm(tri3 - np.roll(tri3, -1, axis=1), axis=2).ravel()
    l2 = np.linalg.norm(tri2 - np.roll(tri2, -1, axis=1), axis=2).ravel()
    keep = l2 > 1e-6
    s = l3[keep] / l2[keep]
    stretch = {f"p{q}": float(np.percentile(s, q)) for q in (50, 95, 99)}
    go_on()
    folds = fold_share(mesh.verts_v3, mesh.faces_f3)
    go_on()
    layered = _layered_share(mesh)
    go_on()
    inside = float("nan")
    if collider is None and body is not None:
        from diffgi.garment.collision import BodyCollider

        collider = BodyCollider(body, samples=200_000, seed=1)
    if collider is not None:
        inside = float(collider.inside(mesh.verts_v3).mean())
        go_on()
    gap = {}
    if seam_gap_m is not None and len(seam_gap_m):
        gap = {"mean": float(np.mean(seam_gap_m) * 1000), "max": float(np.max(seam_gap_m) * 1000)}
    problems = [f"panel {n!r} is {r:.2f}x its flat area ({'crushed or folded' if r < 1 else 'stretched'})"
                for n, r in ratio.items() if not LIMITS["area_low"] <= r <= LIMITS["area_high"]]
    if stretch["p95"] > LIMITS["stretch_p95"]:
        problems.append(f"edges stretched: p95 {stretch['p95']:.2f}x their pattern length "
                        f"(at most {LIMITS['stretch_p95']:.2f})")
    if folds > LIMITS["sharp_folds"]:
        problems.append(f"{100 * folds:.1f}% of edges sharply folded (at most {100 * LIMITS['sharp_folds']:.0f}%)")
    if layered > LIMITS["layered"]:
        problems.append(f"{100 * layered:.1f}% of the cloth lies on another panel away from the seams (panels draped "
                        f"through or onto each other; at most {100 * LIMITS['layered']:.0f}%)")
    if np.isfinite(inside) and inside > LIMITS["inside_body"]:
        problems.append(f"{100 * inside:.1f}% of vertices inside the body (at most "
                        f"{100 * LIMITS['inside_body']:.0f}%)")
    return Plausibility(ratio, stretch, folds, layered, inside, gap, tuple(problems))
