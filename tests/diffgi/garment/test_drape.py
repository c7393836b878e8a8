"""Physics drapes with Newton (the physics extra); coarse meshes keep them to seconds once compiled."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("newton")
pytest.importorskip("warp")

from diffgi.garment import templates as T  # noqa: E402
from diffgi.garment.body import mannequin  # noqa: E402
from diffgi.garment.drape import (  # noqa: E402
    DrapeError,
    DrapeSettings,
    cloth_mesh,
    drape,
    resolve_body_contact,
    signed_distance_to_body,
)

os.environ.setdefault("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
COARSE = DrapeSettings(max_area_cm2=15.0, spacing_cm=4.0, settle_frames=60)


@pytest.fixture(scope="module")
def body():
    return mannequin()


def test_seams_get_matching_vertices():
    p = T.make("tee")
    cm = cloth_mesh(p, COARSE)
    # every seam pair joins two different panels' boundary vertices, and starts apart
    assert len(cm.seam_pairs) > 20
    assert (cm.panel_v[cm.seam_pairs[:, 0]] != cm.panel_v[cm.seam_pairs[:, 1]]).any()
    for k in range(len(p.panels)):
        uv = cm.uv_v2[cm.panel_v == k]
        assert np.allclose(uv.min(axis=0), p.panels[k].outline().min(axis=0), atol=0.05)


@pytest.mark.parametrize(("family", "settings"), [("skirt", COARSE), ("dress", DrapeSettings())],
                         ids=["skirt-coarse", "dress-default"])
def test_drape_hangs_on_the_body_with_closed_seams(body, family, settings):
    pattern = T.make(family)
    result = drape(pattern, body, settings)
    sd = signed_distance_to_body(result.verts_v3, body)
    assert sd.min() > -0.005  # no vertex more than 5 mm inside the body (after contact resolution)
    # and the solver itself left few vertices inside (none for the skirt)
    assert result.stats["pushed_out"] <= 0.05 * result.stats["particles"]
    if family == "skirt":
        assert result.stats["deepest_before_m"] < 0.005
    assert result.seam_gap.mean() < 0.005
    top = result.verts_v3[:, 1].max()
    expected = (T.Body().waist_height if family == "skirt" else T.Body().shoulder_height) / 100
    assert expected - 0.15 < top < expected + 0.06  # held up by the hips or shoulders, not fallen
    mesh = result.to_uvmesh()
    assert mesh.group_names == pattern.panel_names and mesh.has_uvs
    assert result.stats["particles"] == len(result.verts_v3)


def test_garmentcode_shirt_drapes(body, garmentcode_dir):
    from diffgi.garment.io.garmentcode import load_garmentcode

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pattern = load_garmentcode(garmentcode_dir / "shirt_mean_specification.json")
    result = drape(pattern, body, COARSE)
    assert signed_distance_to_body(result.verts_v3, body).min() > -0.005
    assert result.stats["pushed_out"] <= 0.06 * result.stats["particles"]
    assert result.seam_gap.mean() < 0.005
    assert result.verts_v3[:, 1].max() > 1.3  # hanging from the shoulders


def test_long_seams_across_the_shoulders_sew_a_poncho_in_place(body):
    """A poncho's shoulder seams close across the trapezius: slowed by drag, they pull the panels
    onto the shoulders; without the drag of the sewing schedule they fling the panels over the head."""
    import garment_builders as G

    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.quality import plausibility

    poncho = auto_arrange(G.poncho()).pattern
    head = body.verts_v3[:, 1].max()
    slam = DrapeSettings(max_area_cm2=15.0, spacing_cm=4.0, sew_frames=30, ramp_frames=1, settle_frames=1,
                         sew_keep=1.0, sew_mu=0.6)
    assert drape(poncho, body, slam).verts_v3[:, 1].max() > head  # the old schedule: over the head
    result = drape(poncho, body, COARSE)
    top = result.verts_v3[:, 1].max()
    assert T.Body().shoulder_height / 100 < top < T.Body().shoulder_height / 100 + 0.1
    report = plausibility(result.to_uvmesh(), body, result.seam_gap)
    assert report.plausible, report.problems


def test_blow_up_is_detected(body):
    wild = DrapeSettings(max_area_cm2=30.0, spacing_cm=5.0, sew_frames=5, ramp_frames=1, settle_frames=5,
                         substeps=1, seam_ke=1.0e9, max_speed=0.5)
    with pytest.raises(DrapeError, match="blew up"):
        drape(T.make("skirt"), body, wild)


def test_cancel(body):
    with pytest.raises(DrapeError, match="cancelled"):
        drape(T.make("skirt"), body, COARSE, progress=lambda f: False)


def test_contact_resolution_moves_inside_points_out(body):
    pts = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.5]])  # inside the torso, and in front of it
    out, moved, deepest = resolve_body_contact(pts, body, 0.004)
    assert moved == 1 and deepest > 0.05
    assert signed_distance_to_body(out, body)[0] == pytest.approx(0.004, abs=1e-3)
    assert np.array_equal(out[1], pts[1])
