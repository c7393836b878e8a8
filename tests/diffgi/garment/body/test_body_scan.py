"""The realistic mannequin: GarmentCode's average body, its landmarks, and its deformation to measurements."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from diffgi.garment.body import average_body, deformed_body, mannequin
from diffgi.garment.body.scan import SegmentedBody
from diffgi.garment.templates import Body

# GarmentCode's own measurements of the body (mean_all.yaml), cm
GARMENTCODE = {"height": 171.99, "waist": 84.33, "hip": 103.48, "bust": 99.84, "arm_length": 53.97,
               "shoulder_width": 36.46}


def test_the_shipped_body_is_the_average_body_watertight_and_labelled():
    b = average_body()
    tm = trimesh.Trimesh(b.verts_v3, b.faces_f3, process=False)
    assert len(b.verts_v3) == 23752 and tm.is_watertight and tm.volume > 0.05  # outward-wound
    assert set(np.unique(b.part_v)) == {0, 1, 2, 3, 4}
    assert b.verts_v3[b.part_v == 1, 0].mean() > 0.2 > -0.2 > b.verts_v3[b.part_v == 2, 0].mean()  # left is +x


def test_its_measurements_agree_with_garmentcodes():
    m = average_body().landmarks().measurements()
    assert m["height"] == pytest.approx(GARMENTCODE["height"], abs=0.1)
    assert m["waist"] == pytest.approx(GARMENTCODE["waist"], abs=1.0)
    assert m["hip"] == pytest.approx(GARMENTCODE["hip"], abs=1.0)
    for k in ("bust", "arm_length", "shoulder_width"):  # taken at slightly different places than GarmentCode's
        assert m[k] == pytest.approx(GARMENTCODE[k], abs=2.5), k


def test_the_body_proportions_are_the_average_bodys():
    lm = average_body().landmarks()
    h = lm.height * 100
    assert Body.SHOULDER_RATIO == pytest.approx(lm.shoulder[:, 1].mean() * 100 / h, abs=0.003)
    assert Body.WAIST_RATIO == pytest.approx(lm.waist_y * 100 / h, abs=0.003)
    crotch, waist = lm.crotch_y * 100, lm.waist_y * 100
    assert Body.HIP_RATIO == pytest.approx((lm.hip_y * 100 - crotch) / (waist - crotch), abs=0.02)


@pytest.mark.parametrize("body", [
    Body(),
    Body(height=182, bust=104, waist=90, hip=106, shoulder_width=45, arm_length=61, inseam=84, arm_angle=52),
    Body(height=156, bust=84, waist=64, hip=92, shoulder_width=35, arm_length=50, inseam=70, arm_angle=38),
])
def test_the_deformed_body_measures_what_was_asked(body):
    b = deformed_body(body)
    m = b.landmarks().measurements()
    for k in ("height", "bust", "waist", "hip", "shoulder_width", "arm_length", "inseam"):
        assert m[k] == pytest.approx(getattr(body, k), abs=1.0), k
    assert m["arm_angle"] == pytest.approx(body.arm_angle, abs=1.0)
    tm = trimesh.Trimesh(b.verts_v3, b.faces_f3, process=False)
    assert tm.is_watertight and tm.volume > 0
    assert b.verts_v3[:, 1].min() == pytest.approx(0.0, abs=1e-9)


def test_the_deformation_is_smooth_at_the_armpits():
    """No vertex moves much further than its neighbours: edges keep their length within a few mm (the most stretched
    are the few-mm edges in the armpit's crease)."""
    src, b = average_body(), deformed_body(Body(shoulder_width=46, arm_angle=55, bust=110))
    e = np.unique(np.sort(np.concatenate([src.faces_f3[:, [0, 1]], src.faces_f3[:, [1, 2]]]), axis=1), axis=0)
    before = np.linalg.norm(src.verts_v3[e[:, 0]] - src.verts_v3[e[:, 1]], axis=1)
    after = np.linalg.norm(b.verts_v3[e[:, 0]] - b.verts_v3[e[:, 1]], axis=1)
    assert np.abs(after - before).max() < 0.012  # metres
    assert np.percentile(after / before, 99.9) < 1.6


def test_the_mannequin_kinds_and_bad_measurements():
    assert len(mannequin().verts_v3) == 23752
    assert len(mannequin(kind="dress_form").verts_v3) < 10_000
    with pytest.raises(ValueError, match="unknown mannequin"):
        mannequin(kind="stick")
    with pytest.raises(ValueError, match="inseam"):
        deformed_body(Body(inseam=120))
    with pytest.raises(ValueError, match="arm angle"):
        deformed_body(Body(arm_angle=120))


def test_the_mesh_is_a_copy():
    m = mannequin()
    m.verts_v3[:] = 0.0
    assert np.ptp(mannequin().verts_v3[:, 1]) > 1.0


def test_a_body_without_arms_is_refused_with_a_message():
    b = average_body()
    armless = SegmentedBody(b.verts_v3, b.faces_f3, np.where(np.isin(b.part_v, (1, 2)), 0, b.part_v))
    with pytest.raises(ValueError, match="does not join its torso"):
        armless.landmarks()


def test_a_deformed_body_is_read_back_from_the_disk_cache(tmp_path, monkeypatch):
    from diffgi.garment.body import scan

    monkeypatch.setenv("DIFFGI_CACHE", str(tmp_path))
    body = Body(hip=101.0, arm_angle=40.0)
    scan._deformed.cache_clear()
    made = deformed_body(body)
    (kept,) = (tmp_path / "body").glob("*.npz")
    scan._deformed.cache_clear()

    def no_deforming(_):
        raise AssertionError("deformed again")

    monkeypatch.setattr(scan, "_deform_to", no_deforming)
    again = deformed_body(body)
    assert np.array_equal(again.verts_v3, made.verts_v3) and np.array_equal(again.faces_f3, made.faces_f3)
    assert np.array_equal(again.part_v, made.part_v)
    monkeypatch.undo()
    monkeypatch.setenv("DIFFGI_CACHE", str(tmp_path))
    scan._deformed.cache_clear()
    deformed_body(Body(hip=103.0, arm_angle=40.0))  # other measurements, another file
    assert len(list((tmp_path / "body").glob("*.npz"))) == 2
    kept.write_bytes(b"not an npz")  # a broken file is made again, not read
    scan._deformed.cache_clear()
    assert np.array_equal(deformed_body(body).verts_v3, made.verts_v3)
    scan._deformed.cache_clear()


def test_a_cache_that_cannot_be_written_is_skipped(tmp_path, monkeypatch):
    from diffgi.garment.body import scan

    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder would be")
    monkeypatch.setenv("DIFFGI_CACHE", str(blocker))
    scan._deformed.cache_clear()
    assert len(deformed_body(Body(hip=99.0)).verts_v3) > 1000
    scan._deformed.cache_clear()
