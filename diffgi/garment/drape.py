"""Physics drape of a sewing pattern on a mannequin, with the Newton cloth engine (VBD on warp).

A thin adapter: each panel is triangulated with the same vertices along both
sides of every seam, placed by its 3D placement, sewn with zero-rest-length
springs while gravity is off, then gravity is ramped in and the cloth
settles on the body. While sewing the cloth is slowed by a strong drag, so
that seams closing across the body (a poncho's shoulders) pull their panels
into place instead of flinging them over the head, and it slides on the body
with little friction until the seams are closed (side seams wrap round the
flanks instead of sticking to them); then full friction holds what fits.
The output keeps, per vertex, the pattern coordinates (cm) and the panel, so
the drape can be rasterised in pattern space.

Needs the ``physics`` extra (``newton``, ``warp-lang``); runs on the CPU and
uses a GPU when warp finds one. Kernels are compiled on first use and cached
in ``$DIFFGI_WARP_CACHE`` (default ``~/.cache/diffgi/warp``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from diffgi.garment import curves
from diffgi.garment.layout import placed_positions
from diffgi.garment.pattern import Pattern
from diffgi.mesh import UVMesh
from diffgi.shapes import triangulate_outline


class DrapeError(ValueError):
    """The simulation blew up or the garment fell off the body; nothing was written."""


@dataclass(frozen=True)
class DrapeSettings:
    """Cloth, seam and schedule parameters (SI units; areas of the cloth mesh in cm^2)."""

    max_area_cm2: float = 8.0  # triangle size of the cloth mesh
    spacing_cm: float = 3.0  # vertex spacing along outlines and seams
    density: float = 0.2  # kg / m^2
    tri_ke: float = 5.0e3  # stretch stiffness
    tri_ka: float = 5.0e3
    tri_kd: float = 1.0e-4
    edge_ke: float = 1.0e-3  # bending
    seam_ke: float = 5.0e3  # N / m, zero-rest-length seam springs
    seam_kd: float = 1.0
    particle_radius: float = 0.004
    body_ke: float = 2.0e4
    body_kd: float = 1.0e-2
    body_mu: float = 0.6
    body_margin: float = 0.008  # m: the cloth keeps this far from the body (covers triangles between particles)
    fps: int = 60
    substeps: int = 4  # rounded up to even
    iterations: int = 8
    graph_capture: bool = True  # replay each frame as a captured graph (much faster on the CPU)
    sew_frames: int = 80  # gravity off, seams pull the panels together
    sew_keep: float = 0.5  # share of the cloth's velocity kept after each sew frame (1: no drag)
    sew_mu: float = 0.3  # body friction while the seams close: panels slide round the body, not stick to it
    sew_closed_m: float = 0.01  # the seams count as closed once 90% of the sewn pairs are this close (m)
    ramp_frames: int = 30  # gravity from 0 to 1 g
    settle_frames: int = 120  # at most, stops earlier once still
    still_speed: float = 0.02  # m/s: settled once 95% of the particles move slower
    max_speed: float = 30.0  # m/s: faster means blown up
    device: str | None = None


@dataclass
class DrapeResult:
    """A draped garment.

    Attributes:
        verts_v3: ``(V, 3)`` positions in metres.
        faces_f3: ``(F, 3)`` triangles.
        uv_v2: ``(V, 2)`` pattern coordinates in cm (of the vertex's own panel).
        panel_v: ``(V,)`` panel index.
        panel_names: panel names.
        seam_pairs: ``(S, 2)`` vertex pairs sewn together.
        stats: timings and diagnostics.
    """

    verts_v3: np.ndarray
    faces_f3: np.ndarray
    uv_v2: np.ndarray
    panel_v: np.ndarray
    panel_names: list[str]
    seam_pairs: np.ndarray
    stats: dict = field(default_factory=dict)

    @property
    def seam_gap(self) -> np.ndarray:
        """``(S,)`` distances (m) between sewn vertex pairs."""
        return np.linalg.norm(self.verts_v3[self.seam_pairs[:, 0]] - self.verts_v3[self.seam_pairs[:, 1]], axis=1)

    def to_uvmesh(self) -> UVMesh:
        """The drape as a mesh with pattern UVs (cm) and one group per panel."""
        return UVMesh(self.verts_v3, self.faces_f3, self.uv_v2, self.faces_f3.copy(),
                      self.panel_v[self.faces_f3[:, 0]], list(self.panel_names))


@dataclass
class ClothMesh:
    """Panels triangulated for simulation, with the seam vertex pairs."""

    uv_v2: np.ndarray
    xyz_v3: np.ndarray
    faces_f3: np.ndarray
    panel_v: np.ndarray
    seam_pairs: np.ndarray


def _seam_params(pattern: Pattern, spacing: float) -> list[tuple[int, int, np.ndarray, int, int, np.ndarray]]:
    """Per seam ``(panel_a, edge_a, t_a, panel_b, edge_b, t_b)``: matching arc-length parameters on both edges."""
    out = []
    for s in pattern.seams:
        ka, kb = pattern.panel_names.index(s.panel_a), pattern.panel_names.index(s.panel_b)
        la = pattern.panels[ka].edge_length(s.edge_a) * (s.range_a[1] - s.range_a[0])
        n = max(int(np.ceil(la / spacing)), 2)
        t = np.linspace(0.0, 1.0, n + 1)
        ta = s.range_a[0] + (s.range_a[1] - s.range_a[0]) * t
        tb = s.range_b[0] + (s.range_b[1] - s.range_b[0]) * (t[::-1] if s.reverse else t)
        out.append((ka, s.edge_a, ta, kb, s.edge_b, tb))
    return out


def _edge_params(pattern: Pattern, seams: list, spacing: float) -> dict[tuple[int, int], np.ndarray]:
    """Arc-length parameters of the vertices on every panel edge (start included, end excluded).

    Sewn edges carry the parameters of their seams, so both sides get the same samples.
    """
    params: dict[tuple[int, int], list[np.ndarray]] = {}
    for ka, ea, ta, kb, eb, tb in seams:
        params.setdefault((ka, ea), []).append(ta)
        params.setdefault((kb, eb), []).append(tb)
    out = {}
    for k, panel in enumerate(pattern.panels):
        for e in range(len(panel.edges)):
            if (k, e) in params:
                t = np.unique(np.round(np.concatenate(params[(k, e)]), 12))
            else:
                n = max(int(np.ceil(panel.edge_length(e) / spacing)), 1)
                t = np.linspace(0.0, 1.0, n + 1)
            out[(k, e)] = t[t < 1.0 - 1e-12]
    return out


def cloth_mesh(pattern: Pattern, settings: DrapeSettings = DrapeSettings()) -> ClothMesh:
    """Triangulate the panels with matching vertices along seams; place them in 3D (metres)."""
    seams = _seam_params(pattern, settings.spacing_cm)
    params = _edge_params(pattern, seams, settings.spacing_cm)
    uvs, xyzs, faces, owner = [], [], [], []
    index: dict[tuple[int, int, float], int] = {}  # (panel, edge, t) -> global vertex
    offset = 0
    for k, panel in enumerate(pattern.panels):
        outline, keys = [], []
        for e in range(len(panel.edges)):
            fine = panel.edge_points(e, 0.05)
            t = params[(k, e)]
            outline.append(curves.resample(fine, t))
            keys += [(k, e, float(x)) for x in t]
        outline = np.concatenate(outline)
        uv, f = triangulate_outline(outline, max_area=settings.max_area_cm2, keep_boundary=True)
        # the outline's points come first, in order, in triangle's output
        for i, key in enumerate(keys):
            index[key] = offset + i
        uvs.append(uv)
        xyzs.append(placed_positions(pattern, k, uv))
        faces.append(f + offset)
        owner.append(np.full(len(uv), k))
        offset += len(uv)
    pairs = [
        (_vertex_at(index, pattern, ka, ea, x), _vertex_at(index, pattern, kb, eb, y))
        for ka, ea, ta, kb, eb, tb in seams
        for x, y in zip(ta, tb, strict=True)
    ]
    return ClothMesh(np.concatenate(uvs), np.concatenate(xyzs), np.concatenate(faces), np.concatenate(owner),
                     np.unique(np.array(pairs, dtype=np.int64).reshape(-1, 2), axis=0))


def _vertex_at(index: dict, pattern: Pattern, k: int, e: int, t: float) -> int:
    """The outline vertex of panel ``k`` at parameter ``t`` of edge ``e`` (``t = 1`` is the next edge's start)."""
    if t >= 1.0 - 1e-12:
        e, t = (e + 1) % len(pattern.panels[k].edges), 0.0
    key = (k, e, float(np.round(t, 12)))
    if key in index:
        return index[key]
    # parameters were rounded when merged: take the nearest on that edge
    cands = [(abs(kt - t), v) for (kk, ke, kt), v in index.items() if kk == k and ke == e]
    return min(cands)[1]


def _kernel_cache() -> None:
    import warp as wp

    folder = Path(os.environ.get("DIFFGI_WARP_CACHE", Path.home() / ".cache" / "diffgi" / "warp"))
    folder.mkdir(parents=True, exist_ok=True)
    wp.config.kernel_cache_dir = str(folder)
    wp.config.quiet = True
    wp.init()


def _color_with_springs(builder, faces: np.ndarray, pairs: np.ndarray) -> None:
    """Graph colouring for VBD that also separates sewn particles (the builder's ignores springs)."""
    import warp as wp
    from newton._src.sim.graph_coloring import color_graph

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]], pairs])
    e = np.unique(np.sort(e, axis=1), axis=0).astype(np.int32)
    builder.particle_color_groups = color_graph(builder.particle_count, wp.array(e, dtype=int, device="cpu"))


def _seams_closed(state, pairs: np.ndarray, closed_m: float) -> bool:
    """Whether 90% of the sewn vertex pairs ``(S, 2)`` of ``state`` are within ``closed_m`` metres."""
    q = state.particle_q.numpy()
    return bool(np.percentile(np.linalg.norm(q[pairs[:, 0]] - q[pairs[:, 1]], axis=1), 90) < closed_m)


def drape(
    pattern: Pattern,
    body: UVMesh,
    settings: DrapeSettings = DrapeSettings(),
    progress: Callable[[float], bool | None] | None = None,
    start_v3: np.ndarray | None = None,
) -> DrapeResult:
    """Drape ``pattern`` on ``body`` (a watertight mesh in metres, standing on ``y = 0``).

    Args:
        pattern: the sewing pattern, placed around the body.
        body: the mannequin.
        settings: cloth and schedule parameters.
        progress: called with the fraction done each frame; returning ``False`` cancels.
        start_v3: ``(V, 3)`` start positions (metres) of the cloth mesh's vertices
            (:func:`cloth_mesh` order) instead of the pattern's placement, e.g. a
            learned drape (see :mod:`diffgi.garment.refine`).

    Returns:
        The :class:`DrapeResult`.

    Raises:
        DrapeError: the simulation blew up (NaN, runaway speed), the garment fell off, or it was cancelled.
    """
    import newton
    import warp as wp

    _kernel_cache()
    t_start = time.perf_counter()
    cm = cloth_mesh(pattern, settings)
    if start_v3 is not None:
        start_v3 = np.asarray(start_v3, dtype=np.float64)
        if start_v3.shape != cm.xyz_v3.shape or not np.isfinite(start_v3).all():
            raise ValueError(f"start positions must be finite and {cm.xyz_v3.shape} (the cloth mesh), "
                             f"got {start_v3.shape}")
        cm = ClothMesh(cm.uv_v2, start_v3, cm.faces_f3, cm.panel_v, cm.seam_pairs)
    device = settings.device or wp.get_preferred_device()
    builder = newton.ModelBuilder(up_axis=newton.Axis.Y, gravity=(0.0, -9.81, 0.0))
    builder.add_cloth_mesh(
        pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), scale=1.0, vel=wp.vec3(0.0, 0.0, 0.0),
        vertices=[wp.vec3(*p) for p in cm.xyz_v3], indices=cm.faces_f3.ravel().tolist(), density=settings.density,
        tri_ke=settings.tri_ke, tri_ka=settings.tri_ka, tri_kd=settings.tri_kd, edge_ke=settings.edge_ke,
        particle_radius=settings.particle_radius,
    )
    for i, j in cm.seam_pairs:
        builder.add_spring(int(i), int(j), settings.seam_ke, settings.seam_kd, control=0.0)
        builder.spring_rest_length[-1] = 0.0
    cfg = newton.ModelBuilder.ShapeConfig()
    cfg.ke, cfg.kd, cfg.mu = settings.body_ke, settings.body_kd, settings.body_mu
    cfg.margin = settings.body_margin
    builder.add_shape_mesh(
        -1, mesh=newton.Mesh(body.verts_v3.astype(np.float32), body.faces_f3.astype(np.int32).ravel()), cfg=cfg
    )
    _color_with_springs(builder, cm.faces_f3, cm.seam_pairs)
    model = builder.finalize(device=device)
    model.soft_contact_ke = settings.body_ke
    model.soft_contact_kd = settings.body_kd
    model.soft_contact_mu = settings.body_mu
    solver = newton.solvers.SolverVBD(model, iterations=settings.iterations)
    pipeline = newton.CollisionPipeline(model)
    contacts = pipeline.contacts()
    s0, s1 = model.state(), model.state()
    control = model.control()
    frames = settings.sew_frames + settings.ramp_frames + settings.settle_frames
    t_setup = time.perf_counter() - t_start
    settled_at = None
    # an even number of substeps leaves each frame's result in s0, so a frame can be captured as a graph
    substeps = settings.substeps + settings.substeps % 2
    dt = 1.0 / settings.fps / substeps

    def one_frame():
        a, b = s0, s1
        for _ in range(substeps):
            a.clear_forces()
            pipeline.collide(a, contacts)
            solver.step(a, b, control, contacts, dt)
            a, b = b, a

    graph = None
    # the contact friction is the geometric mean of the cloth's (a scalar, fixed in a captured graph) and the
    # body's (an array, read at every step)
    sew_body_mu = settings.sew_mu**2 / settings.body_mu if settings.body_mu > 0 else 0.0
    sliding = len(cm.seam_pairs) > 0 and settings.sew_frames > 0
    if sliding:
        model.shape_material_mu.fill_(sew_body_mu)
    for frame in range(frames):
        if sliding and (frame >= settings.sew_frames or _seams_closed(s0, cm.seam_pairs, settings.sew_closed_m)):
            model.shape_material_mu.fill_(settings.body_mu)  # closed: full friction holds what fits the body
            sliding = False
        ramp = min(max((frame - settings.sew_frames) / max(settings.ramp_frames, 1), 0.0), 1.0)
        model.set_gravity((0.0, -9.81 * ramp, 0.0))  # in place: a captured graph sees it
        if graph is None and settings.graph_capture and frame > 0:
            with wp.ScopedCapture(device=device) as capture:
                one_frame()
            graph = capture.graph
        if graph is not None:
            wp.capture_launch(graph)
        else:
            one_frame()
        qd = s0.particle_qd.numpy()
        if frame < settings.sew_frames and settings.sew_keep < 1.0:  # drag while sewing
            qd *= settings.sew_keep
            s0.particle_qd.assign(qd)
        norms = np.linalg.norm(qd, axis=1)
        speed = float(norms.max()) if len(qd) else 0.0
        typical = float(np.percentile(norms, 95)) if len(qd) else 0.0
        if not np.isfinite(speed) or speed > settings.max_speed:
            raise DrapeError(f"pattern '{pattern.name}': the simulation blew up at frame {frame} "
                             f"(max speed {speed:.3g} m/s)")
        if progress is not None and progress((frame + 1) / frames) is False:
            raise DrapeError(f"pattern '{pattern.name}': drape cancelled")
        if ramp >= 1.0 and frame > settings.sew_frames + settings.ramp_frames + 10 and typical < settings.still_speed:
            settled_at = frame
            break
    verts = s0.particle_q.numpy().astype(np.float64)
    if not np.isfinite(verts).all():
        raise DrapeError(f"pattern '{pattern.name}': the simulation produced NaN positions")
    if verts[:, 1].max() < 0.5 * body.verts_v3[:, 1].max() or verts[:, 1].min() < 0.0:
        raise DrapeError(f"pattern '{pattern.name}': the garment fell off the body")
    verts, pushed, deepest = resolve_body_contact(verts, body, settings.particle_radius)
    result = DrapeResult(verts, cm.faces_f3, cm.uv_v2, cm.panel_v, pattern.panel_names, cm.seam_pairs)
    result.stats = {
        "particles": len(verts), "triangles": len(cm.faces_f3), "seam_pairs": len(cm.seam_pairs),
        "frames": (settled_at + 1) if settled_at is not None else frames, "settled": settled_at is not None,
        "setup_s": t_setup, "total_s": time.perf_counter() - t_start, "device": str(device),
        "pushed_out": pushed, "deepest_before_m": deepest, "final_speed_p95": typical,
    }
    return result


def _body_query(points_n3: np.ndarray, body: UVMesh) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (negative inside) and closest body point of each point (warp mesh queries)."""
    import warp as wp

    _kernel_cache()
    mesh = wp.Mesh(points=wp.array(body.verts_v3.astype(np.float32), dtype=wp.vec3),
                   indices=wp.array(body.faces_f3.astype(np.int32).ravel(), dtype=int))
    pts = wp.array(points_n3.astype(np.float32), dtype=wp.vec3)
    dist = wp.zeros(len(points_n3), dtype=float)
    closest = wp.zeros(len(points_n3), dtype=wp.vec3)
    wp.launch(_sdf_kernel(), dim=len(points_n3), inputs=[mesh.id, pts, dist, closest])
    return dist.numpy().astype(np.float64), closest.numpy().astype(np.float64)


def signed_distance_to_body(points_n3: np.ndarray, body: UVMesh) -> np.ndarray:
    """Signed distance (m) of points to a watertight body, negative inside."""
    return _body_query(points_n3, body)[0]


def resolve_body_contact(verts_v3: np.ndarray, body: UVMesh, offset: float) -> tuple[np.ndarray, int, float]:
    """Move cloth vertices left inside the body to its surface plus ``offset``.

    Returns the vertices, how many moved, and the deepest penetration before (m, >= 0).

    Seams pulling across a joint can leave a few vertices inside after the
    solver stops; this is the usual final contact resolution of cloth tools.
    """
    sd, closest = _body_query(verts_v3, body)
    inside = sd < 0
    out = verts_v3.copy()
    if inside.any():
        d = closest[inside] - verts_v3[inside]
        n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        out[inside] = closest[inside] + n * offset
    return out, int(inside.sum()), float(max(-sd.min(), 0.0))


_SDF_KERNEL = None


def _sdf_kernel():
    """The signed-distance kernel, built on first use (warp compiles it then)."""
    global _SDF_KERNEL
    if _SDF_KERNEL is None:
        import warp as wp

        @wp.kernel
        def sdf(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), out: wp.array(dtype=float),
                closest: wp.array(dtype=wp.vec3)):
            tid = wp.tid()
            p = pts[tid]
            q = wp.mesh_query_point_sign_winding_number(mesh, p, 10.0)
            if q.result:
                c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
                out[tid] = q.sign * wp.length(p - c)
                closest[tid] = c
            else:
                out[tid] = 10.0
                closest[tid] = p

        _SDF_KERNEL = sdf
    return _SDF_KERNEL
