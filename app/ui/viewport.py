"""The 3D viewport of DiffGI Studio: the mannequin and the draped garment, one colour per panel.

:class:`GarmentViewport` wraps a pyvistaqt :class:`~pyvistaqt.QtInteractor`. It
is a plain widget whose methods are ordinary slots: **only the GUI thread may
call them** (VTK and its OpenGL context are not thread-safe). The drape worker
hands its results over by a queued signal (:mod:`app.ui.drape_worker`); every
public method raises ``RuntimeError`` when called from another thread.

A new garment replaces the previous one in place: the existing actor's data set
takes the new points, faces, colours and normals (a VTK shallow copy), so a
live re-drape does not rebuild the actor, its mapper or the seam overlay.
"""

from __future__ import annotations

import functools

import numpy as np
import pyvista as pv
from PySide6.QtCore import QThread
from PySide6.QtWidgets import QVBoxLayout, QWidget
from pyvistaqt import QtInteractor

from app.ui.colours import panel_rgb
from diffgi.mesh import UVMesh

BACKGROUND_BOTTOM = (0.98, 0.98, 0.98)
BACKGROUND_TOP = (0.80, 0.85, 0.91)
BODY_RGB = (0.80, 0.77, 0.74)  # a neutral, slightly warm grey
SEAM_RGB = (0.12, 0.12, 0.14)
SEAM_WIDTH = 5.0  # pixels
CHEST_HEIGHT = 1.0  # metres: where the camera aims on the default mannequin (scaled with the body's height)
DEFAULT_HEIGHT = 1.70  # metres: the default mannequin's height
PRESETS = ("front", "back", "left", "right")
# direction from the target to the camera (the mannequin faces +z; its left side is +x)
_VIEW_DIRS = {"front": (0.0, 0.0, 1.0), "back": (0.0, 0.0, -1.0), "left": (1.0, 0.0, 0.0), "right": (-1.0, 0.0, 0.0)}


@functools.lru_cache(maxsize=1)
def software_opengl(render_window) -> bool:
    """Whether a VTK render window draws with a software OpenGL (Mesa's llvmpipe, softpipe or swrast)."""
    caps = render_window.ReportCapabilities() or ""
    line = next((x for x in caps.splitlines() if "renderer string" in x.lower()), "")
    return any(name in line.lower() for name in ("llvmpipe", "softpipe", "swrast", "software"))


def _default_body() -> UVMesh:
    from diffgi.garment.body import mannequin

    return mannequin()


def _polydata(verts_v3: np.ndarray, faces_f3: np.ndarray) -> pv.PolyData:
    """A triangle PolyData (float32 points) of a mesh."""
    faces = np.empty((len(faces_f3), 4), dtype=np.int64)
    faces[:, 0] = 3
    faces[:, 1:] = faces_f3
    return pv.PolyData(np.asarray(verts_v3, dtype=np.float32), faces.reshape(-1))


def vertex_normals(verts_v3: np.ndarray, faces_f3: np.ndarray) -> np.ndarray:
    """``(V, 3)`` float32 unit normals: the area-weighted sum of the normals of each vertex's faces."""
    v = np.asarray(verts_v3, dtype=np.float32)
    f = np.asarray(faces_f3, dtype=np.int64)
    a = v[f[:, 0]]
    n_f3 = np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a)  # (F, 3), length = 2 area
    corner_w = np.repeat(n_f3, 3, axis=0)  # (3F, 3): each face's normal at its three corners
    n_v3 = np.stack([np.bincount(f.reshape(-1), corner_w[:, k], minlength=len(v)) for k in range(3)], axis=1)
    length = np.linalg.norm(n_v3, axis=1, keepdims=True)
    return (n_v3 / np.maximum(length, 1e-20)).astype(np.float32)


def seam_edges(faces_f3: np.ndarray, face_groups_f: np.ndarray) -> np.ndarray:
    """``(S, 2)`` vertex pairs of the edges whose faces belong to more than one group.

    After welding, two sewn panels share the vertices of their seam, so the seam is
    the set of edges with faces of two panels. Open boundary edges (one face) are
    never seams.
    """
    f = np.asarray(faces_f3, dtype=np.int64)
    if len(f) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    groups_f = np.asarray(face_groups_f, dtype=np.int64)
    # only faces with two corners on vertices that several groups touch can hold a seam edge
    corners, corner_g = f.reshape(-1), np.repeat(groups_f, 3)
    lo = np.full(int(f.max()) + 1, np.iinfo(np.int64).max)
    hi = np.full(len(lo), -1)
    np.minimum.at(lo, corners, corner_g)
    np.maximum.at(hi, corners, corner_g)
    near = (lo != hi)[f].sum(axis=1) >= 2
    f, groups_f = f[near], groups_f[near]
    if len(f) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)  # (3F, 2)
    g = np.tile(groups_f, 3)  # the group of each edge's face
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, g = e[order], g[order]
    start = np.flatnonzero(np.r_[True, np.any(e[1:] != e[:-1], axis=1)])  # first row of each unique edge
    lo, hi = np.minimum.reduceat(g, start), np.maximum.reduceat(g, start)
    return e[start[lo != hi]]


class GarmentViewport(QWidget):
    """The mannequin and one garment in a pyvistaqt view (GUI thread only).

    Attributes:
        plotter: the :class:`~pyvistaqt.QtInteractor`.
    """

    def __init__(self, parent: QWidget | None = None, body: UVMesh | None = None) -> None:
        super().__init__(parent)
        # no multisampling: on a software OpenGL (Mesa llvmpipe, what Xvfb and many VMs have) 4x MSAA makes
        # each frame of a 46K-vertex drape 3-6x slower; FXAA smooths the edges for a fraction of that
        self.plotter = QtInteractor(self, auto_update=False, multi_samples=1)
        # FXAA costs a software-OpenGL frame about 30 ms (92 -> 64 ms for a tee): there it is left for screenshots
        self.software_gl = software_opengl(self.plotter.ren_win)
        self._smooth = False
        self.set_smoothing(not self.software_gl)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plotter)
        self.plotter.set_background(BACKGROUND_BOTTOM, top=BACKGROUND_TOP)
        self._closed = False
        self._body_actor = None
        self._body: UVMesh | None = None
        self._body_bounds = (-0.3, 0.3, 0.0, DEFAULT_HEIGHT, -0.15, 0.15)
        self._garment = pv.PolyData()
        self._garment_actor = None
        self._groups_f = np.zeros(0, dtype=np.int64)
        self._wireframe = False
        self._seams_on = False
        self._seams = pv.PolyData()
        self._seam_actor = None
        self._preset = "front"
        self.set_body(body if body is not None else _default_body())

    # -- thread guard ----------------------------------------------------------------------------------------
    def _gui_only(self, what: str) -> None:
        if QThread.currentThread() is not self.thread():
            raise RuntimeError(f"GarmentViewport.{what} called off the GUI thread; deliver results by a queued signal")

    # -- body ------------------------------------------------------------------------------------------------
    @property
    def body(self) -> UVMesh:
        """The mannequin shown (metres, Y up)."""
        return self._body

    def set_body(self, mesh: UVMesh) -> None:
        """Show ``mesh`` (metres, Y up, standing on y = 0) as the mannequin and re-aim the camera at it.

        Raises:
            ValueError: a mesh without faces.
        """
        self._gui_only("set_body")
        if len(mesh.faces_f3) == 0:
            raise ValueError("the body mesh has no faces")
        if self._body_actor is not None:
            self.plotter.remove_actor(self._body_actor, render=False)
        poly = _polydata(mesh.verts_v3, mesh.faces_f3)
        self._body = mesh
        self._body_actor = self.plotter.add_mesh(poly, color=BODY_RGB, smooth_shading=True, specular=0.1,
                                                 name="body", reset_camera=False, render=False)
        self._body_bounds = tuple(float(b) for b in poly.bounds)
        self.camera(self._preset)

    # -- garment ---------------------------------------------------------------------------------------------
    @property
    def garment_actor(self):
        """The garment's VTK actor (``None`` until a garment is first shown)."""
        return self._garment_actor

    @property
    def garment_faces(self) -> int:
        """Number of garment triangles shown (0 when none)."""
        shown = self._garment_actor is not None and self._garment_actor.visibility
        return int(self._garment.n_cells) if shown else 0

    def show_garment(self, mesh: UVMesh, panel_names: list[str] | None = None) -> None:
        """Show a garment, replacing the previous one.

        Args:
            mesh: the garment (metres, Y up), one group per panel.
            panel_names: the pattern's panel names in order (default ``mesh.group_names``); face colour =
                ``panel_rgb(panel_names.index(group name))``, so a drape that left some panels out keeps
                the colours of the 2D canvas.

        Raises:
            ValueError: a group of the mesh that is not among ``panel_names``.
        """
        self._gui_only("show_garment")
        names = list(panel_names) if panel_names is not None else list(mesh.group_names)
        missing = [g for g in mesh.group_names if g not in names]
        if missing:
            raise ValueError(f"mesh group(s) {', '.join(missing)} not among the panels {', '.join(names)}")
        if len(mesh.faces_f3) == 0:
            self.clear_garment()
            return
        palette = np.array([panel_rgb(names.index(g)) for g in mesh.group_names], dtype=np.uint8)  # (G, 3)
        groups_f = np.asarray(mesh.face_groups_f, dtype=np.int64)
        new = _polydata(mesh.verts_v3, mesh.faces_f3)
        new.cell_data["rgb"] = palette[groups_f]  # (F, 3) uint8
        new.point_data["Normals"] = vertex_normals(mesh.verts_v3, mesh.faces_f3)
        new.point_data.active_normals_name = "Normals"
        self._garment.shallow_copy(new)  # the actor keeps its data set: no new actor, mapper or pipeline
        self._groups_f = groups_f
        if self._garment_actor is None:
            self._garment_actor = self.plotter.add_mesh(self._garment, scalars="rgb", rgb=True, name="garment",
                                                        specular=0.15, reset_camera=False, render=False)
            self._garment_actor.prop.interpolation = "phong"  # smooth, through the point normals
            self._apply_style()
        self._garment_actor.visibility = True
        self._garment.Modified()
        self._update_seams()
        self.plotter.render()

    def clear_garment(self) -> None:
        """Remove the garment (and its seams) from the view."""
        self._gui_only("clear_garment")
        self._garment.shallow_copy(pv.PolyData())
        self._groups_f = np.zeros(0, dtype=np.int64)
        if self._garment_actor is not None:
            self._garment_actor.visibility = False
        self._update_seams()
        self.plotter.render()

    def set_wireframe(self, on: bool) -> None:
        """Draw the garment as its triangle edges (``True``) or as a surface."""
        self._gui_only("set_wireframe")
        self._wireframe = bool(on)
        self._apply_style()
        self.plotter.render()

    def _apply_style(self) -> None:
        if self._garment_actor is not None:
            self._garment_actor.prop.style = "wireframe" if self._wireframe else "surface"

    # -- seams -----------------------------------------------------------------------------------------------
    @property
    def seam_segments(self) -> int:
        """Number of seam segments drawn (0 with the overlay off or no garment)."""
        return int(self._seams.n_lines) if self._seams_on else 0

    def set_seam_overlay(self, on: bool) -> None:
        """Draw the seams (edges between faces of two panels) as thick dark lines over the garment."""
        self._gui_only("set_seam_overlay")
        self._seams_on = bool(on)
        self._update_seams()
        self.plotter.render()

    def _update_seams(self) -> None:
        if not self._seams_on:
            if self._seam_actor is not None:
                self._seam_actor.visibility = False
            return
        pairs = seam_edges(self._garment.regular_faces, self._groups_f) if self._garment.n_cells else None
        if pairs is None or len(pairs) == 0:
            self._seams.shallow_copy(pv.PolyData())
        else:
            lines = np.column_stack([np.full(len(pairs), 2), pairs]).reshape(-1)
            self._seams.shallow_copy(pv.PolyData(self._garment.points, lines=lines))
        if self._seam_actor is None and self._seams.n_lines:
            self._seam_actor = self.plotter.add_mesh(self._seams, color=SEAM_RGB, line_width=SEAM_WIDTH,
                                                     render_lines_as_tubes=True, name="seams", reset_camera=False,
                                                     render=False)
        self._seams.Modified()
        if self._seam_actor is not None:
            self._seam_actor.visibility = self._seams.n_lines > 0

    # -- camera ----------------------------------------------------------------------------------------------
    def set_body_picking(self, callback) -> None:
        """Call ``callback((3,) point in metres)`` with the point of the mannequin under each left click, or stop
        (``None``)."""
        self.plotter.disable_picking()
        if callback is None:
            return
        self.plotter.enable_surface_point_picking(
            callback=lambda point: callback(np.asarray(point, float)), show_message=False, show_point=False,
            left_clicking=True, pickable_window=False)

    def camera(self, preset: str) -> None:
        """Look at the mannequin's chest from the ``front`` (+z), ``back``, ``left`` (+x) or ``right`` side,
        far enough to fit the whole body.

        Raises:
            ValueError: another preset.
        """
        self._gui_only("camera")
        if preset not in _VIEW_DIRS:
            raise ValueError(f"unknown camera preset {preset!r}; choose {', '.join(PRESETS)}")
        self._preset = preset
        x0, x1, y0, y1, z0, z1 = self._body_bounds
        height = max(y1 - y0, 1e-3)
        target = np.array([(x0 + x1) / 2, y0 + CHEST_HEIGHT * height / DEFAULT_HEIGHT, (z0 + z1) / 2])
        d = np.array(_VIEW_DIRS[preset])
        half_h = max(y1 - target[1], target[1] - y0)
        half_w = (x1 - x0) / 2 if d[2] != 0 else (z1 - z0) / 2
        depth = (z1 - z0) / 2 if d[2] != 0 else (x1 - x0) / 2
        tan = np.tan(np.radians(self.plotter.camera.view_angle) / 2)
        w, h = self.plotter.window_size
        aspect = w / h if w > 0 and h > 0 else 1.0
        distance = 1.1 * max(half_h / tan, half_w / (tan * aspect)) + depth
        self.plotter.camera_position = [tuple(target + distance * d), tuple(target), (0.0, 1.0, 0.0)]
        self.plotter.reset_camera_clipping_range()
        self.plotter.render()

    # -- pictures and closing --------------------------------------------------------------------------------
    def set_smoothing(self, on: bool) -> None:
        """Turn FXAA anti-aliasing on or off (off by default on software OpenGL, where it slows every frame)."""
        if bool(on) == self._smooth:
            return
        if on:
            self.plotter.enable_anti_aliasing("fxaa")
        else:
            self.plotter.disable_anti_aliasing()
        self._smooth = bool(on)

    @property
    def smoothing(self) -> bool:
        """Whether FXAA is on."""
        return self._smooth

    def screenshot(self) -> np.ndarray:
        """``(H, W, 3)`` uint8 picture of the 3D view as it is now."""
        self._gui_only("screenshot")
        img = self.plotter.screenshot(transparent_background=False, return_img=True)
        return np.ascontiguousarray(np.asarray(img)[..., :3], dtype=np.uint8)

    def close_plotter(self) -> None:
        """Finalise the interactor and its render window (idempotent; done on close)."""
        if not self._closed:
            self._closed = True
            self.plotter.close()

    def closeEvent(self, event) -> None:  # noqa: N802 (Qt naming)
        self.close_plotter()
        super().closeEvent(event)
