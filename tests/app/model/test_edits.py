"""Pure project edits: vertices, curves, panels, seams, symmetry and the sleeve tool."""

from __future__ import annotations

import numpy as np
import pytest

from app.model import edits
from app.model.project import Project, from_template
from diffgi.garment import templates
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam


def _square_pair() -> Project:
    a = Panel("a", ((0, 0), (10, 0), (10, 10), (0, 10)), (Edge(),) * 4)
    b = Panel("b", ((0, 0), (10, 0), (10, 10), (0, 10)), (Edge(),) * 4)
    return Project(Pattern("pair", (a, b), (Seam("a", 1, "b", 3),)))


def test_insert_vertex_splits_the_edge_and_its_seam():
    p = edits.insert_vertex(_square_pair(), "a", 1, 0.25)
    a = p.pattern.panel("a")
    assert a.vertices[2] == (10.0, 2.5) and len(a.edges) == 5
    s1, s2 = p.pattern.seams
    assert (s1.edge_a, s1.range_a) == (1, (0.0, 1.0)) and (s2.edge_a, s2.range_a) == (2, (0.0, 1.0))
    # reversed seam: the first quarter of a's edge meets the last quarter of b's
    assert s1.range_b == (0.75, 1.0) and s2.range_b == (0.0, 0.75)
    p.pattern.validate()  # the sewn lengths still agree
    # a curve splits exactly (de Casteljau): the outline does not move
    q = edits.set_edge_kind(_square_pair(), "a", 0, "quadratic")
    q = edits.move_control(q, "a", 0, 0, (5.0, -4.0))
    before = q.pattern.panel("a").edge_points(0, 0.05)
    after = edits.insert_vertex(q, "a", 0, 0.3).pattern.panel("a")
    joined = np.concatenate([after.edge_points(0, 0.05), after.edge_points(1, 0.05)])
    from scipy.spatial import cKDTree

    assert cKDTree(before).query(joined)[0].max() < 0.05


def test_delete_vertex_merges_edges_and_drops_their_seams():
    p = edits.insert_vertex(_square_pair(), "a", 0, 0.5)  # a: 5 vertices, the seam moved to edge 2
    assert p.pattern.seams[0].edge_a == 2
    back = edits.delete_vertex(p, "a", 1)
    assert back.pattern.panel("a").vertices == _square_pair().pattern.panel("a").vertices
    assert back.pattern.seams[0].edge_a == 1
    gone = edits.delete_vertex(back, "a", 2)  # an end of the sewn edge 1
    assert gone.pattern.seams == () and len(gone.pattern.panel("a").vertices) == 3
    with pytest.raises(ValueError, match="at least three"):
        edits.delete_vertex(gone, "a", 0)


def test_symmetric_editing_moves_both_halves():
    tee = from_template("tee")
    p = edits.set_panel_properties(tee, "front", symmetric=True)
    front = p.pattern.panel("front")
    i = front.vertices.index((20.0, 62.0))  # a shoulder point
    moved = edits.move_vertex(p, "front", i, (22.0, 63.0)).pattern.panel("front")
    assert moved.vertices[i] == (22.0, 63.0) and (-22.0, 63.0) in moved.vertices
    alone = edits.move_vertex(tee, "front", i, (22.0, 63.0)).pattern.panel("front")
    assert (-20.0, 62.0) in alone.vertices  # not symmetric: the other side stays


def test_mirror_and_rotate_keep_seams_on_their_edges():
    tee = from_template("tee")
    lengths = {(s.panel_a, s.edge_a): tee.pattern.panel(s.panel_a).edge_length(s.edge_a) for s in tee.pattern.seams}
    m = edits.mirror_panel(tee, "left_sleeve_f")
    for s in m.pattern.seams:
        if s.panel_a == "left_sleeve_f":
            assert any(abs(m.pattern.panel(s.panel_a).edge_length(s.edge_a) - v) < 1e-6 for v in lengths.values())
    m.pattern.validate()
    r = edits.rotate_panel(tee, "back", 90)
    assert r.pattern.panel("back").rotation[2] == -90.0
    assert np.isclose(r.pattern.panel("back").edge_length(0), tee.pattern.panel("back").edge_length(0))


def test_seams_add_remove_flip_and_refuse_bad_ones():
    p = _square_pair()
    p = edits.add_seam(p, ("a", 3), ("b", 1))
    assert p.pattern.seams[-1] == Seam("a", 3, "b", 1, reverse=True)
    with pytest.raises(ValueError, match="sewn already"):
        edits.add_seam(p, ("a", 3), ("b", 0))
    with pytest.raises(ValueError, match="itself"):
        edits.add_seam(p, ("a", 0), ("a", 0))
    with pytest.raises(ValueError, match="edges 0..3"):
        edits.add_seam(p, ("a", 9), ("b", 0))
    assert edits.flip_seam(p, 1).pattern.seams[1].reverse is False
    assert len(edits.remove_seam(p, 0).pattern.seams) == 1


def test_panels_add_rename_remove():
    p = _square_pair()
    p = edits.add_panel(p, "c", [(100, 0), (110, 0), (105, 8)], offset=(100, 0))
    assert p.pattern.panel("c").vertices == ((0.0, 0.0), (10.0, 0.0), (5.0, 8.0)) and p.offsets["c"] == (100, 0)
    cw = edits.add_panel(_square_pair(), "d", [(0, 0), (5, 8), (10, 0)])  # drawn clockwise: stored counter-clockwise
    x, y = np.asarray(cw.pattern.panel("d").vertices).T
    assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    r = edits.rename_panel(p, "a", "front")
    assert r.pattern.seams[0].panel_a == "front" and "front" in r.offsets
    with pytest.raises(ValueError, match="exists already"):
        edits.rename_panel(r, "front", "b")
    gone = edits.remove_panel(r, "b")
    assert gone.pattern.seams == () and "b" not in gone.offsets


def test_sleeve_tool_changes_only_the_sleeves_and_keeps_other_edits():
    tee = from_template("tee")
    edited = edits.move_vertex(tee, "front", 0, (-28.0, 0.0))  # a hand edit the sleeve tool must keep
    shorter, changed = edits.edit_sleeves(edited, sleeve_length=16.0)
    assert sorted(changed) == sorted(n for n in tee.pattern.panel_names if "sleeve" in n)
    assert shorter.pattern.panel("front") == edited.pattern.panel("front")
    assert shorter.template.design.sleeve_length == 16.0
    wider, changed = edits.edit_sleeves(tee, sleeve_width=40.0)
    assert "front" in changed  # the armhole follows the sleeve
    with pytest.raises(ValueError, match="template"):
        edits.edit_sleeves(Project(templates.make("tee")), sleeve_length=10)
    with pytest.raises(ValueError, match="no sleeves"):
        edits.edit_sleeves(from_template("skirt"), sleeve_length=10)
    with pytest.raises(ValueError, match="out of range"):
        edits.edit_sleeves(tee, sleeve_length=500)


def test_fabric_side_follows_renames_and_saves(tmp_path):
    from app.model.project import load_project, save_project

    p = edits.set_panel_properties(from_template("skirt"), "back", wrong_side=True)
    assert p.wrong_side == {"back"}
    r = edits.rename_panel(p, "back", "rear")
    assert r.wrong_side == {"rear"}
    save_project(tmp_path / "s.dgs", r)
    assert load_project(tmp_path / "s.dgs").wrong_side == {"rear"}
    assert edits.remove_panel(r, "rear").wrong_side == frozenset()
    assert edits.set_panel_properties(r, "rear", wrong_side=False).wrong_side == frozenset()
