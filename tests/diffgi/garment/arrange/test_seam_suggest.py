"""Seam suggestions for patterns without seams: the seams a pattern maker would sew, found again."""

from __future__ import annotations

from dataclasses import replace

import garment_builders as G
import pytest

from diffgi.garment import templates as T
from diffgi.garment.arrange.seam_suggest import LENGTH_TOLERANCE, suggest_seams


def _key(s):
    return frozenset([(s.panel_a, s.edge_a), (s.panel_b, s.edge_b)])


def _bare(pattern):
    """The pattern as a CAD file gives it: no seams, no placements."""
    return replace(pattern, seams=(), panels=tuple(replace(p, translation=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0))
                                                   for p in pattern.panels))


@pytest.mark.parametrize("pattern", [T.make("dress"), T.make("skirt"), G.tube_skirt(), G.poncho()],
                         ids=["dress", "skirt", "tube skirt", "poncho"])
def test_the_seams_of_simple_garments_are_found_again(pattern):
    truth = {_key(s): s for s in pattern.seams}
    got = suggest_seams(_bare(pattern))
    found = {_key(s.seam): s.seam for s in got}
    assert truth.keys() <= found.keys()
    for k, s in truth.items():  # sewn the right way round
        g = found[k]
        assert g.reverse == s.reverse if g.panel_a == s.panel_a else True
    for s in got:
        a, b = pattern.panel(s.seam.panel_a), pattern.panel(s.seam.panel_b)
        la, lb = a.edge_length(s.seam.edge_a), b.edge_length(s.seam.edge_b)
        assert abs(la - lb) <= max(LENGTH_TOLERANCE * max(la, lb), 1.0) and 0 < s.score <= 1 and s.reason


def test_sewn_edges_are_not_suggested_again():
    dress = T.make("dress")
    kept = replace(_bare(dress), seams=dress.seams[:4])
    got = suggest_seams(kept)
    sewn = {(s.panel_a, s.edge_a) for s in kept.seams} | {(s.panel_b, s.edge_b) for s in kept.seams}
    assert not any((s.seam.panel_a, s.seam.edge_a) in sewn or (s.seam.panel_b, s.seam.edge_b) in sewn for s in got)
    assert {_key(s.seam) for s in got} >= {_key(s) for s in dress.seams[4:]}
    assert len(suggest_seams(kept, max_suggestions=2)) == 2
