"""A dataset's family ranges: grown, added to, read from manifests made before ranges."""

from __future__ import annotations

import pytest

from training import family_ranges


def test_family_ranges_grow_and_read_old_manifests():
    grow = family_ranges.grown_ranges
    six = family_ranges.FIRST_FAMILIES
    first = grow(None, 10, (), six)
    assert first == [{"start": 0, "stop": 10, "families": list(six)}]
    was = {"ranges": first, "n": 10}
    assert grow(was, 6, (), six) == first  # resuming a shorter run changes nothing
    assert grow(was, 20, (), six) == [{"start": 0, "stop": 20, "families": list(six)}]  # the same: grown
    added = grow(was, 15, ("top",), six + ("top",))
    assert added[1] == {"start": 10, "stop": 15, "families": ["top"]}
    assert family_ranges.families_of(added, 9) == six and family_ranges.families_of(added, 12) == ("top",)
    assert family_ranges.families_of(added, 99) == ("top",)
    with pytest.raises(ValueError, match="to add families"):
        grow(was, 10, ("top",), six)
    # a manifest from before ranges: "families": [] was the design space's six families then
    assert family_ranges.family_ranges({"sampler": "designs", "n": 338, "families": []}) == \
        [{"start": 0, "stop": 338, "families": list(six)}]
    assert family_ranges.family_ranges({"n": 5})[0]["families"] == []  # the templates sampler: no families
