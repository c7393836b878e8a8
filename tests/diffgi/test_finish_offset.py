"""The finish's displacement spread onto the pixels, and the preview of an edit that starts from it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
from helpers import tiny_drape_pipeline
from scipy.spatial import cKDTree

from diffgi.finish_offset import carried, finish_offset, upsampled
from diffgi.garment import templates
from diffgi.pipeline import Edit, _with


def test_each_pixel_gets_its_vertices_mean_displacement_and_the_rest_the_nearest():
    r = 4
    # vertex 0 is pixel 0; vertex 1 is halfway between pixels 5 and 6; vertex 2 is pixel 6
    blend = sp.csr_matrix(([1.0, 0.5, 0.5, 1.0], ([0, 1, 1, 2], [0, 5, 6, 6])), shape=(3, r * r))
    before = np.zeros((3, 3))
    after = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 4.0]])
    off = finish_offset(blend, before, after, r)
    assert off.shape == (3, r, r) and off.dtype == np.float32
    np.testing.assert_allclose(off[:, 0, 0], [1, 0, 0])
    np.testing.assert_allclose(off[:, 1, 1], [0, 2, 0])  # pixel 5: vertex 1 alone
    np.testing.assert_allclose(off[:, 1, 2], [0, 2 / 3, 8 / 3])  # pixel 6: weights 0.5 and 1
    np.testing.assert_allclose(off[:, 3, 3], off[:, 1, 2])  # nearest used pixel
    np.testing.assert_allclose(off[:, 0, 1], off[:, 0, 0])


def test_an_offset_map_is_averaged_to_a_coarser_mesh_and_repeated_to_a_finer_one():
    off = np.arange(3 * 4 * 4, dtype=np.float32).reshape(3, 4, 4)
    half = carried(off, 2)
    np.testing.assert_allclose(half[:, 0, 0], off[:, :2, :2].mean(axis=(1, 2)))
    assert carried(off, 4) is off and np.array_equal(carried(half, 4)[:, 1, 1], half[:, 0, 0])
    with pytest.raises(ValueError, match="does not divide"):
        carried(off, 3)


def test_an_offset_map_is_interpolated_bilinearly_onto_a_finer_one():
    """Between the coarse pixel centres a plane stays a plane; beyond the outer ones the edge value holds."""
    rows, cols = np.meshgrid(np.arange(8.0), np.arange(8.0), indexing="ij")
    plane = np.stack([rows, cols, 2 * rows - cols]).astype(np.float32)  # (3, 8, 8), value at coarse pixel centres
    fine = upsampled(plane, 16)
    assert fine.shape == (3, 16, 16) and fine.dtype == np.float32
    fr, fc = np.meshgrid((np.arange(16) + 0.5) / 2 - 0.5, (np.arange(16) + 0.5) / 2 - 0.5, indexing="ij")
    inner = (slice(1, 15), slice(1, 15))  # fine pixels between coarse centres
    np.testing.assert_allclose(fine[0][inner], fr[inner], atol=1e-5)
    np.testing.assert_allclose(fine[1][inner], fc[inner], atol=1e-5)
    np.testing.assert_allclose(fine[2][inner], 2 * fr[inner] - fc[inner], atol=1e-5)
    np.testing.assert_allclose(fine[0, 0], 0.0, atol=1e-6)  # held at the edge
    np.testing.assert_array_equal(upsampled(plane, 8), plane)
    with pytest.raises(ValueError, match="does not upsample"):
        upsampled(plane, 12)


def _held_vertices(mesh, groups: list[int]) -> np.ndarray:
    """The vertices of the faces of ``groups`` that no other group's face uses (off the seams)."""
    mine = np.isin(mesh.face_groups_f, groups)
    keep = np.setdiff1d(np.unique(mesh.faces_f3[mine]), np.unique(mesh.faces_f3[~mine]))
    return mesh.verts_v3[keep]


@pytest.fixture(scope="module")
def relaxing():
    """The tiny random pipeline with a relax, which moves its drapes' vertices by centimetres."""
    return _with(tiny_drape_pipeline(), relax=6)


def test_a_carried_preview_shows_the_held_panels_where_the_full_drape_put_them(relaxing):
    design = templates.Design()
    tee = templates.make("tee", design=design)
    shorter = templates.make("tee", design=dataclasses.replace(design, sleeve_length=design.sleeve_length - 4))
    sleeves = tuple(n for n in tee.panel_names if "sleeve" in n)
    first = relaxing(tee, seed=2, keep_for_edits=True, collide=False)
    assert first.finish_offset.shape == (3, 256, 256) and np.abs(first.finish_offset).max() > 1e-3
    assert relaxing(tee, seed=2, collide=False).finish_offset is None  # kept for edits only
    quick = {"edit": Edit(first, sleeves), "ensemble": 1, "relax": 0, "collide": False, "mesh_resolution": 128}
    plain = relaxing(shorter, seed=2, **quick)
    carried_ = relaxing(shorter, seed=2, carry_finish=True, **quick)
    held = [k for k, n in enumerate(shorter.panel_names) if n not in sleeves]
    tree = cKDTree(_held_vertices(first.mesh, held))

    def off(result) -> float:
        return float(tree.query(_held_vertices(result.mesh, held))[0].mean())

    assert off(carried_) < 0.5 * off(plain), (off(carried_), off(plain))
    # no edit to carry from: the same drape as without
    again = relaxing(tee, seed=2, ensemble=1, relax=0, collide=False, carry_finish=True)
    assert np.array_equal(again.mesh.verts_v3, relaxing(tee, seed=2, ensemble=1, relax=0, collide=False).mesh.verts_v3)
