"""A garment of a family by way of its sewing pattern: a seeded design, arranged and draped (a tiny random drape
model), judged, with tries."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from diffgi.garment_regions import GarmentRegions
from diffgi.label_by_pattern import design_families, design_for, garment_by_pattern
from diffgi.models.unet import unet_from_preset
from diffgi.models.vae import DiffGIVAE
from diffgi.pipeline import DrapePipeline, PipelineConfig


@pytest.fixture(scope="module")
def drape() -> DrapePipeline:
    torch.manual_seed(0)
    return DrapePipeline(DiffGIVAE("tiny"), unet_from_preset("UNet-Test"), PipelineConfig("occupancy", steps=1))


def test_a_design_of_each_family_is_seeded_and_placed():
    assert {"dress", "hoodie", "jumpsuit", "skirt", "top", "trousers"} <= set(design_families())
    a, b = design_for("hoodie", 3), design_for("hoodie", 3)
    assert a == b and any(p.name.startswith("hood") for p in a.panels)
    assert design_for("hoodie", 4) != a
    assert all(any(p.translation) or any(p.rotation) for p in a.panels)  # every panel has its place on the body
    with pytest.raises(ValueError, match="no designs of family 'coat'; choose one of top, hoodie"):
        design_for("coat")


def test_garment_by_pattern_drapes_the_design_and_keeps_the_first_whole_one(drape, monkeypatch):
    made = garment_by_pattern(drape, "skirt", seed=3)
    assert made.pattern == design_for("skirt", 3) and made.seed == 3 and made.family == "skirt"
    assert made.result.garment_class == "skirt" and made.result.gi.meta.source == "pattern:skirt (design 3)"
    assert set(made.result.mesh.group_names) == {p.name for p in made.pattern.panels}
    again = garment_by_pattern(drape, "skirt", seed=3)
    assert np.array_equal(made.result.mesh.verts_v3, again.result.mesh.verts_v3)
    far = GarmentRegions.build([("skirt", np.full((10, 3), 50.0))])  # a skirt's cloth 50 m away: none fits
    none = garment_by_pattern(drape, "skirt", seed=3, tries=2, regions=far)
    assert none.seed == 3 and none.result.timings["tries"] == 2.0
    assert none.result.gi.meta.source == "pattern:skirt (design 3, none of 2 whole)"
    import diffgi.free_pipelines as free

    calls = []
    monkeypatch.setattr(free, "garment_faults", lambda result, regions=None: calls.append(1) or
                        (["tangled"] if len(calls) == 1 else []))
    second = garment_by_pattern(drape, "skirt", seed=3, tries=3, regions=far)
    assert second.seed == 4 and second.result.timings["tries"] == 2.0
    assert second.result.gi.meta.source == "pattern:skirt (design 4, try 2 of 3)"
    with pytest.raises(ValueError, match="tries must be at least 1"):
        garment_by_pattern(drape, "skirt", tries=0)
