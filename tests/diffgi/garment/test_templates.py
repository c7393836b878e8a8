"""Parametric templates: valid, sewn consistently, placed around the body, seeded."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from shapely.geometry import Polygon

from diffgi.garment import templates as T
from diffgi.garment.layout import placed_positions


def _edge_3d(p, name, k, reverse=False):
    idx = p.panel_names.index(name)
    pts = placed_positions(p, idx, p.panel(name).edge_points(k))
    return pts[::-1] if reverse else pts


@pytest.mark.parametrize("family", T.FAMILIES)
def test_default_templates_are_valid_and_sewn_end_to_end(family):
    p = T.make(family)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no seam length mismatch either
        p.validate()
    assert p.seams
    for s in p.seams:
        a = _edge_3d(p, s.panel_a, s.edge_a)
        b = _edge_3d(p, s.panel_b, s.edge_b, s.reverse)
        # the seam's orientation pairs nearer ends than the opposite orientation would
        given = np.linalg.norm(b[0] - a[0]) + np.linalg.norm(b[-1] - a[-1])
        flipped = np.linalg.norm(b[-1] - a[0]) + np.linalg.norm(b[0] - a[-1])
        assert given < flipped


@pytest.mark.parametrize("family", T.FAMILIES)
def test_panels_do_not_overlap_in_3d_where_they_share_a_plane(family):
    p = T.make(family)
    for i, a in enumerate(p.panels):
        for b in p.panels[i + 1 :]:
            if a.rotation != b.rotation or a.translation[2] != b.translation[2]:
                continue
            pa = placed_positions(p, p.panel_names.index(a.name), a.outline())[:, :2]
            pb = placed_positions(p, p.panel_names.index(b.name), b.outline())[:, :2]
            assert Polygon(pa).intersection(Polygon(pb)).area < 1e-6


def test_fronts_face_forward_and_hang_from_the_body():
    body = T.Body()
    p = T.make("tee", body)
    front = _edge_3d(p, "front", 0)
    back = _edge_3d(p, "back", 0)
    assert front[:, 2].min() > 0 > back[:, 2].max()
    top = max(placed_positions(p, k, q.outline())[:, 1].max() for k, q in enumerate(p.panels))
    assert top == pytest.approx((body.shoulder_height + T.LIFT_CM) / 100, abs=0.03)


def test_design_parameters_change_the_pattern():
    long = T.make("tee", design=T.Design(sleeve_length=35.0)).panel("left_sleeve_f")
    short = T.make("tee", design=T.Design(sleeve_length=12.0)).panel("left_sleeve_f")
    assert np.ptp(long.outline()[:, 0]) - np.ptp(short.outline()[:, 0]) == pytest.approx(23.0, abs=0.01)
    wide = T.make("skirt", design=T.Design(flare=1.8)).panel("front")
    narrow = T.make("skirt", design=T.Design(flare=1.1)).panel("front")
    assert np.ptp(wide.outline()[:, 0]) > np.ptp(narrow.outline()[:, 0]) + 10


def test_sampler_is_seeded_and_valid():
    a = T.sample(seed=5)
    b = T.sample(seed=5)
    assert a == b
    families = set()
    for seed in range(40):
        fam, _, _, p = T.sample(seed=seed)
        families.add(fam)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            p.validate()
    assert families == set(T.FAMILIES)
    assert T.sample("dress", seed=1)[0] == "dress"
    with pytest.raises(ValueError, match="unknown template"):
        T.make("cape")


def test_without_problems_leaves_out_a_self_intersecting_panel_and_its_seams():
    from dataclasses import replace

    from diffgi.garment import templates

    tee = templates.make("tee")
    front = tee.panel("front")
    verts = list(front.vertices)
    verts[0], verts[1] = verts[1], verts[0]  # hem corners swapped: a bow tie
    broken = replace(tee, panels=tuple(replace(p, vertices=tuple(verts)) if p.name == "front" else p
                                       for p in tee.panels))
    assert "not simple" in broken.panel("front").problem()
    assert all(broken.panel(n).problem() is None for n in broken.panel_names if n != "front")
    with pytest.raises(ValueError, match="panel 'front'"):
        broken.validate()
    kept, skipped = broken.without_problems()
    assert list(skipped) == ["front"] and "front" not in kept.panel_names
    assert all("front" not in (s.panel_a, s.panel_b) for s in kept.seams)
    assert len(kept.seams) == len(tee.seams) - sum("front" in (s.panel_a, s.panel_b) for s in tee.seams)
    kept.validate()
