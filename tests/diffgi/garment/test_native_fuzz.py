"""Malformed native pattern files: the reader returns a bounded, valid pattern or raises the project's own errors
(ValueError, FileNotFoundError, OSError) naming the file, never a library's exception, and refuses sizes that
would make sampling the outlines explode."""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from json_mutation import mutate_json, mutation_ops, setter

from diffgi.garment.io.native import (
    LIMIT_CM,
    MAX_SAMPLES,
    RADIUS_LIMIT_CM,
    ROTATION_LIMIT_DEG,
    load_pattern,
    pattern_from_dict,
    pattern_to_dict,
    save_pattern,
)
from diffgi.garment.pattern import Edge, Panel, Pattern, Seam, Wrap

CLEAN = (ValueError, FileNotFoundError, OSError)


def _pattern() -> Pattern:
    """A small pattern that uses every part of the schema: all curve kinds, marks, CAD entries, seam ranges."""
    front = Panel("front", ((0.0, 0.0), (40.0, 0.0), (40.0, 60.0), (0.0, 60.0)),
                  (Edge(), Edge("polyline", ((41.0, 30.0),)), Edge("quadratic", ((20.0, 66.0),)),
                   Edge("spline", ((-1.0, 40.0), (-1.0, 20.0)))),
                  translation=(1.0, 2.0, 3.0), rotation=(0.0, 90.0, 0.0), grain_line=((20.0, 1.0), (20.0, 59.0)),
                  notches=((0, 0.5),), internal_lines=(((1.0, 1.0), (2.0, 3.0)),), label="cut 2",
                  drill_holes=((10.0, 10.0),), mirror_line=((20.0, 0.0), (20.0, 60.0)), quantity=2,
                  annotation=("Category: SHELL",))
    back = Panel("back", ((0.0, 0.0), (40.0, 0.0), (40.0, 60.0), (0.0, 60.0)),
                 (Edge(), Edge(), Edge("cubic", ((30.0, 64.0), (10.0, 64.0))), Edge()), mirror_of="front")
    sleeve = Panel("sleeve", ((0.0, 0.0), (30.0, 0.0), (15.0, 20.0)),
                   (Edge(), Edge("arc", arc=(14.0, False, True)), Edge()), wrap=Wrap(-8.5, (15.0, 10.0), 90.0))
    return Pattern("tee", (front, back, sleeve),
                   (Seam("front", 0, "back", 0, True, (0.0, 1.0), (0.0, 1.0)),
                    Seam("sleeve", 0, "front", 0, False, (0.0, 0.5), (0.25, 0.625))), labels=("test",))


SEED = pattern_to_dict(_pattern())


def _write(tmp: Path, d: object, name: str = "bad.json") -> Path:
    path = tmp / name
    path.write_text(json.dumps(d))
    return path


def _numbers(p: Pattern):
    """Every number of the pattern with what bounds it."""
    for panel in p.panels:
        for pts in (panel.vertices, panel.drill_holes, *panel.internal_lines, *(e.controls for e in panel.edges),
                    *(x for x in (panel.grain_line, panel.mirror_line) if x is not None)):
            yield from ((c, LIMIT_CM) for q in pts for c in q)
        yield from ((c, LIMIT_CM) for c in panel.translation)
        yield from ((c, ROTATION_LIMIT_DEG) for c in panel.rotation)
        yield from ((e.arc[0], RADIUS_LIMIT_CM) for e in panel.edges if e.arc is not None)
        yield from ((t, 1.0) for _, t in panel.notches)
        if panel.wrap is not None:
            yield from ((c, LIMIT_CM) for c in panel.wrap.through)
            yield from ((panel.wrap.radius, RADIUS_LIMIT_CM), (panel.wrap.angle, ROTATION_LIMIT_DEG))
    for s in p.seams:
        yield from ((t, 1.0) for t in (*s.range_a, *s.range_b))


def _assert_sound(p: Pattern) -> None:
    for x, limit in _numbers(p):
        assert isinstance(x, float) and math.isfinite(x) and abs(x) <= limit, (x, limit)
    for panel in p.panels:
        assert isinstance(panel.name, str) and len(panel.edges) == len(panel.vertices)
        assert isinstance(panel.quantity, int) and 1 <= panel.quantity <= 1000
        assert all(0 <= k < len(panel.edges) and 0 <= t <= 1 for k, t in panel.notches)
        assert all(isinstance(e.arc[1], bool) and isinstance(e.arc[2], bool) for e in panel.edges if e.arc)
    for s in p.seams:
        assert 0 <= s.range_a[0] < s.range_a[1] <= 1 and 0 <= s.range_b[0] < s.range_b[1] <= 1
        assert isinstance(s.reverse, bool) and isinstance(s.edge_a, int) and isinstance(s.edge_b, int)


_edit = setter


def _drop(path: list):
    def mutate(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]
    return mutate


P0, E2 = ["panels", 0], ["panels", 0, "edges", 2]
MALFORMED = [
    ("panels null", _edit(["panels"], None), "panels must be a list"),
    ("panels a dict", _edit(["panels"], {"front": {}}), "panels must be a list"),
    ("panel a list", _edit(P0, [1, 2]), "panel 0: malformed: must be an object"),
    ("edge a list", _edit([*P0, "edges", 0], ["line"]), "panel 'front': malformed: edge 0 must be an object"),
    ("name unhashable", _edit([*P0, "name"], ["front"]), "panel 0: malformed: name must be a string"),
    ("vertices a dict", _edit([*P0, "vertices"], {"0": [0, 0]}), "'front': malformed: vertex must be a list"),
    ("vertex not a pair", _edit([*P0, "vertices", 1], [40, 0, 1]), "vertex 1 must be a list of 2"),
    ("vertex huge int", _edit([*P0, "vertices", 1, 0], 2**70), "vertex 1 x is 1180591620717411303424, beyond"),
    ("vertex 1e8 cm", _edit([*P0, "vertices", 2, 1], 1e8), "vertex 2 y is 1e+08, beyond ±10000"),
    ("vertex nan", _edit([*P0, "vertices", 2, 1], float("nan")), "vertex 2 y is nan"),
    ("vertex a string", _edit([*P0, "vertices", 0, 0], "0"), "vertex 0 x must be a number"),
    ("vertex a bool", _edit([*P0, "vertices", 0, 0], True), "vertex 0 x must be a number"),
    ("control 1e9 cm", _edit([*E2, "controls", 0, 0], 1e9), "edge 2 control point 0 x is 1e+09"),
    ("controls null", _edit([*E2, "controls"], None), "edge 2 control point must be a list"),
    ("arc radius 1e9", _edit(["panels", 2, "edges", 1, "arc", 0], 1e9), "'sleeve': malformed: edge 1 arc radius"),
    ("arc radius negative", _edit(["panels", 2, "edges", 1, "arc", 0], -3), "edge 1 arc radius is -3"),
    ("arc flag a string", _edit(["panels", 2, "edges", 1, "arc", 1], "yes"), "large_arc must be true or false"),
    ("arc too short", _edit(["panels", 2, "edges", 1, "arc"], [14.0]), "arc [radius, large_arc, right] must be"),
    ("kind null", _edit([*E2, "kind"], None), "edge 2 kind must be a string"),
    ("wrap a list", _edit(["panels", 2, "wrap"], [8, 0, 0]), "'sleeve': malformed: wrap must be an object"),
    ("wrap radius 0", _edit(["panels", 2, "wrap", "radius"], 0), "wrap radius is 0 cm"),
    ("wrap radius nan", _edit(["panels", 2, "wrap", "radius"], float("nan")), "wrap radius is nan"),
    ("wrap radius missing", _drop(["panels", 2, "wrap", "radius"]), "wrap radius must be a number"),
    ("wrap point short", _edit(["panels", 2, "wrap", "through"], [1]), "wrap through must be a list of 2"),
    ("wrap angle a string", _edit(["panels", 2, "wrap", "angle"], "90"), "wrap angle (degrees) must be a number"),
    ("kind unknown", _edit([*E2, "kind"], "nurbs"), "unknown edge kind"),
    ("edges count", _edit([*P0, "edges"], [{"kind": "line"}] * 3), "3 edges for 4 vertices"),
    ("translation two", _edit([*P0, "translation"], [1, 2]), "translation must be a list of 3"),
    ("translation far", _edit([*P0, "translation", 2], 1e5), "translation is 100000, beyond"),
    ("rotation inf", _edit([*P0, "rotation", 1], float("inf")), "rotation (degrees) is inf"),
    ("rotation huge", _edit([*P0, "rotation", 1], 1e6), "rotation (degrees) is 1e+06, beyond ±3600"),
    ("grain line short", _edit([*P0, "grain_line"], [[0, 0]]), "grain_line must be a list of 2"),
    ("notch fraction", _edit([*P0, "notches", 0, 1], 1.5), "notch 0 fraction is 1.5"),
    ("notch edge", _edit([*P0, "notches", 0, 0], 9), "notch 0 edge must be a whole number in 0..3"),
    ("notch edge inf", _edit([*P0, "notches", 0, 0], float("inf")), "notch 0 edge must be a whole number"),
    ("quantity zero", _edit([*P0, "quantity"], 0), "quantity must be a whole number in 1..1000"),
    ("quantity string", _edit([*P0, "quantity"], "2"), "quantity must be a whole number"),
    ("quantity huge", _edit([*P0, "quantity"], 10**30), "quantity must be a whole number"),
    ("label a list", _edit([*P0, "label"], ["x"]), "label must be a string"),
    ("annotation a dict", _edit([*P0, "annotation"], {"a": 1}), "annotation must be a list"),
    ("no vertices", _drop([*P0, "vertices"]), "panel 'front': malformed: no 'vertices' entry"),
    ("seam a list", _edit(["seams", 0], [1]), "seam 0: malformed: must be an object"),
    ("seam edge inf", _edit(["seams", 0, "edge_a"], float("inf")), "seam 0: malformed: edge_a must be a whole"),
    ("seam edge huge", _edit(["seams", 0, "edge_a"], 2**64), "seam 0: malformed: edge_a"),
    ("seam edge negative", _edit(["seams", 1, "edge_b"], -1), "seam 1: malformed: edge_b"),
    ("seam range reversed", _edit(["seams", 1, "range_a"], [0.5, 0.2]), "seam 1: malformed: range_a must be"),
    ("seam range beyond", _edit(["seams", 1, "range_b"], [0, 2]), "range_b is 2, beyond ±1"),
    ("seam range nan", _edit(["seams", 1, "range_b", 0], float("nan")), "range_b is nan"),
    ("seam reverse yes", _edit(["seams", 0, "reverse"], "yes"), "seam 0: malformed: reverse must be true or false"),
    ("seam panel null", _edit(["seams", 0, "panel_a"], None), "seam 0: malformed: panel_a must be a string"),
    ("seams null", _edit(["seams"], None), "seams must be a list"),
    ("labels a dict", _edit(["labels"], {"a": 1}), "labels must be a list"),
    ("version a string", _edit(["version"], "x"), "version must be a whole number"),
    ("version 1e400", _edit(["version"], float("inf")), "version must be a whole number"),
    ("version newer", _edit(["version"], 2**70), "newer"),
]


@pytest.mark.parametrize(("mutate", "msg"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_elements_are_refused_naming_the_file_and_element(tmp_path, mutate, msg):
    d = copy.deepcopy(SEED)
    mutate(d)
    path = _write(tmp_path, d)
    with pytest.raises(ValueError) as info:
        load_pattern(path)
    assert str(info.value).startswith(f"{path}: ") and msg in str(info.value)
    with pytest.raises(ValueError, match="bad.json"):  # structure is checked even when not validating
        pattern_from_dict(json.loads(path.read_text()), str(path), validate=False)


@pytest.mark.parametrize(
    ("content", "msg"),
    [
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b'{"format": "diffgi-pattern", "version": ' + b"9" * 5000 + b"}", "not valid JSON"),
        (b"\xff\xfe{}", "not valid JSON"),
        (b"", "not valid JSON"),
        (b"[]", "not a DiffGI pattern file"),
    ],
    ids=["nested 100000 deep", "5000-digit number", "not UTF-8", "empty", "a list"],
)
def test_unparseable_files_are_refused_naming_the_file(tmp_path, content, msg):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=msg) as info:
        load_pattern(path)
    assert str(path) in str(info.value)


def test_a_file_too_large_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.json"
    with open(path, "wb") as f:  # sparse: 65 MiB that take no disk
        f.truncate(65 * 2**20)
    with pytest.raises(ValueError, match=r"huge.json: 65.0 MiB is too large for a pattern file \(at most 64 MiB"):
        load_pattern(path)


def test_every_valid_part_round_trips_and_limits_themselves_are_accepted(tmp_path):
    p = _pattern()
    save_pattern(tmp_path / "p.json", p)
    assert load_pattern(tmp_path / "p.json") == p
    d = copy.deepcopy(SEED)
    d["panels"][0]["translation"] = [LIMIT_CM, -LIMIT_CM, 0]
    d["panels"][0]["rotation"] = [ROTATION_LIMIT_DEG, 0, -ROTATION_LIMIT_DEG]
    d["panels"][2]["edges"][1]["arc"] = [RADIUS_LIMIT_CM, 1, 0]  # 0/1 flags are read as bools
    d["seams"][0]["reverse"] = 0
    got = pattern_from_dict(d, "edge.json")
    assert got.panels[0].translation == (LIMIT_CM, -LIMIT_CM, 0.0)
    assert got.panels[2].edges[1].arc == (RADIUS_LIMIT_CM, True, False)
    assert got.seams[0].reverse is False


@pytest.mark.parametrize(
    ("mutate", "msg"),
    [
        (_edit([*E2, "controls", 0], [20.0, 1e9]), "edge 2 control point 0 y is 1e+09"),
        (_edit(["panels", 2, "edges", 1, "arc", 0], 1e9), "edge 1 arc radius is 1e+09"),
        (_edit(["panels", 0, "vertices", 2], [40.0, 1e8]), "vertex 2 y is 1e+08"),
        # within the coordinate limits, but a spline zig-zagging corner to corner would need ~1e8 samples
        (_edit([*E2], {"kind": "spline", "controls": [[(-1) ** i * 9999.0, 9999.0] for i in range(2000)]}),
         "the outlines are too long to sample"),
        # every seam measures its edges again: many seams on one long edge add up
        (lambda d: d.update(seams=[{"panel_a": "sleeve", "edge_a": 1, "panel_b": "sleeve", "edge_b": 1}] * 4000)
         or d["panels"][2]["edges"][1].update(arc=[RADIUS_LIMIT_CM, True, True]), "too long to sample"),
    ],
    ids=["control point 1e9 cm", "arc radius 1e9", "vertex at 1e8 cm", "zig-zag spline", "many seams"],
)
def test_sampling_bombs_are_refused_before_sampling(tmp_path, mutate, msg):
    d = copy.deepcopy(SEED)
    mutate(d)
    path = _write(tmp_path, d, "bomb.json")
    with pytest.raises(ValueError, match="bomb.json") as info:
        load_pattern(path)
    assert msg in str(info.value)
    assert MAX_SAMPLES <= 10_000_000  # the budget itself is what bounds the memory (<= ~160 MB of points)


# -- structure-aware mutations -------------------------------------------------------------------------------
KEYS = ["panels", "edges", "vertices", "name", "kind", "controls", "arc", "seams", "range_a", "edge_a", "notches"]
LEAVES = (st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.sampled_from([2**63, -(2**64), 10**30])
          | st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([1e8, -1e9, 9999.5, 0.5, 1, 0])
          | st.text(max_size=6) | st.sampled_from(["line", "arc", "cubic", "quadratic", "spline", "polyline",
                                                   "front", "back", "sleeve"]))
OPS = mutation_ops(KEYS, LEAVES)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=OPS, rng=st.randoms(use_true_random=True))
def test_a_mutated_file_reads_as_a_sound_pattern_or_fails_cleanly(ops, rng):
    d = mutate_json(copy.deepcopy(SEED), ops, rng)
    try:  # as projects read their pattern: structure checked, not validated
        _assert_sound(pattern_from_dict(copy.deepcopy(d), "mutated.json", validate=False))
    except ValueError as exc:
        assert str(exc).startswith("mutated.json: ")
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp), d, "mutated.json")
        try:
            got = load_pattern(path)
        except CLEAN as exc:
            assert str(path) in str(exc)
            return
    _assert_sound(got)
    got.validate()


def test_a_cone_wrap_round_trips_and_an_impossible_cone_is_refused(tmp_path):
    from dataclasses import replace

    coned = replace(_pattern(), panels=tuple(replace(p, wrap=Wrap(15.0, (0.0, 24.0), -90.0, 0.625))
                                             for p in _pattern().panels))
    d = pattern_to_dict(coned)
    assert d["panels"][0]["wrap"]["cone"] == 0.625
    assert pattern_from_dict(json.loads(json.dumps(d))) == coned
    assert "cone" not in pattern_to_dict(_pattern())["panels"][2]["wrap"]  # a cylinder's entry is as it was
    d["panels"][0]["wrap"]["cone"] = 1.5
    with pytest.raises(ValueError, match="wrap cone"):
        load_pattern(_write(tmp_path, {**d}))
