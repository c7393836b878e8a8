"""Shared test helpers: exact point-to-mesh distances and GarmentCode fixture meshes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from diffgi.mesh import UVMesh
from diffgi.shapes import merge_panels, triangulate_outline

FIXTURES = Path(__file__).resolve().parents[2] / "shared" / "fixtures"


def point_triangle_distance(p_n3: np.ndarray, tri_nk33: np.ndarray) -> np.ndarray:
    """Exact distance from each point to each of its ``k`` candidate triangles; ``(N, k)``."""
    p = p_n3[:, None, :]
    a, b, c = tri_nk33[:, :, 0], tri_nk33[:, :, 1], tri_nk33[:, :, 2]
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    n = n / np.maximum(nn, 1e-300)
    d_plane = ((p - a) * n).sum(-1)
    q = p - d_plane[..., None] * n
    # barycentric sign test of the projection
    inside = np.ones(d_plane.shape, dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, q - u) * n).sum(-1) >= 0
    best = np.where(inside, np.abs(d_plane), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        t = np.clip(((p - u) * e).sum(-1) / np.maximum((e * e).sum(-1), 1e-300), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (u + t[..., None] * e), axis=-1))
    return best


def distance_to_mesh(points_n3: np.ndarray, mesh: UVMesh, k: int = 24) -> np.ndarray:
    """Distance from each point to the mesh surface (exact among the ``k`` nearest faces)."""
    tri = mesh.triangles_f33
    tree = cKDTree(tri.mean(axis=1))
    _, idx = tree.query(points_n3, k=min(k, len(tri)))
    idx = idx.reshape(len(points_n3), -1)
    return point_triangle_distance(points_n3, tri[idx]).min(axis=1)


def sample_surface(mesh: UVMesh, n: int, seed: int = 0) -> np.ndarray:
    """``(n, 3)`` area-uniform random points on the surface."""
    rng = np.random.default_rng(seed)
    area = mesh.face_areas_f
    f = rng.choice(len(area), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkc->nc", w, mesh.triangles_f33[f])


def _bezier(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    n = len(p) - 1
    from math import comb

    return sum(comb(n, k) * ((1 - t) ** (n - k) * t**k)[:, None] * p[k] for k in range(n + 1))


def garmentcode_mesh(path: Path, max_area: float = 4.0, samples: int = 12) -> UVMesh:
    """A flat-placed mesh of a GarmentCode specification: one group per panel.

    Panels keep their 2D pattern coordinates (cm) as UVs and are placed in 3D
    by their rotation (XYZ Euler, degrees) and translation, scaled to metres.
    Curved edges (quadratic, cubic) are sampled; relative control points are
    ``start + x * edge + y * perp(edge)``.
    """
    from scipy.spatial.transform import Rotation

    spec = json.loads(Path(path).read_text())
    units = float(spec.get("properties", {}).get("units_in_meter", 100))
    panels = []
    for name in spec["pattern"]["panel_order"]:
        panel = spec["pattern"]["panels"][name]
        verts = np.asarray(panel["vertices"], dtype=np.float64)
        outline = []
        for edge in panel["edges"]:
            a, b = verts[edge["endpoints"][0]], verts[edge["endpoints"][1]]
            curv = edge.get("curvature")
            if curv is None:
                outline.append(a[None])
                continue
            e = b - a
            perp = np.array([-e[1], e[0]])
            ctrl = [a + x * e + y * perp for x, y in curv["params"]]
            t = np.linspace(0, 1, samples, endpoint=False)
            outline.append(_bezier(np.array([a, *ctrl, b]), t))
        outline = np.concatenate(outline)
        area2 = np.sum(outline[:, 0] * np.roll(outline[:, 1], -1) - np.roll(outline[:, 0], -1) * outline[:, 1])
        if area2 < 0:
            outline = outline[::-1]
        uv, faces = triangulate_outline(outline, max_area=max_area)
        rot = Rotation.from_euler("xyz", panel["rotation"], degrees=True)
        xyz = (rot.apply(np.c_[uv, np.zeros(len(uv))]) + np.asarray(panel["translation"])) / units
        panels.append((name, uv, xyz, faces))
    return merge_panels(panels)
