"""Mesh -> DiffGI: the round trip back to 3D points, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import distance_to_mesh, garmentcode_mesh, sample_surface
from scipy.spatial import cKDTree

from diffgi.convert import check_resolution, convert_many, mesh_to_gi
from diffgi.mesh import UVMesh
from diffgi.shapes import skirt_mesh


def _base_px_in_metres(gi, uv_unit_in_m=0.01):
    """Length on the surface of one base pixel (UVs in cm, isometric panels)."""
    return uv_unit_in_m / gi.meta.px_per_uv


def _dense_samples(gi, per_px=4):
    """Bilinear samples of the GI on a grid ``per_px`` times finer, kept where the TSDF is positive."""
    n = gi.resolution * per_px
    g = (np.arange(n) + 0.5) / per_px
    x, y = np.meshgrid(g, g)
    pos, tsdf = gi.sample(np.c_[x.ravel(), y.ravel()])
    return pos[tsdf > 0], np.sqrt(0.5) / per_px  # points and the grid's covering radius (px)


def _subsample(points, n=60_000, seed=0):
    if len(points) <= n:
        return points
    return points[np.random.default_rng(seed).choice(len(points), n, replace=False)]


def _round_trip(mesh, resolution=256, method="exact"):
    gi = mesh_to_gi(mesh, resolution=resolution, tsdf_method=method)
    px = _base_px_in_metres(gi)
    pts, _ = gi.points()
    gi_to_mesh = distance_to_mesh(_subsample(pts).astype(np.float64), mesh) / px
    dense, radius = _dense_samples(gi, per_px=max(1, 1024 // resolution))
    surf = sample_surface(mesh, 60_000)
    mesh_to_gi_d = cKDTree(dense).query(surf)[0] / px
    factor = gi.meta.base_resolution / resolution
    return gi, gi_to_mesh, mesh_to_gi_d, radius * factor


@pytest.mark.parametrize("method", ["exact", "edt"])
def test_round_trip_on_a_folded_skirt(skirt, method):
    gi, d_gi, d_mesh, sampling = _round_trip(skirt, method=method)
    assert len(gi.meta.charts) == 2
    # every pixel inside a chart is on the surface within one base pixel
    assert d_gi.max() <= 1.0
    # and every surface point is reached by the continuous (bilinear) GI
    assert np.percentile(d_mesh, 99) <= 1.0 + sampling
    assert d_mesh.max() <= 1.0 + sampling + 1.0


def test_round_trip_on_garmentcode_fixtures(garmentcode_dir):
    for spec in sorted(garmentcode_dir.glob("*_specification.json")):
        mesh = garmentcode_mesh(spec)
        gi, d_gi, d_mesh, sampling = _round_trip(mesh)
        assert len(gi.meta.charts) == len(mesh.group_names), spec.name
        assert d_gi.max() <= 1.0, spec.name
        assert np.percentile(d_mesh, 99) <= 1.0 + sampling, spec.name
        # slits narrower than a working pixel (dart tips) are the only larger misses
        assert d_mesh.max() <= 4.0, spec.name


def test_base_resolution_symmetric_hausdorff(skirt):
    gi, d_gi, d_mesh, sampling = _round_trip(skirt, resolution=1024)
    assert max(d_gi.max(), d_mesh.max() - sampling) <= 1.0


def test_tsdf_and_charts_agree(skirt):
    gi = mesh_to_gi(skirt)
    assert ((gi.chart >= 0) == (gi.tsdf > 0)).all()
    assert gi.tsdf.max() == 15.0 and gi.tsdf.min() == -15.0
    # the cut-out is a hole: the background has two parts, the outside and the window
    from scipy import ndimage

    assert ndimage.label(gi.tsdf <= 0)[1] == 2


def test_normalisation_maps_into_unit_box(skirt):
    gi = mesh_to_gi(skirt)
    p = (skirt.verts_v3 - np.array(gi.meta.center)) / gi.meta.scale
    assert np.abs(p).max() == pytest.approx(1.0)


@pytest.mark.parametrize("resolution", [64, 128, 512])
def test_other_resolutions(skirt, resolution):
    gi = mesh_to_gi(skirt, resolution=resolution)
    assert gi.position.shape == (3, resolution, resolution)
    pts, _ = gi.points()
    d = distance_to_mesh(_subsample(pts).astype(np.float64), skirt)
    assert d.max() <= 2 * _base_px_in_metres(gi) * 1024 / resolution


def test_rotation_augmentation_keeps_the_surface(skirt):
    a = mesh_to_gi(skirt)
    b = mesh_to_gi(skirt, rotations=np.array([1, 3]))
    assert [c.rotation for c in b.meta.charts] == [1, 3]
    pts, _ = b.points()
    assert distance_to_mesh(pts.astype(np.float64), skirt).max() <= _base_px_in_metres(b)
    assert not np.array_equal(a.tsdf, b.tsdf)


def test_batch_conversion(skirt):
    gis = convert_many([skirt, skirt_mesh(cutout=False)], resolution=64)
    assert len(gis) == 2 and all(g.resolution == 64 for g in gis)


@pytest.mark.parametrize(
    ("res", "base", "msg"),
    [(300, 1024, "power of two"), (32, 1024, "between 64 and 1024"), (2048, 2048, "between"),
     (512, 256, "below the resolution"), (256.0, 1024, "power of two")],
)
def test_bad_resolutions(res, base, msg):
    with pytest.raises(ValueError, match=msg):
        check_resolution(res, base)


def test_bad_meshes(skirt):
    with pytest.raises(ValueError, match="empty"):
        mesh_to_gi(UVMesh(np.zeros((0, 3)), np.zeros((0, 3))))
    verts = skirt.verts_v3.copy()
    verts[7, 1] = np.nan
    with pytest.raises(ValueError, match="vertex 7 has a NaN"):
        mesh_to_gi(UVMesh(verts, skirt.faces_f3, skirt.uvs_t2, skirt.face_uvs_f3, skirt.face_groups_f,
                          skirt.group_names))
    with pytest.raises(ValueError, match="unknown TSDF method"):
        mesh_to_gi(skirt, tsdf_method="magic")
