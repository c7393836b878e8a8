"""Auto-arrangement: what each panel is, and a start for every panel with its seams facing each other."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from helpers import REPO

from diffgi.garment import templates as T
from diffgi.garment.arrange.auto import auto_arrange, body_points
from diffgi.garment.arrange.roles import name_tokens, panel_roles
from diffgi.garment.layout import panel_positions
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam

FIXTURES = REPO.parent / "shared" / "fixtures" / "garmentcode"


@pytest.mark.parametrize("name, tokens", [
    ("left_sleeve_f", ["left", "sleeve", "f"]), ("RightFrontTorso", ["right", "front", "torso"]),
    ("right_ftorso", ["right", "f", "torso"]), ("SLV-BK-L", ["slv", "bk", "l"]), ("Back Yoke 2", ["back", "yoke"]),
])
def test_names_split_as_pattern_makers_write_them(name, tokens):
    assert name_tokens(name) == tokens


def test_the_templates_roles():
    roles = {f: panel_roles(T.make(f)) for f in T.FAMILIES}
    assert {n: (r.part, r.face, r.side) for n, r in roles["tee"].items()} == {
        "front": ("bodice", "front", ""), "back": ("bodice", "back", ""),
        "left_sleeve_f": ("sleeve", "front", "left"), "left_sleeve_b": ("sleeve", "back", "left"),
        "right_sleeve_f": ("sleeve", "front", "right"), "right_sleeve_b": ("sleeve", "back", "right")}
    assert [r.part for r in roles["skirt"].values()] == ["skirt", "skirt"]
    assert [r.part for r in roles["trousers"].values()] == ["leg"] * 4
    assert [r.part for r in roles["dress"].values()] == ["bodice", "bodice", "skirt", "skirt"]


def _rect(name: str, w: float, h: float) -> Panel:
    return Panel(name, ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h)), (Edge(),) * 4)


def test_unnamed_pieces_are_told_apart_by_their_seams():
    tube = Pattern("tube", (_rect("panel 1", 50, 60), _rect("panel 2", 50, 60)),
                   (Seam("panel 1", 1, "panel 2", 3), Seam("panel 1", 3, "panel 2", 1)))
    assert [(r.part, r.face) for r in panel_roles(tube).values()] == [("skirt", "front"), ("skirt", "back")]
    top = Panel("a", ((0.0, 0.0), (60, 0.0), (60, 70), (40, 70), (20, 70), (0.0, 70)), (Edge(),) * 6)
    poncho = Pattern("poncho", (top, replace(top, name="b")),
                     (Seam("a", 2, "b", 4), Seam("a", 4, "b", 2)))  # sewn along the top only: shoulders
    assert [(r.part, r.face) for r in panel_roles(poncho).values()] == [("bodice", "front"), ("bodice", "back")]


def _placed_centroids(pattern: Pattern) -> dict[str, np.ndarray]:
    """The centre of each placed panel's 3D bounding box (cm)."""
    out = {}
    for p in pattern.panels:
        xyz = panel_positions(p, p.outline(), 1.0)
        out[p.name] = 0.5 * (xyz.min(axis=0) + xyz.max(axis=0))
    return out


@pytest.mark.parametrize("family", T.FAMILIES)
def test_templates_without_their_placements_go_where_they_belong(family):
    body = T.Body()
    a = auto_arrange(T.make(family, body), body, reset=True)
    c = _placed_centroids(a.pattern)
    pts = body_points(body)
    waist, shoulder = pts["front_waist"].position[1], pts["left_shoulder"].centre[1]
    for name, r in a.roles.items():
        if r.face == "front":
            assert c[name][2] > 0, name
        if r.face == "back":
            assert c[name][2] < 0, name
        if r.side == "left":
            assert c[name][0] > 0, name
        if r.side == "right":
            assert c[name][0] < 0, name
        if r.part == "bodice":
            assert c[name][1] > waist - 10, name
        if r.part in ("skirt", "leg"):
            assert c[name][1] < waist, name
        if r.part == "sleeve":
            assert c[name][1] > shoulder - 40 and abs(c[name][0]) > 20, name
    assert a.seam_distance.max() < 45.0  # cm: every seam starts at most across the hips (an inseam) from its mate


def test_placements_in_the_file_are_kept_unless_reset():
    tee = T.make("tee")
    assert auto_arrange(tee).pattern == tee
    assert auto_arrange(tee, reset=True).pattern != tee


def test_a_back_drawn_from_the_front_is_turned_by_its_seams():
    """GarmentCode draws backs as seen through the front; the arrangement finds that from the seams alone."""
    from diffgi.garment.io import read_any

    if not FIXTURES.is_dir():
        pytest.skip("../shared/fixtures is absent")
    pattern = read_any(FIXTURES / "shirt_mean_specification.json").pattern
    a = auto_arrange(pattern, reset=True)
    for p in a.pattern.panels:
        if "torso" in p.name:  # GarmentCode's own placement turns no torso piece: neither does ours
            assert np.allclose(p.rotation, 0.0, atol=1e-6), p.name
            assert (p.wrap.radius < 0) == ("btorso" in p.name), p.name


def test_twelve_panels_arrange_fast():
    """A 12-panel pattern (tee + trousers + dress skirt pieces, renamed apart); timing printed, not asserted."""
    tee, trousers = T.make("tee"), T.make("trousers")
    panels = tee.panels + tuple(replace(p, name=f"pant_{p.name}") for p in trousers.panels) + T.make("skirt").panels[:2]
    panels = panels[:6] + panels[6:10] + tuple(replace(p, name=f"skirt_{p.name}") for p in panels[10:])
    seams = tee.seams + tuple(replace(s, panel_a=f"pant_{s.panel_a}", panel_b=f"pant_{s.panel_b}")
                              for s in trousers.seams)
    pattern = Pattern("twelve", panels, seams)
    body_points(T.Body())
    t = time.perf_counter()
    a = auto_arrange(pattern, reset=True)
    print(f"12 panels arranged in {(time.perf_counter() - t) * 1e3:.0f} ms")
    assert len(a.pattern.panels) == 12 and all(p.wrap is not None for p in a.pattern.panels)


def test_an_empty_pattern_is_refused():
    with pytest.raises(ValueError, match="no panels"):
        auto_arrange(Pattern("empty", (), ()))


@pytest.mark.parametrize("family", ["skirt", "dress"])
def test_skirt_tiers_hang_one_below_the_other_upright(family):
    """A lower tier is larger than the one above it: placed first, it took the waist; turned over, its waist sat at
    the hem above as closely as hung in its place. Both started tiers inside each other (a bunched hem)."""
    from diffgi.garment import curves
    from diffgi.garment.designs import make
    from diffgi.garment.designs.skirts import SkirtDesign

    body = T.Body()
    skirt = SkirtDesign(kind="tiered", length=66.0, tiers=3, gather=1.2, flare=1.1)
    a = auto_arrange(make(family, body, {"skirt": skirt}), body, reset=True).pattern
    tops = []
    for tier in ("skirt_front", "skirt_tier2_front", "skirt_tier3_front"):
        p = a.panel(tier)
        ring = np.concatenate([curves.resample(p.edge_points(k), np.linspace(0.0, 1.0, 10)) for k in range(4)])
        y = panel_positions(p, ring, 1.0)[:, 1]
        tops.append(y.max())
        low, high = panel_positions(p, np.array([[0.0, 0.0], [0.0, 10.0]]), 1.0)[:, 1]
        assert high > low, tier  # upright: its own up is up
    assert tops[0] > tops[1] + 15 > tops[2] + 30, tops  # each tier starts about a tier's length below the last


def test_a_circle_skirts_pieces_start_on_a_cone_round_the_waist():
    """A ring sector wrapped on a cylinder starts as a spiral whose sides cross at the hips; on a cone it hangs
    from the waist: its waist a circle about the body's axis, its hem wider and lower."""
    from diffgi.garment import curves
    from diffgi.garment.designs import make
    from diffgi.garment.designs.outline import of_pattern
    from diffgi.garment.designs.skirts import SkirtDesign

    body = T.Body()
    skirt = make("skirt", body, {"skirt": SkirtDesign(kind="half_circle", length=60.0)})
    a = auto_arrange(skirt, body, reset=True)
    pts = body_points(body)
    g = of_pattern(skirt)
    for name in ("skirt_front", "skirt_back"):
        p = a.pattern.panel(name)
        assert p.wrap is not None and 0.3 < p.wrap.cone < 1.0, name
        waist_edge = g.outlines[name].names.index("e2")  # the ring's inner arc (hem, side, waist, side)
        waist = panel_positions(p, curves.resample(p.edge_points(waist_edge), np.linspace(0, 1, 40)), 1.0)
        hem = panel_positions(p, curves.resample(p.edge_points(0), np.linspace(0, 1, 40)), 1.0)
        axis = pts["front_waist"].centre
        r_waist = np.linalg.norm((waist - axis)[:, [0, 2]], axis=1)
        r_hem = np.linalg.norm((hem - axis)[:, [0, 2]], axis=1)
        assert np.ptp(waist[:, 1]) < 0.5 and abs(waist[:, 1].mean() - pts["front_waist"].position[1]) < 2.0
        assert np.ptp(r_waist) < 2.0 and r_waist.mean() == pytest.approx(pts["front_waist"].radius, abs=2.0)
        assert r_hem.min() > r_waist.max() + 20 and hem[:, 1].max() < waist[:, 1].min() - 30
    straight = auto_arrange(make("skirt", body, {"skirt": SkirtDesign(kind="straight")}), body, reset=True)
    assert all(p.wrap.cone == 0.0 for p in straight.pattern.panels)  # a straight waist: a cylinder, as before
