"""Learned drapes against physics drapes, matched at the same pattern point.

Both meshes carry pattern-centimetre UVs per panel (one group per panel, the
group named as the panel), so a point of the pattern has a position on each
drape. :func:`vertex_error` measures, for every vertex of the learned drape,
how far it lies from the physics drape's position of the same pattern point:
a correspondence error, stricter than Chamfer (a garment slid along itself
scores badly here and well in CD). :func:`seam_gap_after` checks the sewn
edges of a (welded) mesh, :func:`score_drape` gathers one garment's row and
:func:`evaluate_drape` the means over a dataset split
(``python -m training.evaluate --task drape``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from diffgi import metrics
from diffgi.mesh import UVMesh
from training.uv_locate import locate

COLUMNS = ("vertex error (cm)", "p95 vertex error (cm)", "panel shift (cm)", "within panels (cm)", "CD (1e-3)", "HD",
           "BCD", "seam gap before (mm)", "seam gap after (mm)", "plausible", "latency (ms)")
TARGETS = {"vertex error (cm)": 1.5, "seam gap after (mm)": 0.0}  # at most


def by_family(rows: list[dict[str, float]], families: list[str]) -> list[tuple[str, dict[str, float]]]:
    """The column means of each family's rows (``rows[i]`` is of ``families[i]``), families in sorted order."""
    from training.recon import mean_scores

    return [(f, {**mean_scores([r for r, g in zip(rows, families, strict=True) if g == f]),
                 "garments": float(families.count(f))}) for f in sorted(set(families))]


def _corners(mesh: UVMesh, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct (vertex, UV) corners of a mesh: vertex ids, UV ids and group ids."""
    if not mesh.has_uvs:
        raise ValueError(f"{name}: the mesh has no UVs; pattern-cm UVs per panel are needed to match points")
    pairs = np.stack([mesh.faces_f3.ravel(), mesh.face_uvs_f3.ravel(), np.repeat(mesh.face_groups_f, 3)], 1)
    v, t, g = np.unique(pairs, axis=0).T
    return v, t, g


def corner_offsets(learned: UVMesh, physics: UVMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per face corner of ``learned`` (one per distinct vertex and panel), its 3D offset from the physics
    drape at the same pattern point.

    Each corner gives a pattern point: its UV (pattern cm) on its panel (its group's name). The
    physics triangle of the same panel containing that UV (barycentric lookup; a point outside every
    triangle, on the outline, takes the nearest triangle's closest point) gives the physics position
    by barycentric interpolation.

    Returns:
        ``(offset_c3 metres, vertex_c, group_c)``: learned minus physics position, the learned vertex
        and the learned group of each corner.

    Raises:
        ValueError: a mesh without UVs, or a learned panel the physics drape lacks.
    """
    v, t, g = _corners(learned, "learned drape")
    if not physics.has_uvs:
        raise ValueError("physics drape: the mesh has no UVs; pattern-cm UVs per panel are needed to match points")
    offset = np.zeros((len(v), 3))
    for gi in np.unique(g):
        name = learned.group_names[gi]
        if name not in physics.group_names:
            raise ValueError(f"panel {name!r} of the learned drape is not a group of the physics drape "
                             f"(groups: {', '.join(physics.group_names)})")
        faces = np.flatnonzero(physics.face_groups_f == physics.group_names.index(name))
        if len(faces) == 0:
            raise ValueError(f"panel {name!r} has no faces in the physics drape")
        sel = g == gi
        f, w, _ = locate(learned.uvs_t2[t[sel]], physics.uvs_t2[physics.face_uvs_f3[faces]])
        pos = np.einsum("pk,pkc->pc", w, physics.verts_v3[physics.faces_f3[faces[f]]])
        offset[sel] = learned.verts_v3[v[sel]] - pos
    return offset, v, g


def vertex_error(learned: UVMesh, physics: UVMesh) -> np.ndarray:
    """Per learned vertex, the 3D distance (metres) to the physics drape at the same pattern point
    (:func:`corner_offsets`). A vertex shared by several panels (a welded seam) has one UV per panel;
    the distances of its occurrences are averaged.

    Args:
        learned: the learned drape (metres, pattern-cm UVs, one group per panel).
        physics: the reference drape, same conventions and panel names.

    Returns:
        ``(V,)`` float64 metres, one per vertex of ``learned`` (``NaN`` for a vertex in no face).

    Raises:
        ValueError: a mesh without UVs, or a learned panel the physics drape lacks.
    """
    offset, v, _ = corner_offsets(learned, physics)
    total, count = np.zeros(len(learned.verts_v3)), np.zeros(len(learned.verts_v3))
    np.add.at(total, v, np.linalg.norm(offset, axis=1))
    np.add.at(count, v, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def panel_shift(learned: UVMesh, physics: UVMesh) -> tuple[float, float]:
    """How much of the vertex error a rigid shift of each panel would remove: ``(shift, rest)`` in metres,
    the mean length of each corner's panel-mean offset and of what is left after subtracting it.

    A panel put on the wrong arm or at the wrong height shows in ``shift``; a rough or wrongly
    shaped surface in ``rest``.
    """
    offset, _, g = corner_offsets(learned, physics)
    mean = np.zeros_like(offset)
    for gi in np.unique(g):
        mean[g == gi] = offset[g == gi].mean(axis=0)
    return float(np.linalg.norm(mean, axis=1).mean()), float(np.linalg.norm(offset - mean, axis=1).mean())


def _project(p_n2: np.ndarray, line_m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points to a polyline and the arc-length fraction of their closest points; ``(N,)`` each."""
    a, seg = line_m2[:-1], np.diff(line_m2, axis=0)
    length = np.linalg.norm(seg, axis=1)
    s0 = np.concatenate([[0.0], np.cumsum(length)])
    p = p_n2[:, None, :]  # (n, 1, 2)
    lam = np.clip(((p - a) * seg).sum(-1) / np.maximum((seg * seg).sum(-1), 1e-300), 0, 1)  # (n, m)
    d = np.linalg.norm(p - (a + lam[..., None] * seg), axis=-1)
    j = d.argmin(axis=1)
    rows = np.arange(len(p_n2))
    return d[rows, j], (s0[j] + lam[rows, j] * length[j]) / max(s0[-1], 1e-12)


def _outline(mesh: UVMesh, group: int) -> tuple[np.ndarray, np.ndarray]:
    """UV ids and vertex ids of a panel's outline: the boundary of the panel's UV triangulation."""
    sel = mesh.face_groups_f == group
    fu, fv = mesh.face_uvs_f3[sel], mesh.faces_f3[sel]
    e = np.sort(np.concatenate([fu[:, [0, 1]], fu[:, [1, 2]], fu[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    nodes = np.unique(uniq[counts == 1])
    vert_of_uv = np.zeros(len(mesh.uvs_t2), np.int64)
    vert_of_uv[fu.ravel()] = fv.ravel()
    return nodes, vert_of_uv[nodes]


class _Panels:
    """Per panel of a mesh, its outline vertices and their distance and arc fraction on each drawn edge."""

    def __init__(self, mesh: UVMesh, pattern) -> None:
        self.mesh, self.pattern, self._cache = mesh, pattern, {}

    def outline(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vertex ids ``(n,)``, distances ``(n, E)`` (cm) and arc fractions ``(n, E)`` of a panel's outline."""
        if name not in self._cache:
            if name not in self.mesh.group_names:
                raise ValueError(f"a seam sews panel {name!r}, which is not a group of the mesh "
                                 f"(groups: {', '.join(self.mesh.group_names)})")
            nodes, verts = _outline(self.mesh, self.mesh.group_names.index(name))
            panel = self.pattern.panel(name)
            proj = [_project(self.mesh.uvs_t2[nodes], panel.edge_points(k, 0.1)) for k in range(len(panel.edges))]
            self._cache[name] = (verts, np.stack([d for d, _ in proj], 1), np.stack([f for _, f in proj], 1))
        return self._cache[name]

    def side(self, name: str, edge: int, rng: tuple[float, float], tol_cm: float) -> tuple[np.ndarray, np.ndarray]:
        """Vertex ids and parameters ``t`` (0..1 along the stretch) of the outline vertices on a sewn stretch.

        An outline vertex belongs to the drawn edge it is nearest to (both at a shared corner) and
        to the stretch if within ``tol_cm`` of it.
        """
        verts, dist, frac = self.outline(name)
        d, f = dist[:, edge], frac[:, edge]
        lo, hi = min(rng), max(rng)
        keep = (d <= tol_cm) & (d <= dist.min(axis=1) + 1e-9) & (f >= lo - 1e-9) & (f <= hi + 1e-9)
        t = (f[keep] - rng[0]) / (rng[1] - rng[0]) if rng[1] != rng[0] else np.zeros(int(keep.sum()))
        return verts[keep], t


def seam_gap_after(mesh: UVMesh, pattern, tol_cm: float = 0.05, corner_cm: float = 0.0) -> np.ndarray:
    """Per seam, the largest 3D distance (metres) between its two sides in a mesh with pattern-cm UVs.

    Each side is the outline of its panel (boundary edges of the panel's UV triangulation, so a
    welded seam still has two sides) within ``tol_cm`` of the sewn stretch of the drawn edge and
    nearer to that edge than to the panel's other edges (not the next edge's first vertices); each
    outline vertex gets the parameter ``t`` of its projection onto the stretch (side B reversed
    when the seam says so). A side vertex that is also an outline vertex of the partner panel
    (at another pattern point, for a panel sewn to itself) is welded and measures ``0``; any
    other measures its 3D distance to the other side's chain interpolated at its ``t``. So a
    welded seam is exactly ``0`` (corners merged across several seams included) and an open one
    measures how far apart its sides are. A side vertex the welded surface closes round (no 3D edge
    through it borders a single face) measures ``0`` as well: the tip of a dart whose last pixel the
    extraction rounds off is one vertex on one leg only, but the cloth is sewn shut there.

    At a corner the extracted outline is rounded by a fraction of a pixel, so an outline vertex
    within ``corner_cm`` of a stretch's end can be nearer to this edge while it belongs to the
    neighbouring seam; such a vertex is left out when it is welded to a third panel (it is then
    that seam's, and measured there).

    Returns:
        ``(S,)`` float64 metres in the pattern's seam order, ``NaN`` for a seam with an empty side.

    Raises:
        ValueError: a mesh without UVs or a seam whose panel is not a group of the mesh.
    """
    _corners(mesh, "mesh")
    panels = _Panels(mesh, pattern)
    open_v = open_vertices(mesh)
    out = np.full(len(pattern.seams), np.nan)
    for s_i, s in enumerate(pattern.seams):
        sides = []
        for k, (name, edge, rng) in enumerate(((s.panel_a, s.edge_a, s.range_a), (s.panel_b, s.edge_b, s.range_b))):
            vid, t = panels.side(name, edge, rng, tol_cm)
            if corner_cm > 0 and len(vid):
                vid, t = _drop_corner_neighbours(mesh, pattern, vid, t, name, edge, rng, corner_cm,
                                                 {s.panel_a, s.panel_b})
            sides.append((vid, 1 - t if k == 1 and s.reverse else t, name))
        if min(len(sides[0][0]), len(sides[1][0])) == 0:
            continue
        worst = 0.0
        for (va, ta, na), (vb, tb, nb) in (sides, sides[::-1]):
            uses = np.bincount(panels.outline(nb)[0], minlength=len(mesh.verts_v3))  # partner outline UVs per vertex
            welded = (uses[va] - (na == nb) >= 1) | ~open_v[va]
            order = np.argsort(tb)
            chain = np.stack([np.interp(ta, tb[order], mesh.verts_v3[vb[order], c]) for c in range(3)], 1)
            d = np.where(welded, 0.0, np.linalg.norm(mesh.verts_v3[va] - chain, axis=1))
            worst = max(worst, float(d.max()))
        out[s_i] = worst
    return out


def open_vertices(mesh: UVMesh) -> np.ndarray:
    """``(V,)`` bool: the vertices on the open boundary of the 3D surface (on an edge that borders one face)."""
    out = np.zeros(len(mesh.verts_v3), dtype=bool)
    out[metrics.boundary_edges(np.asarray(mesh.faces_f3, dtype=np.int64)).ravel()] = True
    return out


def _drop_corner_neighbours(mesh: UVMesh, pattern, vid: np.ndarray, t: np.ndarray, name: str, edge: int,
                            rng: tuple[float, float], corner_cm: float,
                            pair: set[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(vid, t)`` without the vertices near the stretch's ends that are welded to a panel outside ``pair``."""
    pts = pattern.panel(name).edge_points(edge, 0.05)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    ends = np.stack([np.array([np.interp(f * arc[-1], arc, pts[:, c]) for c in range(2)]) for f in rng])
    uv = _vertex_uvs(mesh, mesh.group_names.index(name))
    near = np.min(np.linalg.norm(uv[vid][:, None] - ends[None], axis=2), axis=1) < corner_cm
    others = [mesh.group_names.index(g) for g in mesh.group_names if g not in pair]
    elsewhere = np.zeros(len(mesh.verts_v3), dtype=bool)
    elsewhere[mesh.faces_f3[np.isin(mesh.face_groups_f, others)].ravel()] = True
    keep = ~(near & elsewhere[vid])
    return vid[keep], t[keep]


def _vertex_uvs(mesh: UVMesh, group: int) -> np.ndarray:
    """``(V, 2)`` the UV each vertex has in one group's faces (NaN for vertices it does not use)."""
    out = np.full((len(mesh.verts_v3), 2), np.nan)
    f = np.flatnonzero(mesh.face_groups_f == group)
    out[mesh.faces_f3[f].ravel()] = mesh.uvs_t2[mesh.face_uvs_f3[f].ravel()]
    return out


def vertex_columns(learned: UVMesh, physics: UVMesh) -> dict[str, float]:
    """The vertex-error columns of one drape against another (cm): the mean and 95th percentile of
    :func:`vertex_error` and its split by :func:`panel_shift`."""
    err = vertex_error(learned, physics)
    err = err[np.isfinite(err)]
    shift, rest = panel_shift(learned, physics)
    return {"vertex error (cm)": float(err.mean()) * 100, "p95 vertex error (cm)": float(np.percentile(err, 95)) * 100,
            "panel shift (cm)": shift * 100, "within panels (cm)": rest * 100}


def score_drape(result, physics_mesh: UVMesh, pattern, samples: int = 100_000, seed: int = 0) -> dict[str, float]:
    """One garment's row: a :class:`~diffgi.pipeline.GarmentResult` against its physics drape.

    Returns (see :data:`COLUMNS`): :func:`vertex_columns` (cm); CD
    (x1e-3), HD and BCD of :func:`diffgi.metrics.compare_meshes` on ``samples`` surface points,
    both meshes normalised by the physics drape's box (half its largest extent = 1); the largest
    seam gap before welding (``result.seam_gap``, mm) and after (:func:`seam_gap_after` on
    ``result.mesh``, mm, tolerance a tenth of a GI pixel); the drape's wall time (ms,
    ``result.timings["total"]``). Gaps are ``NaN`` for a pattern without seams.
    """
    m = result.mesh
    s = metrics.compare_meshes(m.verts_v3, m.faces_f3, physics_mesh.verts_v3, physics_mesh.faces_f3, n=samples,
                               seed=seed, with_emd=False)
    tol = 0.05
    if result.layout is not None:  # a tenth of a GI pixel, in pattern cm
        tol = 0.1 * result.layout.resolution / (result.gi.resolution * result.layout.px_per_uv)
    before = np.asarray(result.seam_gap, dtype=float)
    after = seam_gap_after(m, pattern, tol, corner_cm=10 * tol) if pattern.seams else np.zeros(0)

    def largest(x: np.ndarray) -> float:
        return float(np.nanmax(x)) * 1e3 if len(x) and np.isfinite(x).any() else math.nan

    return {**vertex_columns(m, physics_mesh), "CD (1e-3)": s.cd * 1e3, "HD": s.hd, "BCD": s.bcd,
            "seam gap before (mm)": largest(before),
            "seam gap after (mm)": largest(after), "latency (ms)": result.timings.get("total", math.nan) * 1e3}


def held_out(data: str | Path, split: str = "test", limit: int = 0,
             tags: tuple[str, ...] = ()) -> list[tuple[Path, dict]]:
    """The garment folders (with ``pattern.json`` and ``drape.obj``) of a split and their manifest entries.

    ``tags`` are the held-out tags (:func:`~training.data.read_split`): their garments make the ``held_out`` split
    and leave the others.

    Raises:
        FileNotFoundError: no dataset there, or a garment without its pattern or drape.
        ValueError: an unknown or empty split.
    """
    import json

    from training.data import garment_folder, in_split, read_split

    read_split(data, split, tags)  # checks the manifest, the split name and that held_out has its tags
    root = Path(data)
    entries = [e for e in json.loads((root / "manifest.json").read_text())["garments"]
               if e.get("status") == "done" and in_split(e, split, tags)]
    pairs = [(garment_folder(root, e), e) for e in entries][: limit or None]
    if not pairs:
        raise ValueError(f"{data}: the {split!r} split has no garments")
    for folder, _ in pairs:
        for name in ("pattern.json", "drape.obj"):
            if not (folder / name).is_file():
                raise FileNotFoundError(f"{folder}: no {name}; drape evaluation needs a dataset made with patterns")
    return pairs


def encoded_drape(pipe, folder: Path, pattern, seed: int = 0):
    """The pipeline's garment made from the *encoded* physics drape instead of a sampled latent.

    The garment's stored geometry image (``gi.exr``, in its own layout) is encoded by
    :meth:`~diffgi.pipeline.DrapePipeline.encode` and goes through the pipeline's decode, exact
    boundary, DMS, weld and push-out (``DrapePipeline(latent=...)``). So the score of this garment
    is what the drape would score with a perfect generator: the VAE's share of the error.

    Raises:
        ValueError: a geometry image of another resolution than the pipeline's.
    """
    from diffgi.geometry_image import GeometryImage

    gi = GeometryImage.load(folder / "gi.exr")
    if gi.resolution != pipe.config.resolution:
        raise ValueError(f"{folder}: a {gi.resolution}^2 geometry image for a {pipe.config.resolution}^2 pipeline")
    return pipe(pattern, seed=seed, latent=(pipe.encode(gi), gi.meta.layout))


def encoded_mesh(pipe, mesh: UVMesh, pattern, seed: int = 0):
    """The pipeline's garment made from any drape of ``pattern`` (a :class:`~diffgi.mesh.UVMesh` with
    pattern-cm UVs, one group per panel in the pattern's order), rasterised at the pipeline's resolution
    (:func:`~diffgi.garment.drape_gi.drape_to_gi`), encoded and decoded: :func:`encoded_drape` for a drape
    that is not stored, such as the vertex mean of several physics drapes.

    Raises:
        ValueError: the mesh's groups are not the pattern's panels.
    """
    from diffgi.garment.drape_gi import drape_to_gi

    gi = drape_to_gi(mesh, pattern, pipe.config.resolution)
    return pipe(pattern, seed=seed, latent=(pipe.encode(gi), gi.meta.layout))


def evaluate_drape(pipeline: str | Path, data: str | Path, split: str = "test", limit: int = 0, seed: int = 0,
                   steps: int | None = None, samples: int = 100_000, progress: bool = True,
                   encoded: bool = False,
                   ensemble: int | None = None,
                   relax: int | None = None,
                   relax_rounds: int | None = None,
                   mesh_resolution: int | None = None,
                   preview_decode: bool = False,
                   student: bool = False,
                   tags: tuple[str, ...] = (),
                   families: list[str] | None = None,
                   own_body: bool = True) -> tuple[dict[str, float], list[dict[str, float]]]:
    """Drape every garment of a split with a pipeline folder; the means and the per-garment rows.

    With ``own_body`` (the default) each garment is pushed out of, and judged against, the mannequin of the body
    its physics drape was made on (:func:`~training.garment_body.recorded_body`; the pipeline's default body
    for garments that record none); without it, all against the pipeline's default body.
    Every row also has ``plausible`` (1 when the drape's plausibility report,
    :func:`~diffgi.garment.quality.plausibility` against that body, finds no problem, else 0; its mean
    is the share of plausible drapes). ``tags`` are held-out tags (:func:`held_out`); a list passed as
    ``families`` receives each row's family, in the rows' order.

    Garment ``i`` uses noise seed ``seed + i``. One drape of a template pattern runs first, untimed,
    so the latency is that of a warm pipeline (it still includes the mesh plan of each new pattern).
    With ``encoded`` every garment is made by :func:`encoded_drape` instead (the VAE's share of the
    error; needs the dataset's ``gi.exr``). ``ensemble`` overrides the pipeline's number of samples
    averaged per drape (``PipelineConfig.ensemble``), ``relax`` its steps of isometric relax
    (``PipelineConfig.relax``), ``relax_rounds`` the rounds they run in, ``mesh_resolution`` the resolution its
    mesh is extracted at (a coarser one, as the app's preview has; ``DrapePipeline``'s argument of that name),
    ``preview_decode`` decodes by the pipeline's preview decoder and ``student`` takes the latent from its student
    (the same arguments'; without it the pipeline samples, whatever its ``use_student``).

    Raises:
        FileNotFoundError: no pipeline or dataset there.
        ValueError: an empty split, or a pipeline of another kind.
    """
    from tqdm import tqdm

    from diffgi.garment import templates
    from diffgi.garment.io.native import load_pattern
    from diffgi.garment.quality import plausibility
    from diffgi.obj_io import read_obj
    from diffgi.pipeline import DrapePipeline
    from training.garment_body import BodyMeshes, recorded_body
    from training.recon import mean_scores

    pipe = DrapePipeline.from_pretrained(pipeline)
    default_body, meshes = pipe.body, BodyMeshes()
    if ensemble is not None:
        pipe.config = replace(pipe.config, ensemble=ensemble)
    if relax is not None:
        pipe.config = replace(pipe.config, relax=relax)
    if relax_rounds is not None:
        pipe.config = replace(pipe.config, relax_rounds=relax_rounds)
    garments = held_out(data, split, limit, tags)
    pipe(templates.make("skirt"), seed=seed, steps=steps, student=student)  # warm-up, the networks scored
    rows = []
    for i, (folder, entry) in enumerate(tqdm(garments, desc=f"drape {split}", unit="garment", disable=not progress)):
        pattern = load_pattern(folder / "pattern.json")
        body = recorded_body(entry) if own_body else None
        wanted = default_body if body is None else meshes(body)
        if pipe.body is not wanted:
            pipe.body = wanted
        if encoded:
            result = encoded_drape(pipe, folder, pattern, seed + i)
        else:
            result = pipe(pattern, seed=seed + i, steps=steps, mesh_resolution=mesh_resolution,
                          student=student, **({"preview_decode": True} if preview_decode else {}))
        report = plausibility(result.mesh, collider=pipe.collider)
        rows.append({**score_drape(result, read_obj(folder / "drape.obj"), pattern, samples, seed),
                     "plausible": float(not report.problems), "empty": 0.0})
        if families is not None:
            families.append(entry.get("family", ""))
    means = mean_scores(rows)
    return {**means, "garments": float(len(rows))}, rows
