"""Patterns: validation, layout, TSDF, and the file formats (native, GarmentCode, DXF-AAMA, SVG)."""

from __future__ import annotations

import json
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from diffgi.garment import curves
from diffgi.garment.io.dxf import load_dxf, save_dxf
from diffgi.garment.io.garmentcode import load_garmentcode
from diffgi.garment.io.native import load_pattern, pattern_to_dict, save_pattern
from diffgi.garment.io.svg import save_svg
from diffgi.garment.layout import chart_map, flat_mesh, occupancy, pattern_layout, pattern_tsdf
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam
from diffgi.tsdf import point_segment_distance


def _rect(name, w, h, curve=None):
    edges = [Edge(), Edge(), curve or Edge(), Edge()]
    return Panel(name, ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h)), tuple(edges),
                 translation=(1.0, 2.0, 3.0), rotation=(0.0, 90.0, 0.0), grain_line=((w / 2, 1.0), (w / 2, h - 1)),
                 notches=((0, 0.5),), internal_lines=(((1.0, 1.0), (2.0, 3.0)),), label="cut 2")


def _pattern():
    front = _rect("front", 40.0, 60.0, Edge("quadratic", ((20.0, 66.0),)))
    back = _rect("back", 40.0, 60.0, Edge("cubic", ((30.0, 64.0), (10.0, 64.0))))
    sleeve = Panel("sleeve", ((0.0, 0.0), (30.0, 0.0), (15.0, 20.0)),
                   (Edge(), Edge("arc", arc=(14.0, False, True)), Edge()))
    return Pattern("tee", (front, back, sleeve),
                   (Seam("front", 1, "back", 3), Seam("front", 3, "back", 1), Seam("sleeve", 0, "front", 0, True)),
                   labels=("test",))


def _dense(panel):
    return np.concatenate([panel.edge_points(k, 0.01)[:-1] for k in range(len(panel.edges))])


def test_native_round_trip(tmp_path):
    p = _pattern()
    path = tmp_path / "tee.json"
    save_pattern(path, p)
    assert load_pattern(path) == p
    assert json.loads(path.read_text())["version"] == 1


@pytest.mark.parametrize(
    ("mutate", "msg"),
    [
        (lambda d: d.update(format="other"), "not a DiffGI pattern"),
        (lambda d: d["panels"][0].pop("vertices"), "panel 'front': malformed"),
        (lambda d: d["panels"][0].update(vertices=[[0, 0], [1, 0]], edges=[{"kind": "line"}] * 2),
         "at least three vertices"),
        (lambda d: d["seams"][0].update(panel_b="nope"), "no panel 'nope'"),
        (lambda d: d["seams"][0].update(edge_b=9), "has edges 0..3"),
        (lambda d: d["panels"][0]["edges"][0].update(kind="nurbs"), "unknown edge kind"),
        (lambda d: d["panels"][0].update(vertices=[[0, 0], [10, 10], [10, 0], [0, 10]], edges=[{"kind": "line"}] * 4),
         "not simple"),
        (lambda d: d.update(version=7), "newer"),
    ],
)
def test_bad_native_files_name_the_element(tmp_path, mutate, msg):
    d = pattern_to_dict(_pattern())
    mutate(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=msg) as info:
        load_pattern(path)
    assert "bad.json" in str(info.value)


def test_malformed_json(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="broken.json: not valid JSON"):
        load_pattern(path)
    with pytest.raises(FileNotFoundError):
        load_pattern(tmp_path / "missing.json")


def test_seam_length_mismatch_is_a_warning():
    p = Pattern("x", (_rect("a", 10, 10), _rect("b", 30, 10)), (Seam("a", 0, "b", 0),))
    with pytest.warns(UserWarning, match="lengths differ"):
        found = p.validate()
    assert len(found) == 1


def test_curves_pass_through_their_ends_and_bulge_the_right_way():
    a, b = np.array([0.0, 0.0]), np.array([10.0, 0.0])
    right = curves.sample("arc", a, b, (), (6.0, False, True), 0.1)
    left = curves.sample("arc", a, b, (), (6.0, False, False), 0.1)
    assert np.allclose(right[0], a) and np.allclose(right[-1], b)
    assert right[:, 1].min() < -1 and left[:, 1].max() > 1  # clockwise bulges right (down), else left
    centre, r = curves.arc_centre(a, b, 6.0, False, True)
    assert np.allclose(np.linalg.norm(right - centre, axis=1), 6.0)
    big = curves.sample("arc", a, b, (), (6.0, True, True), 0.1)
    assert big[:, 1].min() < -6  # the large arc goes round the far side


def test_layout_occupancy_and_exact_tsdf():
    p = _pattern()
    layout = pattern_layout(p, 1024, 16)
    assert [c.name for c in layout.charts] == p.panel_names
    occ = occupancy(p, layout, 256)
    tsdf = pattern_tsdf(p, layout, 256)
    charts = chart_map(p, layout, 256)
    assert ((tsdf > 0) == occ).all() and ((charts >= 0) == occ).all()
    assert set(np.unique(charts)) == {-1, 0, 1, 2}
    # the zero level lies on the drawn outline (in base pixels of the layout)
    from skimage.measure import find_contours

    pts = (np.concatenate(find_contours(tsdf, 0, fully_connected="low"))[:, ::-1] + 0.5) * 4
    seg = []
    for k, panel in enumerate(p.panels):
        xy = layout.uv_to_canvas(_dense(panel), np.full(len(_dense(panel)), k))
        seg.append(np.stack([xy, np.roll(xy, -1, axis=0)], axis=1))
    seg = np.concatenate(seg)
    d = np.array([point_segment_distance(q[None], seg[None]).min() for q in pts[::7]])
    assert d.max() < 0.05 * 4  # within 0.05 working px of the finely sampled curves


def test_flat_mesh_places_panels(skirt):
    m = flat_mesh(_pattern(), max_area=10.0)
    assert m.group_names == ["front", "back", "sleeve"]
    front = m.verts_v3[np.unique(m.faces_f3[m.face_groups_f == 0])]
    # rotated 90 degrees about y: the panel's x axis runs along -z; translation (1, 2, 3) cm
    assert np.allclose(front[:, 0], 0.01)
    assert front[:, 2].max() == pytest.approx(0.03) and front[:, 2].min() == pytest.approx(-0.37)


def test_dxf_round_trip_keeps_outlines_within_a_hundredth_of_a_cm(tmp_path):
    p = _pattern()
    path = tmp_path / "tee.dxf"
    save_dxf(path, p)
    back = load_dxf(path)
    assert back.panel_names == p.panel_names
    for a, b in zip(p.panels, back.panels, strict=True):
        assert len(b.vertices) == len(a.vertices)
        assert np.allclose(np.array(b.vertices), np.array(a.vertices), atol=1e-9)
        da, db = _dense(a), _dense(b)
        assert point_segment_distance(db, np.broadcast_to(np.stack([da, np.roll(da, -1, 0)], 1)[None],
                                                          (len(db), len(da), 2, 2))).min(axis=1).max() < 0.01
        assert len(b.notches) == len(a.notches)
        for (ka, ta), (kb, tb) in zip(a.notches, b.notches, strict=True):
            assert ka == kb and tb == pytest.approx(ta, abs=1e-3)
        assert (b.grain_line is None) == (a.grain_line is None)
        if a.grain_line is not None:
            assert np.allclose(b.grain_line, a.grain_line)


def test_bad_dxf(tmp_path):
    bad = tmp_path / "bad.dxf"
    bad.write_text("this is not a dxf file")
    with pytest.raises(ValueError, match="bad.dxf"):
        load_dxf(bad)
    with pytest.raises(FileNotFoundError):
        load_dxf(tmp_path / "none.dxf")


def test_svg_has_one_group_per_panel_and_coloured_seams(tmp_path):
    path = tmp_path / "tee.svg"
    save_svg(path, _pattern())
    root = ET.parse(path).getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    groups = root.findall(".//s:g[@id]", ns)
    assert [g.get("id") for g in groups] == ["front", "back", "sleeve"]
    seams = root.findall(".//s:path[@class='seam']", ns)
    assert len(seams) == 6  # both sides of three seams
    by_seam = {}
    for s in seams:
        by_seam.setdefault(s.get("data-seam"), set()).add(s.get("stroke"))
    assert all(len(c) == 1 for c in by_seam.values())


def test_garmentcode_fixtures_import(garmentcode_dir):
    for spec in sorted(garmentcode_dir.glob("*_specification.json")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p = load_garmentcode(spec)
        raw = json.loads(spec.read_text())["pattern"]
        assert set(p.panel_names) == set(raw["panels"]) and len(p.seams) == len(raw["stitches"])
        for panel in p.panels:
            x, y = panel.outline().T
            assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise
        # sewn edges join: a seam's two edges have near-equal lengths in the shirt
        if "shirt" in spec.name:
            for s in p.seams:
                la, lb = p.panel(s.panel_a).edge_length(s.edge_a), p.panel(s.panel_b).edge_length(s.edge_b)
                assert abs(la - lb) < 1.0


@pytest.mark.parametrize(
    ("edit", "msg"),
    [
        (lambda d: d["pattern"]["panels"]["left_btorso"]["edges"][1]["curvature"].update(type="spiral"),
         "unknown curvature type 'spiral'"),
        (lambda d: d["pattern"]["panels"]["left_ftorso"].update(vertices=[[0, 0], [1, 1]]), "three"),
        (lambda d: d["pattern"]["stitches"][0][0].update(panel="ghost"), "stitch 0"),
        (lambda d: d["pattern"].pop("panels"), "not a GarmentCode specification"),
    ],
)
def test_bad_garmentcode(garmentcode_dir, tmp_path, edit, msg):
    d = json.loads((garmentcode_dir / "shirt_mean_specification.json").read_text())
    edit(d)
    path = tmp_path / "broken_specification.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=msg) as info:
        load_garmentcode(path)
    assert "broken_specification.json" in str(info.value)


def test_placement_map_puts_each_pixel_where_its_panel_starts_the_drape():
    from diffgi.garment import templates
    from diffgi.garment.layout import placed_positions, placement_map

    tee = templates.make("tee")
    maps = []
    for turns in (None, np.arange(len(tee.panels)) % 4):  # two layouts: the plain one and quarter turns
        layout = pattern_layout(tee, 1024, 16, rotations=turns)
        charts = chart_map(tee, layout, 256)
        place = placement_map(tee, layout, charts)
        assert place.shape == (3, 256, 256) and place.dtype == np.float32
        assert np.all(place[:, charts < 0] == 0)
        for k, panel in enumerate(tee.panels):
            pts = place[:, charts == k].T  # (P, 3) metres
            # on the panel's placed plane, inside its placed outline's box
            corners = placed_positions(tee, k, np.asarray(panel.vertices, dtype=float))
            normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
            normal /= np.linalg.norm(normal)
            assert np.abs((pts - corners[0]) @ normal).max() < 1e-5
            outline = placed_positions(tee, k, panel.outline())
            assert np.all(pts >= outline.min(0) - 0.01) and np.all(pts <= outline.max(0) + 0.01)
        maps.append((place, charts))
    (a, ca), (b, cb) = maps
    for k in range(len(tee.panels)):  # a turned chart starts its panel at the same place
        assert np.allclose(a[:, ca == k].mean(1), b[:, cb == k].mean(1), atol=0.005)
    with pytest.raises(ValueError, match="must be square"):
        placement_map(tee, layout, charts[:10])


def test_mesh_placement_gives_each_vertex_its_panels_start():
    from dataclasses import replace

    from diffgi.garment import templates
    from diffgi.garment.layout import flat_mesh, mesh_placement

    tee = templates.make("tee")
    flat = flat_mesh(tee)  # vertices at their placement, UVs in pattern cm, one group per panel
    moved = replace(flat, verts_v3=flat.verts_v3 + 0.3)  # where the vertices are now does not matter
    assert np.allclose(mesh_placement(tee, moved), flat.verts_v3, atol=1e-9)
    # a vertex welded across two panels starts halfway between its two placements
    # (two vertices on different numbers of faces: the halfway point is per panel, not per face corner)
    corners0 = np.bincount(flat.faces_f3[flat.face_groups_f == 0].ravel(), minlength=len(flat.verts_v3))
    corners1 = np.bincount(flat.faces_f3[flat.face_groups_f == 1].ravel(), minlength=len(flat.verts_v3))
    first = int(np.nonzero(corners0 == 1)[0][0])
    other = int(np.nonzero(corners1 >= 4)[0][0])
    faces = np.where(flat.faces_f3 == other, first, flat.faces_f3)
    welded = replace(flat, faces_f3=faces)
    start = mesh_placement(tee, welded)
    assert np.allclose(start[first], 0.5 * (flat.verts_v3[first] + flat.verts_v3[other]))
    assert np.allclose(start[other], welded.verts_v3[other])  # on no face now: stays where it is
    with pytest.raises(ValueError, match="no UVs"):
        mesh_placement(tee, replace(flat, uvs_t2=None, face_uvs_f3=None))
