"""The pinned geometry libraries make what they made when ``constraints.txt`` was written (``tests/fingerprints.py``).

A failure here means a library's output changed under the project: its version drifted from the pin, or the pin moved
without the fingerprints (and what depends on them: the shipped mannequin, the training data) being remade.
"""

from __future__ import annotations

import json

import pytest
from fingerprints import FINGERPRINTS, RECORD, differences, pinned_versions, versions

RECORDED = json.loads(RECORD.read_text())


def test_every_fingerprinted_library_is_pinned_and_recorded():
    pins = pinned_versions()
    assert set(RECORDED) == set(FINGERPRINTS)
    for name, (dists, _) in FINGERPRINTS.items():
        for d in dists:
            assert d.lower() in pins, f"constraints.txt pins no version of {d}"
            assert RECORDED[name]["versions"][d] == pins[d.lower()], (
                f"{name}'s fingerprint was recorded with {d} {RECORDED[name]['versions'][d]}, but constraints.txt pins "
                f"{pins[d.lower()]}: run `python tests/fingerprints.py --write` under the pinned versions")


@pytest.mark.parametrize("name", list(FINGERPRINTS))
def test_the_pinned_library_makes_what_it_made(name):
    dists, make = FINGERPRINTS[name]
    if name == "newton":
        pytest.importorskip("newton")
    changed = differences(RECORDED[name]["summary"], make())
    assert not changed, (f"{name} output changed ({'; '.join(changed)}) with {versions(dists)}; install with "
                         "`-c constraints.txt`, or after a deliberate re-pin remake what depends on it and run "
                         "`python tests/fingerprints.py --write`")


def test_a_changed_output_is_told_apart_from_noise():
    import numpy as np
    from fingerprints import summary

    rng = np.random.default_rng(0)
    faces, verts = rng.integers(0, 100, (50, 3)), rng.normal(size=(40, 3))
    base = summary(faces=faces, verts=verts, length=1.5)
    assert differences(base, summary(faces=faces, verts=verts + 1e-9, length=1.5 + 1e-9)) == []
    flipped = faces.copy()
    flipped[3] = flipped[3, [0, 2, 1]]
    assert differences(base, summary(faces=flipped, verts=verts, length=1.5)) == ["faces: integer values changed"]
    assert differences(base, summary(faces=faces[:-1], verts=verts, length=1.5)) == ["faces: shape [50, 3] -> [49, 3]"]
    moved = verts.copy()
    moved[17, 1] += 1e-3
    assert differences(base, summary(faces=faces, verts=moved, length=1.5))[0].startswith("verts: ")
    assert differences(base, summary(faces=faces, verts=verts, length=1.6)) == ["length: 1.5 -> 1.6"]
