"""The 3D viewport under a real X server (pytest-xvfb): panel colours, wireframe, seams, cameras, screenshots."""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyvistaqt")

from app.ui.colours import panel_rgb  # noqa: E402
from app.ui.viewport import GarmentViewport, seam_edges  # noqa: E402
from diffgi.mesh import UVMesh  # noqa: E402


def grid_mesh(nx: int, ny: int, split: int | None) -> UVMesh:
    """A welded (shared-vertex) grid of ``nx`` x ``ny`` quads (two triangles each) in the plane z = 0.2,
    columns ``< split`` in group ``left`` and the rest in ``right`` (one group when ``split`` is None)."""
    i, j = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="xy")
    verts = np.stack([0.02 * i.ravel() - 0.1, 0.9 + 0.02 * j.ravel(), np.full(i.size, 0.2)], 1)
    faces, groups = [], []
    for r in range(ny):
        for c in range(nx):
            a, b = r * (nx + 1) + c, r * (nx + 1) + c + 1
            d, e = a + nx + 1, b + nx + 1
            faces += [(a, b, e), (a, e, d)]
            groups += [int(split is not None and c >= split)] * 2
    names = ["left", "right"] if split is not None else ["left"]
    return UVMesh(verts, np.array(faces), face_groups_f=np.array(groups), group_names=names)


@pytest.fixture
def viewport(qtbot):
    v = GarmentViewport()
    qtbot.addWidget(v)
    v.resize(360, 480)
    v.show()
    qtbot.waitExposed(v)
    yield v
    v.close_plotter()


def _cell_rgb(v: GarmentViewport) -> np.ndarray:
    return np.asarray(v.garment_actor.mapper.dataset.cell_data["rgb"])


def test_one_colour_per_panel_and_in_place_updates(viewport, skirt):
    assert viewport.garment_faces == 0
    viewport.show_garment(skirt)
    assert viewport.garment_faces == len(skirt.faces_f3) > 0
    rgb = _cell_rgb(viewport)
    front = skirt.face_groups_f == skirt.group_names.index("front")
    assert rgb.shape == (len(skirt.faces_f3), 3) and rgb.dtype == np.uint8
    assert (rgb[front] == panel_rgb(0)).all() and (rgb[~front] == panel_rgb(1)).all()
    assert panel_rgb(0) != panel_rgb(1)
    # the pattern's order decides the colour (a drape that left a panel out keeps the canvas colours)
    viewport.show_garment(skirt, ["yoke", "back", "front"])
    rgb = _cell_rgb(viewport)
    assert (rgb[front] == panel_rgb(2)).all() and (rgb[~front] == panel_rgb(1)).all()
    # a new garment reuses the actor and its data set
    actor, data = viewport.garment_actor, viewport.garment_actor.mapper.dataset
    small = grid_mesh(3, 2, 1)
    viewport.show_garment(small)
    assert viewport.garment_actor is actor and viewport.garment_actor.mapper.dataset is data
    assert viewport.garment_faces == 12 and np.allclose(data.points, small.verts_v3)
    assert "Normals" in data.point_data and np.allclose(np.abs(data.point_data["Normals"][:, 2]), 1.0)
    viewport.clear_garment()
    assert viewport.garment_faces == 0
    with pytest.raises(ValueError, match="sleeve"):
        viewport.show_garment(UVMesh(skirt.verts_v3, skirt.faces_f3, face_groups_f=skirt.face_groups_f,
                                     group_names=["front", "sleeve"]), ["front", "back"])


def test_wireframe_toggle(viewport, skirt):
    viewport.show_garment(skirt)
    prop = viewport.garment_actor.prop
    assert prop.GetRepresentation() == 2  # VTK_SURFACE
    viewport.set_wireframe(True)
    assert prop.GetRepresentation() == 1  # VTK_WIREFRAME
    viewport.show_garment(grid_mesh(2, 2, 1))  # a new garment keeps the style
    assert viewport.garment_actor.prop.GetRepresentation() == 1
    viewport.set_wireframe(False)
    assert prop.GetRepresentation() == 2


def test_seam_overlay_draws_the_edges_between_panels(viewport, skirt):
    viewport.show_garment(grid_mesh(6, 4, 2))
    assert viewport.seam_segments == 0  # overlay off
    viewport.set_seam_overlay(True)
    assert viewport.seam_segments == 4  # the vertical edges of column line 2, one per row; no boundary edge
    viewport.show_garment(grid_mesh(6, 5, 3))  # follows the garment
    assert viewport.seam_segments == 5
    viewport.show_garment(grid_mesh(6, 4, None))  # one panel: no seam
    assert viewport.seam_segments == 0
    viewport.show_garment(skirt)  # two panels that share no vertex (not welded): only open boundaries
    assert viewport.seam_segments == 0
    viewport.show_garment(grid_mesh(6, 4, 2))
    viewport.set_seam_overlay(False)
    assert viewport.seam_segments == 0


def test_seam_edges_against_a_loop():
    mesh = grid_mesh(5, 3, 2)
    rng = np.random.default_rng(0)
    groups = rng.integers(0, 3, len(mesh.faces_f3))
    seen: dict[tuple[int, int], set[int]] = {}
    for f, g in zip(mesh.faces_f3.tolist(), groups.tolist(), strict=True):
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            seen.setdefault((min(a, b), max(a, b)), set()).add(g)
    expected = sorted(e for e, gs in seen.items() if len(gs) > 1)
    assert sorted(map(tuple, seam_edges(mesh.faces_f3, groups).tolist())) == expected
    assert seam_edges(np.zeros((0, 3), int), np.zeros(0, int)).shape == (0, 2)


def test_camera_presets_aim_at_the_chest_and_fit_the_body(viewport):
    renderer = viewport.plotter.renderer
    x0, x1, y0, y1, z0, z1 = viewport._body_bounds
    corners = np.array([(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    positions = {}
    for preset in ("front", "back", "left", "right"):
        viewport.camera(preset)
        pos, focal, up = viewport.plotter.camera_position
        positions[preset] = np.array(pos)
        assert abs(focal[1] - 1.0) < 0.05 and np.allclose(up, (0, 1, 0))
        w, h = viewport.plotter.window_size
        for c in corners:  # every corner of the body's box is on screen
            renderer.SetWorldPoint(*c, 1.0)
            renderer.WorldToDisplay()
            px, py, _ = renderer.GetDisplayPoint()
            assert 0 <= px <= w and 0 <= py <= h, (preset, c, px, py)
    assert positions["front"][2] > 1.0 and positions["back"][2] < -1.0
    assert positions["left"][0] > 1.0 and positions["right"][0] < -1.0
    with pytest.raises(ValueError, match="unknown camera preset 'top'"):
        viewport.camera("top")


def test_another_body_moves_the_camera(viewport):
    from diffgi.garment.body import mannequin
    from diffgi.garment.templates import Body

    default = viewport.body
    small = mannequin(Body(height=140, inseam=62), segments=16)
    viewport.set_body(small)
    assert viewport.body is small and viewport.body is not default
    _, focal, _ = viewport.plotter.camera_position
    height = small.verts_v3[:, 1].max()
    assert abs(focal[1] - height / 1.70) < 0.02 and focal[1] < 0.95
    with pytest.raises(ValueError, match="no faces"):
        viewport.set_body(UVMesh(np.zeros((0, 3)), np.zeros((0, 3), int)))


def test_screenshot_shows_the_garment(viewport, skirt):
    viewport.camera("front")
    img = viewport.screenshot()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.shape[:2] == (480, 360)
    assert img.std() > 5  # the mannequin on the gradient
    blue = lambda im: int(((im[..., 2].astype(int) - im[..., 0]) > 80).sum())  # noqa: E731 (panel 0 is blue)
    assert blue(img) == 0
    viewport.show_garment(skirt)
    assert blue(viewport.screenshot()) > 100
    viewport.clear_garment()
    assert blue(viewport.screenshot()) == 0


def test_only_the_gui_thread_may_touch_it(viewport, skirt):
    errors = []

    def worker():
        try:
            viewport.show_garment(skirt)
        except RuntimeError as exc:
            errors.append(str(exc))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert len(errors) == 1 and "GUI thread" in errors[0] and viewport.garment_faces == 0


def test_closing_finalises_the_plotter(qtbot):
    v = GarmentViewport()
    qtbot.addWidget(v)
    v.show()
    v.close()
    assert v.plotter._closed
    v.close_plotter()  # idempotent


def test_vertex_normals_against_a_loop():
    from app.ui.viewport import vertex_normals

    rng = np.random.default_rng(1)
    mesh = grid_mesh(4, 3, None)
    verts = mesh.verts_v3 + rng.normal(0.0, 0.005, mesh.verts_v3.shape)
    expected = np.zeros_like(verts)
    for a, b, c in mesh.faces_f3.tolist():  # the area-weighted face normal, added at each corner
        n = np.cross(verts[b] - verts[a], verts[c] - verts[a])
        for k in (a, b, c):
            expected[k] += n
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(vertex_normals(verts, mesh.faces_f3), expected, atol=1e-5)


class _Caps:
    def __init__(self, text: str) -> None:
        self.text = text

    def ReportCapabilities(self) -> str:  # noqa: N802 (VTK naming)
        return self.text


def test_fxaa_is_left_for_screenshots_on_software_opengl(viewport):
    from app.ui.viewport import software_opengl

    assert software_opengl(_Caps("OpenGL vendor string:  Mesa\nOpenGL renderer string:  llvmpipe (LLVM 15)\n"))
    assert not software_opengl(_Caps("OpenGL renderer string:  NVIDIA H100 80GB HBM3/PCIe/SSE2\n"))
    assert not software_opengl(_Caps(""))
    assert viewport.smoothing == (not viewport.software_gl)
    viewport.set_smoothing(True)
    assert viewport.smoothing and viewport.plotter.renderer.GetUseFXAA()
    viewport.set_smoothing(False)
    assert not viewport.smoothing and not viewport.plotter.renderer.GetUseFXAA()
