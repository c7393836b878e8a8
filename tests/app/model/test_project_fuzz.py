"""Malformed project files (``.dgs``): the reader returns a sound project or raises the project's own errors
(ValueError, FileNotFoundError, OSError) naming the file and the element, never a library's exception."""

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

from app.model.project import from_template, load_project, project_to_dict
from diffgi.garment.io.native import LIMIT_CM, RADIUS_LIMIT_CM, ROTATION_LIMIT_DEG

CLEAN = (ValueError, FileNotFoundError, OSError)
SEED = project_to_dict(from_template("skirt", seed=3))
SEED["symmetric"], SEED["wrong_side"] = [SEED["pattern"]["panels"][0]["name"]], [SEED["pattern"]["panels"][1]["name"]]
FIRST = SEED["pattern"]["panels"][0]["name"]


def _write(tmp: Path, d: object, name: str = "bad.dgs") -> Path:
    path = tmp / name
    path.write_text(json.dumps(d))
    return path


def _set(*path_value):
    return setter(path_value[:-1], path_value[-1])


PANEL = ["pattern", "panels", 0]
MALFORMED = [
    ("pattern null", _set("pattern", None), 'the project has no "pattern" object'),
    ("pattern a list", _set("pattern", [1]), 'the project has no "pattern" object'),
    ("version a string", _set("version", "x"), "the project version must be a whole number"),
    ("version 1e400", _set("version", float("inf")), "the project version must be a whole number"),
    ("version newer", _set("version", 2**70), "newer"),
    ("panels null", _set("pattern", "panels", None), "panels must be a list"),
    ("vertex nan", _set(*PANEL, "vertices", 0, 0, float("nan")), f"panel '{FIRST}': malformed: vertex 0 x is nan"),
    ("vertex 1e8", _set(*PANEL, "vertices", 1, 1, 1e8), f"panel '{FIRST}': malformed: vertex 1 y is 1e+08"),
    ("edge a list", _set(*PANEL, "edges", 0, []), "edge 0 must be an object"),
    ("seam edge inf", _set("pattern", "seams", 0, "edge_a", float("inf")), "seam 0: malformed: edge_a"),
    ("curve without controls", _set(*PANEL, "edges", 1, {"kind": "cubic"}),
     f"panel '{FIRST}': cannot draw its outline (a cubic edge needs 2 control point(s), got 0)"),
    ("offsets a list", _set("offsets", [[0, 0]]), "offsets must be an object"),
    ("offset nan", _set("offsets", FIRST, [float("nan"), 0]), f"offset of \"{FIRST}\" x is nan"),
    ("offset huge int", _set("offsets", FIRST, [0, 10**400]), f"offset of \"{FIRST}\" y is"),
    ("offset a number", _set("offsets", FIRST, 3), f"offset of \"{FIRST}\" must be [x, y]"),
    ("symmetric a string", _set("symmetric", "front"), "symmetric must be a list of panel names"),
    ("wrong_side numbers", _set("wrong_side", [1, 2]), "wrong_side must be a list of panel names"),
    ("template family unknown", _set("template", "family", "cape"), 'template must be null or an object with a'),
    ("template a list", _set("template", [1]), "template must be null or an object"),
    ("body a list", _set("template", "body", [170]), "template body must be an object"),
    ("body string", _set("template", "body", "height", "tall"), "template body height must be a number"),
    ("body inf", _set("template", "body", "height", float("inf")), "template body height is inf"),
    ("body huge int", _set("template", "body", "height", 2**1000), "template body height is"),
    ("design unknown", _set("template", "design", "colour", 1), "template design: unknown entries ['colour']"),
    ("seed a string", _set("seed", "7"), "seed must be a whole number"),
    ("seed a float", _set("seed", 1.5), "seed must be a whole number"),
    ("seed negative", _set("seed", -1), "seed must be a whole number"),
    ("seed huge", _set("seed", 2**70), "seed must be a whole number"),
    ("seed a bool", _set("seed", True), "seed must be a whole number"),
]


@pytest.mark.parametrize(("mutate", "msg"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_entries_are_refused_naming_the_file_and_entry(tmp_path, mutate, msg):
    d = copy.deepcopy(SEED)
    mutate(d)
    path = _write(tmp_path, d)
    with pytest.raises(ValueError) as info:
        load_project(path)
    assert str(info.value).startswith(f"{path}: ") and msg in str(info.value)


def test_the_seed_itself_reads_back_equal(tmp_path):
    path = _write(tmp_path, SEED, "ok.dgs")
    got = load_project(path)
    assert project_to_dict(got) == SEED
    assert got.symmetric == frozenset(SEED["symmetric"]) and got.seed == 3


@pytest.mark.parametrize(
    ("mutate", "msg"),
    [
        (_set(*PANEL, "edges", 1, {"kind": "quadratic", "controls": [[0, 1e9]]}), "control point 0 y is 1e+09"),
        (_set(*PANEL, "edges", 1, {"kind": "arc", "arc": [1e9, True, True]}), "edge 1 arc radius is 1e+09"),
        (_set(*PANEL, "vertices", 0, [0, 1e8]), "vertex 0 y is 1e+08"),
    ],
    ids=["control point 1e9 cm", "arc radius 1e9", "vertex at 1e8 cm"],
)
def test_sampling_bombs_are_refused(tmp_path, mutate, msg):
    d = copy.deepcopy(SEED)
    mutate(d)
    with pytest.raises(ValueError, match="bomb.dgs") as info:
        load_project(_write(tmp_path, d, "bomb.dgs"))
    assert msg in str(info.value)


def test_deep_nesting_and_oversized_files_are_refused(tmp_path):
    deep = tmp_path / "deep.dgs"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="deep.dgs: not valid JSON .nested too deeply"):
        load_project(deep)
    huge = tmp_path / "huge.dgs"
    with open(huge, "wb") as f:
        f.truncate(64 * 2**20 + 1)
    with pytest.raises(ValueError, match="huge.dgs: .* too large for a project file"):
        load_project(huge)


# -- structure-aware mutations -------------------------------------------------------------------------------
KEYS = ["pattern", "panels", "edges", "vertices", "name", "kind", "offsets", "template", "body", "seed", "family"]
LEAVES = (st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.sampled_from([2**63, 10**30, 10**400])
          | st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([1e8, -1e9, 0.5, 1, 0])
          | st.text(max_size=6) | st.sampled_from(["line", "arc", "cubic", "skirt", "tee", FIRST]))
OPS = mutation_ops(KEYS, LEAVES)


def _assert_sound(project) -> None:
    for p in project.pattern.panels:
        nums = [(c, LIMIT_CM) for q in (*p.vertices, *(c for e in p.edges for c in e.controls)) for c in q]
        nums += [(c, LIMIT_CM) for c in p.translation] + [(c, ROTATION_LIMIT_DEG) for c in p.rotation]
        nums += [(e.arc[0], RADIUS_LIMIT_CM) for e in p.edges if e.arc is not None]
        assert all(isinstance(x, float) and math.isfinite(x) and abs(x) <= lim for x, lim in nums)
        assert len(p.outline()) > 0
    assert set(project.offsets) == set(project.pattern.panel_names)
    assert all(isinstance(c, float) and math.isfinite(c) and abs(c) <= 1e6 for xy in project.offsets.values()
               for c in xy)
    assert all(isinstance(n, str) for n in project.symmetric | project.wrong_side)
    assert isinstance(project.seed, int) and not isinstance(project.seed, bool) and 0 <= project.seed < 2**63
    if project.template is not None:
        values = [*vars(project.template.body).values(), *vars(project.template.design).values()]
        assert all(isinstance(v, float) and math.isfinite(v) for v in values)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=OPS, rng=st.randoms(use_true_random=True))
def test_a_mutated_project_reads_soundly_or_fails_cleanly(ops, rng):
    d = mutate_json(copy.deepcopy(SEED), ops, rng)
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp), d, "mutated.dgs")
        try:
            got = load_project(path)
        except CLEAN as exc:
            assert str(path) in str(exc)
            return
    _assert_sound(got)
