"""The design families: seeded samples that are valid patterns, rebuilt from their parameters, arranged on the
body where they belong, and (coarse cloth) draped plausibly by the physics."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from diffgi.garment.designs import FAMILIES, make, sample
from diffgi.garment.templates import Body


@pytest.mark.parametrize("family", FAMILIES)
def test_samples_are_valid_seeded_and_rebuilt_from_their_parameters(family):
    for seed in range(25):
        s = sample(family, seed)
        assert s.family == family
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problems = s.pattern.validate()
        assert all("tier" in p for p in problems), problems  # only a tier's gathers differ in length
        names = s.pattern.panel_names
        assert len(names) == len(set(names))
        params = json.loads(json.dumps(s.params()))  # plain JSON
        rebuilt = make(params["family"], Body(**params["body"]), params["parts"], params["waistband"],
                       params["perturbation"], params["seed"])
        assert rebuilt == s.pattern
    assert sample(family, 3).pattern == sample(family, 3).pattern
    assert sample(family, 3).pattern != sample(family, 4).pattern


def test_any_family_is_drawn_when_none_is_given():
    assert {sample(None, seed).family for seed in range(60)} == set(FAMILIES)


def test_collars_only_on_closed_necklines_that_hug_the_neck():
    from diffgi.garment.designs.families import COLLAR_NECKLINES

    collared = 0
    for seed in range(120):
        s = sample(("top", "dress", "outfit")[seed % 3], seed)
        if "collar" in s.parts:
            collared += 1
            assert s.parts["bodice"].neckline in COLLAR_NECKLINES and s.parts["bodice"].front != "opening"
    assert collared >= 5


def test_unknown_families_and_parts_are_refused():
    with pytest.raises(ValueError, match="unknown design family 'cape'"):
        make("cape")
    with pytest.raises(ValueError, match="unknown part 'belt'"):
        make("top", parts={"belt": {}})
    with pytest.raises(ValueError, match="unknown field"):
        make("skirt", parts={"skirt": {"colour": "red"}})


@pytest.mark.parametrize("family", FAMILIES)
def test_every_panel_is_arranged_where_it_belongs(family):
    from diffgi.garment import curves
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.layout import panel_positions

    for seed in range(6):
        s = sample(family, seed)
        arranged = auto_arrange(s.pattern, s.body).pattern
        for p in arranged.panels:
            ring = np.concatenate([curves.resample(p.edge_points(k), np.linspace(0.0, 1.0, 12))
                                   for k in range(len(p.edges))])  # along every edge, straight ones too
            xyz = panel_positions(p, ring, 1.0)  # cm
            centre = xyz.mean(axis=0)
            side = 1.0 if p.name.startswith("left") else -1.0
            if p.name.endswith("cuff_leg"):  # round its own leg, below the waist
                assert side * centre[0] > 2.0 and centre[1] < s.body.waist_height - 20, (family, seed, p.name, centre)
            elif "sleeve" in p.name or "cuff" in p.name:
                assert side * centre[0] > 10.0, (family, seed, p.name, centre)  # on its own arm
            if p.name == "collar":
                assert centre[1] > s.body.shoulder_height - 10.0, (family, seed, p.name, centre)
            if p.name.startswith("hood"):
                assert centre[1] > s.body.shoulder_height, (family, seed, p.name, centre)
            if p.name.endswith("back") and "sleeve" not in p.name:
                assert centre[2] < 0, (family, seed, p.name, centre)
            if p.name.endswith("front") and "sleeve" not in p.name:
                assert centre[2] > 0, (family, seed, p.name, centre)
            if "leg" in p.name:
                assert centre[1] < s.body.waist_height, (family, seed, p.name, centre)
            if p.name in ("front", "left_front", "right_front", "back"):  # bodices
                assert centre[1] > s.body.waist_height - 15.0, (family, seed, p.name, centre)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_sample_of_each_family_drapes_plausibly(family):
    """The data set's cloth (the default settings; a coarser mesh folds a flared hem sharply where the cloth does
    not)."""
    pytest.importorskip("newton")
    import os
    from pathlib import Path

    os.environ.setdefault("DIFFGI_WARP_CACHE", str(Path.home() / ".cache" / "diffgi" / "warp"))
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.body import mannequin
    from diffgi.garment.drape import DrapeSettings, drape
    from diffgi.garment.quality import plausibility

    s = sample(family, 0)
    body = mannequin(s.body)
    result = drape(auto_arrange(s.pattern, s.body).pattern, body, DrapeSettings(settle_frames=60))
    report = plausibility(result.to_uvmesh(), body, result.seam_gap)
    assert report.plausible, (s.params()["parts"], report.problems)
    assert np.isfinite(result.verts_v3).all()


def test_a_sampled_half_circle_skirt_has_a_waistband():
    found = 0
    for seed in range(200):
        s = sample(("skirt", "outfit")[seed % 2], seed)
        if "skirt" in s.parts and s.parts["skirt"].kind == "half_circle":
            found += 1
            assert s.waistband >= 3.0 and "waistband" in s.pattern.panel_names, seed
    assert found >= 5
