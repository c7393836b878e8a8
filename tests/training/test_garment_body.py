"""The body a dataset garment was draped on, read from its manifest entry, and the mannequins kept by body."""

from __future__ import annotations

import dataclasses

import pytest

import diffgi.garment.body as body_module
from diffgi.garment.templates import Body
from training.garment_body import BodyMeshes, recorded_body


def test_the_recorded_body_comes_from_the_design_and_none_without_one():
    body = Body(height=181.0, arm_angle=30.0)
    entry = {"index": 3, "design": {"body": dataclasses.asdict(body), "parts": {}}}
    assert recorded_body(entry) == body
    assert recorded_body({"index": 4}) is None and recorded_body({"design": {"parts": {}}}) is None
    with pytest.raises(ValueError, match="garment 5: its recorded body"):
        recorded_body({"index": 5, "design": {"body": {"height": 170.0, "tail": 3.0}}})


def test_mannequins_are_built_once_per_body_and_the_oldest_leaves(monkeypatch):
    built = []
    monkeypatch.setattr(body_module, "mannequin", lambda body: built.append(body) or object())
    meshes = BodyMeshes(size=2)
    a, b, c = Body(height=160.0), Body(height=170.0), Body(height=180.0)
    first = meshes(a)
    assert meshes(a) is first and built == [a]
    meshes(b), meshes(c)  # a leaves
    assert built == [a, b, c]
    assert meshes(a) is not first and built == [a, b, c, a]
