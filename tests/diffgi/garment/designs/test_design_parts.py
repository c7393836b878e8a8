"""The design space's components: skirts, bodices, sleeves, trousers, hoods, bands, perturbation (cm)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from diffgi.garment.designs import make
from diffgi.garment.designs.bottoms import TrouserDesign, cut_hem, trouser_garment
from diffgi.garment.designs.outline import Garment, Outline
from diffgi.garment.designs.perturb import free_edges, perturbed
from diffgi.garment.designs.skirts import KINDS, SkirtDesign, add_skirt
from diffgi.garment.designs.tops import NECKLINES, BodiceDesign, SleeveDesign, add_bodice
from diffgi.garment.pattern import Edge
from diffgi.garment.templates import Body


def _valid(pattern) -> list[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pattern.validate()


def _area(panel) -> float:
    xy = panel.outline()
    return 0.5 * float(np.dot(xy[:, 0], np.roll(xy[:, 1], -1)) - np.dot(np.roll(xy[:, 0], -1), xy[:, 1]))


@pytest.mark.parametrize("kind", KINDS)
def test_every_skirt_kind_is_a_valid_pattern_whose_seams_match(kind):
    g = Garment("skirt")
    waists = add_skirt(g, Body(), SkirtDesign(kind=kind, length=60.0))
    pattern = g.pattern()
    problems = _valid(pattern)
    if kind == "tiered":  # a tier gathers onto the one above: only those seams differ
        assert problems and all("tier" in p for p in problems)
    else:
        assert problems == []
    waist = sum(g.outlines[p].panel().edge_length(g.edge(p, e)) for p, e in waists)
    if kind in ("circle", "half_circle"):
        assert waist == pytest.approx(Body().waist + 4.0, rel=0.02)  # the inner arc is the waist
    else:
        assert waist == pytest.approx(Body().waist + 4.0, abs=1.0)
    assert all(_area(p) > 0 for p in pattern.panels)  # counter-clockwise, seen from outside


def test_circle_and_half_circle_skirts_are_rings_round_the_waist():
    def hem(kind):
        g = Garment("s")
        add_skirt(g, Body(), SkirtDesign(kind=kind, length=50.0))
        return g.outlines["front"].panel().edge_length(g.edge("front", "hem"))

    r_in = (Body().waist + 4.0) / 2 / np.pi
    assert hem("circle") == pytest.approx(np.pi * (r_in + 50.0), rel=0.01)  # half of the full circle's hem
    # a quarter ring per half: twice the inner radius for the same waist
    assert hem("half_circle") == pytest.approx(np.pi / 2 * (2 * r_in + 50.0), rel=0.01)


def test_godets_fill_the_side_openings():
    g = Garment("s")
    add_skirt(g, Body(), SkirtDesign(kind="godet", length=60.0, godet=0.4, godet_width=24.0))
    pattern = g.pattern()
    assert {"skirt_godet_left", "skirt_godet_right"} <= set(pattern.panel_names)
    sewn = [s for s in pattern.seams if "godet" in s.panel_b]
    assert len(sewn) == 4 and _valid(pattern) == []


@pytest.mark.parametrize("neckline", NECKLINES)
def test_necklines_are_as_deep_as_designed(neckline):
    b = BodiceDesign(neckline=neckline, neck_depth=12.0, neck_width=20.0)
    g = Garment("top")
    add_bodice(g, Body(), b)
    front = g.outlines["front"].panel()
    neck = front.edge_points(g.edge("front", "neck"), 0.5)
    depth = 66.0 - neck[:, 1].min()
    assert depth == pytest.approx(12.0, abs=0.3)
    if neckline == "square":
        assert np.ptp(neck[neck[:, 1] < 66.0 - 11.9, 0]) > 15.0  # a flat bottom
    assert _valid(g.pattern()) == []


@pytest.mark.parametrize("front", ["opening", "centre_seam"])
def test_a_split_front_is_the_whole_front_in_two_halves(front):
    whole, split = Garment("a"), Garment("b")
    add_bodice(whole, Body(), BodiceDesign())
    edges = add_bodice(split, Body(), BodiceDesign(front=front))
    halves = [split.outlines[n].panel() for n in ("left_front", "right_front")]
    assert sum(_area(p) for p in halves) == pytest.approx(_area(whole.outlines["front"].panel()), rel=0.01)
    centre = [s for s in split.seams if s.panel_a == "left_front" and s.panel_b == "right_front"]
    assert len(centre) == (1 if front == "centre_seam" else 0)
    assert [p for p, _ in edges["neck_front"]] == ["left_front", "right_front"]


def test_darts_take_in_the_hem_and_are_sewn_shut():
    g = Garment("top")
    add_bodice(g, Body(), BodiceDesign(fitted=True, darts=3.0))
    darts = [s for s in g.seams if s.panel_a == s.panel_b == "front"]
    assert len(darts) == 2
    pattern = g.pattern()
    assert _valid(pattern) == []
    front = pattern.panel("front")
    lengths = [front.edge_length(s.edge_a) for s in pattern.seams if s.panel_a == s.panel_b]
    assert all(L > 5.0 for L in lengths)


def _cuff_edge(sleeve) -> int:
    """A sleeve half's cuff: the edge furthest from the shoulder (``x = 0``)."""
    return int(np.argmax([sleeve.edge_points(k, 0.5)[:, 0].mean() for k in range(len(sleeve.edges))]))


def test_sleeves_fit_their_armholes_and_flare_only_when_asked():
    for flare in (False, True):
        p = make("top", parts={"sleeves": SleeveDesign(kind="long", length=50.0, cuff_width=50.0, flare=flare)})
        assert _valid(p) == []
        sleeve = p.panel("left_sleeve_f")
        v = np.asarray(sleeve.vertices)
        under = np.abs(v[v[:, 0] < 0.5 * v[:, 0].max(), 1]).max()  # the half-width at the cap's corner
        assert (sleeve.edge_length(_cuff_edge(sleeve)) > under) == flare  # wider at the cuff only when flared
    none = make("top", parts={"sleeves": SleeveDesign(kind="none")})
    assert not any("sleeve" in n for n in none.panel_names)


def test_a_cuff_band_closes_round_the_sleeve_hem():
    p = make("top", parts={"sleeves": SleeveDesign(kind="long", length=50.0, cuff=6.0)})
    assert {"left_cuff", "right_cuff"} <= set(p.panel_names) and _valid(p) == []
    cuff = p.panel("left_cuff")
    hems = sum(p.panel(n).edge_length(_cuff_edge(p.panel(n))) for n in ("left_sleeve_f", "left_sleeve_b"))
    assert max(cuff.edge_length(k) for k in range(4)) == pytest.approx(hems, rel=1e-6)
    assert any(s.panel_a == s.panel_b == "left_cuff" for s in p.seams)


@pytest.mark.parametrize("front", ["whole", "centre_seam", "opening"])
def test_a_collar_goes_round_the_neckline_open_only_at_an_open_front(front):
    from diffgi.garment.designs.tops import CollarDesign

    p = make("top", parts={"bodice": BodiceDesign(front=front), "collar": CollarDesign(5.0)})
    assert _valid(p) == []
    collar = p.panel("collar")
    sewn = [s for s in p.seams if s.panel_a == "collar" and s.panel_b != "collar"]
    neck = sum(p.panel(s.panel_b).edge_length(s.edge_b) for s in sewn)
    assert max(collar.edge_length(k) for k in range(4)) == pytest.approx(neck, rel=1e-6)
    assert {s.panel_b for s in sewn} == ({"front", "back"} if front == "whole" else {"left_front", "right_front",
                                                                                     "back"})
    closed = any(s.panel_a == s.panel_b == "collar" for s in p.seams)
    assert closed == (front != "opening")


def test_cutting_a_hem_keeps_the_edges_on_their_curves():
    o = Outline("leg")
    o.add((-10.0, 0.0), "hem").add((10.0, 0.0), "side", Edge("quadratic", ((16.0, 50.0),))).add(
        (12.0, 100.0), "top").add((-12.0, 100.0), "inner")
    before = o.panel()
    curve = before.edge_points(1, 0.2)
    cut_hem(o, 40.0)
    after = o.panel()
    assert all(abs(v[1] - 40.0) < 1e-9 for v in after.vertices[:2])
    pts = after.edge_points(1, 0.5)
    d = np.min(np.linalg.norm(pts[:, None] - curve[None], axis=2), axis=1)
    assert d.max() < 0.3  # the kept part of the side lies on the old side
    assert after.edge_length(1) < before.edge_length(1)


def test_shorts_are_shorter_trousers_that_still_cover_the_crotch():
    full = trouser_garment(Body(), TrouserDesign(length=1.0)).pattern()
    shorts = trouser_garment(Body(), TrouserDesign(length=0.35)).pattern()
    h = lambda p: np.ptp(p.panel("left_leg_front").outline()[:, 1])  # noqa: E731
    assert h(shorts) < 0.5 * h(full)
    assert h(shorts) >= Body().waist_height - Body().inseam + 6.0 - 0.1
    assert _valid(shorts) == []


def test_perturbation_bows_free_edges_only_and_is_seeded():
    p = make("skirt")
    q = perturbed(p, np.random.default_rng(4), 0.08)
    assert q == perturbed(p, np.random.default_rng(4), 0.08)
    free = free_edges(p)
    changed = {(a.name, k) for a, b in zip(p.panels, q.panels, strict=True) for k in range(len(a.edges))
               if a.edges[k] != b.edges[k]}
    assert changed and changed <= free
    for s in p.seams:
        assert q.panel(s.panel_a).edge_length(s.edge_a) == pytest.approx(p.panel(s.panel_a).edge_length(s.edge_a))


def _width_at(panel, y: float) -> float:
    """The panel's width (cm) across height ``y``."""
    from shapely.geometry import LineString, Polygon

    cut = Polygon(panel.outline(0.5)).intersection(LineString([(-200.0, y), (200.0, y)]))
    return float(cut.length)


def test_flared_trousers_narrow_to_the_knee_and_widen_to_the_hem():
    from diffgi.garment.designs.bottoms import KNEE_HEIGHT

    body = Body()
    flared = trouser_garment(body, TrouserDesign(fit="flared", hem=62.0, knee=42.0)).pattern()
    straight = trouser_garment(body, TrouserDesign(fit="straight", hem=44.0)).pattern()
    assert _valid(flared) == []
    knee = KNEE_HEIGHT * body.inseam - 3.0
    for name in ("left_leg_front", "right_leg_back"):
        leg = flared.panel(name)
        lo = leg.outline()[:, 1].min()
        assert _width_at(leg, knee) == pytest.approx(42.0 / 2, abs=0.5)  # the knee as designed
        assert _width_at(leg, lo + 0.5) == pytest.approx(62.0 / 2, abs=1.0)  # the hem as designed
        assert _width_at(leg, knee + 20) > _width_at(leg, knee)  # above the knee the leg widens to the thigh
        plain = straight.panel(name)
        assert _width_at(plain, lo + 0.5) < _width_at(plain, knee)  # a straight leg tapers all the way
    from diffgi.garment.designs.bottoms import FLARED_HEM_LIFT_CM

    lowest = lambda p: min(p.panel(n).outline()[:, 1].min() for n in ("left_leg_front", "left_leg_back"))  # noqa: E731
    assert lowest(flared) == pytest.approx(lowest(straight) + FLARED_HEM_LIFT_CM, abs=0.05)  # clear of the floor
    for s in flared.seams:  # the flared seams still meet their partners' length
        assert flared.panel(s.panel_a).edge_length(s.edge_a) * (s.range_a[1] - s.range_a[0]) == pytest.approx(
            flared.panel(s.panel_b).edge_length(s.edge_b) * (s.range_b[1] - s.range_b[0]), rel=0.02)


def test_trouser_cuffs_close_round_the_leg_hems_and_start_at_them():
    from diffgi.garment import curves
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.designs.outline import lowest_edge, of_pattern
    from diffgi.garment.layout import panel_positions

    body = Body()
    for length in (1.0, 0.65, 0.4):
        p = trouser_garment(body, TrouserDesign(length=length, cuff=5.0)).pattern()
        assert {"left_cuff_leg", "right_cuff_leg"} <= set(p.panel_names) and _valid(p) == []
        g = of_pattern(p)
        hems = sum(p.panel(n).edge_length(g.edge(n, lowest_edge(g.outlines[n]))) for n in ("left_leg_front",
                                                                                          "left_leg_back"))
        assert max(p.panel("left_cuff_leg").edge_length(k) for k in range(4)) == pytest.approx(hems, rel=1e-6)
        arranged = auto_arrange(p, body).pattern
        for side, sign in (("left", 1.0), ("right", -1.0)):
            leg = arranged.panel(f"{side}_leg_front")
            hem_y = panel_positions(leg, leg.outline(), 1.0)[:, 1].min()
            cuff = arranged.panel(f"{side}_cuff_leg")
            ring = np.concatenate([curves.resample(cuff.edge_points(k), np.linspace(0.0, 1.0, 30)) for k in range(4)])
            centre = panel_positions(cuff, ring, 1.0).mean(axis=0)
            assert sign * centre[0] > 2.0, (length, side, centre)  # round its own leg
            assert abs(centre[1] - hem_y) < 15.0, (length, side, centre, hem_y)  # at the hem, not the wrist


def test_an_outfit_is_a_cropped_top_over_a_separate_skirt_or_trousers():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from diffgi.garment.designs import sample
    from diffgi.garment.designs.tops import bodice_length

    kinds = set()
    for seed in range(12):
        s = sample("outfit", seed)
        names = s.pattern.panel_names
        ij = np.array([(names.index(x.panel_a), names.index(x.panel_b)) for x in s.pattern.seams])
        graph = coo_matrix((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(len(names), len(names)))
        assert connected_components(graph, directed=False)[0] == 2, (seed, names)  # two garments
        kinds.add("skirt" if "skirt" in s.parts else "trousers")
        assert bodice_length(s.body, s.parts["bodice"]) < bodice_length(s.body, BodiceDesign(length=None)) - 0.9
    assert kinds == {"skirt", "trousers"}


def _band_ring_breaks(p, band: str) -> list[str]:
    """Where the ring a band is sewn round breaks: consecutive sewn edges whose meeting corners (the partner's point
    at the end of one seam's range on the band and at the start of the next) are neither one point nor sewn
    together by another seam (a twisted band)."""
    from diffgi.garment import curves

    def at(panel, edge, t):
        return tuple(np.round(curves.resample(p.panel(panel).edge_points(edge, 0.2), np.array([t]))[0], 3))

    def partner(s, ta):
        u = (ta - s.range_a[0]) / (s.range_a[1] - s.range_a[0])
        tb = s.range_b[0] + ((1.0 - u) if s.reverse else u) * (s.range_b[1] - s.range_b[0])
        return s.panel_b, at(s.panel_b, s.edge_b, tb)

    joined = set()
    for s in p.seams:
        for ta, tb in (((0.0, 1.0) if s.reverse else (0.0, 0.0)), ((1.0, 0.0) if s.reverse else (1.0, 1.0))):
            a, b = (s.panel_a, at(s.panel_a, s.edge_a, ta)), (s.panel_b, at(s.panel_b, s.edge_b, tb))
            joined |= {(a, b), (b, a)}
    sewn = sorted((s for s in p.seams if s.panel_a == band and s.panel_b != band), key=lambda s: s.range_a[0])
    breaks = []
    for s, t in zip(sewn, sewn[1:], strict=False):
        end, start = partner(s, s.range_a[1]), partner(t, t.range_a[0])
        if end != start and (end, start) not in joined:
            breaks.append(f"{s.panel_b} -> {t.panel_b}")
    return breaks


def test_bands_run_round_their_edges_as_one_ring_not_twisted():
    from diffgi.garment.designs.tops import CollarDesign

    cases = [make("top", parts={"sleeves": SleeveDesign(kind="long", length=50.0, cuff=6.0)}),
             make("top", parts={"collar": CollarDesign(5.0)}),
             make("top", parts={"bodice": BodiceDesign(front="opening"), "collar": CollarDesign(5.0)}),
             make("skirt", waistband=4.0),
             make("trousers", parts={"trousers": TrouserDesign(cuff=5.0)}, waistband=4.0)]
    checked = 0
    for p in cases:
        for band in (n for n in p.panel_names if n.endswith(("cuff", "cuff_leg", "collar", "waistband"))):
            assert _band_ring_breaks(p, band) == [], (p.name, band)
            checked += 1
    assert checked == 8
