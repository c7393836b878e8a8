"""NeurIPS'21 (Garment-Pattern-Generator) specifications through the GarmentCode importer.

The fixture ``neurips21_tee_specification.json`` is a six-panel tee written as the dataset writes
them: vertices in cm, outlines listed clockwise (``[0, n-1], [n-1, n-2], ..., [1, 0]``), quadratic
curvatures as bare ``[x, y]`` lists relative to the edge as listed, back panels turned 180 degrees
about y. The references below are computed from the raw JSON, without the importer.
"""

from __future__ import annotations

import copy
import json
import math
import random
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from json_mutation import is_number, nodes, setter

from diffgi.garment import curves
from diffgi.garment.io import garmentcode
from diffgi.garment.io.garmentcode import load_garmentcode, spec_format
from diffgi.garment.layout import placed_positions
from diffgi.garment.pattern import Pattern

TEE = Path(__file__).resolve().parents[2] / "data" / "patterns" / "neurips21_tee_specification.json"


def _raw() -> dict:
    return json.loads(TEE.read_text())


def _load(spec: dict, folder: Path, name: str = "copy_specification.json") -> Pattern:
    path = folder / name
    path.write_text(json.dumps(spec))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the tee's seams all match: a length warning is a failure
        return load_garmentcode(path)


# ---- independent references, from the raw JSON ----

def _control(a: np.ndarray, b: np.ndarray, c: list[float]) -> np.ndarray:
    """The absolute control point of relative curvature ``c`` on the edge ``a -> b``."""
    e = b - a
    return a + c[0] * e + c[1] * np.array([-e[1], e[0]])


def _raw_edge(panel: dict, k: int, n: int = 4000) -> np.ndarray:
    """``(n + 1, 2)`` points of edge ``k`` as listed, a straight line or the quadratic Bezier, by formula."""
    v = np.asarray(panel["vertices"], dtype=float)
    ed = panel["edges"][k]
    a, b = v[ed["endpoints"][0]], v[ed["endpoints"][1]]
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    c = _control(a, b, ed["curvature"]) if "curvature" in ed else (a + b) / 2
    return (1 - t) ** 2 * a + 2 * t * (1 - t) * c + t**2 * b


def _signed_area(points_n2: np.ndarray) -> float:
    x, y = points_n2.T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _raw_area(panel: dict) -> float:
    """Shoelace area of the listed vertices plus each quadratic's bulge, from a dense sampling of the curves."""
    v = np.asarray(panel["vertices"], dtype=float)
    loop = [ed["endpoints"][0] for ed in panel["edges"]]
    area = _signed_area(v[loop])
    for k in range(len(panel["edges"])):
        pts = _raw_edge(panel, k)
        area += _signed_area(pts)  # the closed curve-and-chord piece, signed as the outline runs
    return area


def _length(points_n2: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points_n2, axis=0), axis=1).sum())


# ---- the fixture itself ----

def test_tee_fixture_is_a_clockwise_neurips21_tee_with_matching_seams():
    d = _raw()
    panels = d["pattern"]["panels"]
    assert d["properties"]["units_in_meter"] == 100 and d["parameter_order"] and d["parameters"]
    for name, p in panels.items():
        n = len(p["vertices"])
        assert [ed["endpoints"] for ed in p["edges"]] == [[0, n - 1]] + [[i, i - 1] for i in range(n - 1, 0, -1)], name
        assert _raw_area(p) < 0, name  # the listed loop runs clockwise
    assert sum(isinstance(ed.get("curvature"), list) for p in panels.values() for ed in p["edges"]) == 10
    assert len(d["pattern"]["stitches"]) == 12
    for a, b in d["pattern"]["stitches"]:
        la, lb = _length(_raw_edge(panels[a["panel"]], a["edge"])), _length(_raw_edge(panels[b["panel"]], b["edge"]))
        assert abs(la - lb) < 1.0, (a, b)


# ---- import ----

def test_tee_imports_its_panels_stitches_and_placements():
    d = _raw()
    p = load_garmentcode(TEE)
    assert p.name == "neurips21_tee"
    assert p.panel_names == ["rbsleeve", "rfsleeve", "back", "front", "lbsleeve", "lfsleeve"]  # panel_order
    for panel in p.panels:
        raw = d["pattern"]["panels"][panel.name]
        assert panel.translation == tuple(raw["translation"]) and panel.rotation == tuple(raw["rotation"])
    assert p.panel("back").rotation == (0.0, 180.0, 0.0) and p.panel("front").translation == (0.0, 85.0, 15.0)
    # a clockwise listing read counter-clockwise: the file's edge k is the outline's edge n - 1 - k
    n = {name: len(raw["edges"]) for name, raw in d["pattern"]["panels"].items()}
    want = [(a["panel"], n[a["panel"]] - 1 - a["edge"], b["panel"], n[b["panel"]] - 1 - b["edge"], True)
            for a, b in d["pattern"]["stitches"]]
    assert [(s.panel_a, s.edge_a, s.panel_b, s.edge_b, s.reverse) for s in p.seams] == want
    assert [(s.panel_a, s.edge_a, s.panel_b, s.edge_b) for s in p.seams[:2]] == [("front", 7, "back", 1),
                                                                              ("front", 1, "back", 7)]


def test_tee_geometry_matches_an_independent_reference():
    d = _raw()
    p = load_garmentcode(TEE)
    for panel in p.panels:
        raw = d["pattern"]["panels"][panel.name]
        # counter-clockwise, which for these files is the listed vertex order
        assert panel.vertices == tuple(tuple(v) for v in raw["vertices"])
        got = _signed_area(panel.outline(step=0.01))
        assert got > 0
        assert got == pytest.approx(-_raw_area(raw), rel=1e-6), panel.name
        # every curve's control point where the file puts it, and the curve on the reference curve
        for k, ed in enumerate(raw["edges"]):
            mine = panel.edges[len(raw["edges"]) - 1 - k]
            if "curvature" not in ed:
                assert mine.kind == "line"
                continue
            v = np.asarray(raw["vertices"], dtype=float)
            want = _control(v[ed["endpoints"][0]], v[ed["endpoints"][1]], ed["curvature"])
            assert mine.kind == "quadratic" and np.allclose(mine.controls, [want], atol=1e-12)
            pts = panel.edge_points(len(raw["edges"]) - 1 - k, step=0.05)
            ref = _raw_edge(raw, k)[::-1]  # read the other way round
            assert np.allclose(pts[0], ref[0]) and np.allclose(pts[-1], ref[-1])
            assert _length(pts) == pytest.approx(_length(ref), rel=1e-5)
    sleeve = p.panel("lfsleeve")
    assert np.allclose(sleeve.edges[3].controls, ((-6.0, 5.0),))  # the cap's control point, by hand


def test_tee_stitches_join_the_geometrically_matching_ends():
    p = load_garmentcode(TEE)
    index = {name: k for k, name in enumerate(p.panel_names)}
    for s in p.seams:
        a = placed_positions(p, index[s.panel_a], p.panel(s.panel_a).edge_points(s.edge_a, 0.05)) * 100
        b = placed_positions(p, index[s.panel_b], p.panel(s.panel_b).edge_points(s.edge_b, 0.05)) * 100
        assert s.reverse
        b = b[::-1]
        # the panels sit apart in depth only: the sewn edges coincide in x and y, end to matching end
        assert np.allclose(a[[0, -1], :2], b[[0, -1], :2], atol=1e-9), s
        t = np.linspace(0, 1, 101)
        assert np.abs(curves.resample(a[:, :2], t) - curves.resample(b[:, :2], t)).max() < 0.05, s
    # the side seams: front and back meet at x = -26 and x = +26 cm, from the hem (y = 85) to the underarm
    sides = [s for s in p.seams if {s.panel_a, s.panel_b} == {"front", "back"} and s.edge_a in (1, 7)]
    for s in sides:
        ends = placed_positions(p, index["front"], p.panel("front").edge_points(s.edge_a)[[0, -1]]) * 100
        assert abs(abs(ends[0, 0]) - 26) < 1e-9 and sorted(ends[:, 1].round(9)) == [85.0, 127.0]
    assert len(sides) == 2


def test_spec_format_tells_the_dialects_apart(garmentcode_dir):
    assert spec_format(_raw()) == "neurips21"
    for spec in sorted(garmentcode_dir.glob("*_specification.json")):
        d = json.loads(spec.read_text())
        assert spec_format(d) == "garmentcode", spec.name  # empty parameters / parameter_order
        d["pattern"]["panels"][next(iter(d["pattern"]["panels"]))]["edges"][0]["curvature"] = [0.5, 0.1]
        assert spec_format(d) == "neurips21"
    bare = _raw()
    del bare["parameters"], bare["parameter_order"]
    assert spec_format(bare) == "neurips21"  # list curvatures
    for p in bare["pattern"]["panels"].values():
        for ed in p["edges"]:
            ed.pop("curvature", None)
    assert spec_format(bare) == "garmentcode"
    assert spec_format({**bare, "parameter_order": ["length"]}) == "neurips21"
    assert spec_format({"pattern": None}) == "garmentcode"
    with pytest.raises(ValueError, match="JSON object"):
        spec_format([1, 2])  # type: ignore[arg-type]


def _forward(raw: dict, panel: str) -> tuple[dict, dict[int, int]]:
    """The panel listed forward (``[0, 1], [1, 2], ...``) with the same curves; and file edge -> new edge."""
    p = copy.deepcopy(raw["pattern"]["panels"][panel])
    n = len(p["vertices"])
    edges, slot = [None] * n, {}
    for k, ed in enumerate(p["edges"]):
        i, j = ed["endpoints"]
        assert j == (i - 1) % n
        new = {"endpoints": [j, i]}
        if "curvature" in ed:
            new["curvature"] = [1 - ed["curvature"][0], -ed["curvature"][1]]  # the same point, from the other end
        edges[j], slot[k] = new, j
    p["edges"] = edges
    return p, slot


def _same_geometry(a: Pattern, b: Pattern) -> None:
    assert a.panel_names == b.panel_names
    for pa, pb in zip(a.panels, b.panels, strict=True):
        assert pa.vertices == pb.vertices and pa.translation == pb.translation and pa.rotation == pb.rotation
        assert [e.kind for e in pa.edges] == [e.kind for e in pb.edges]
        for ea, eb in zip(pa.edges, pb.edges, strict=True):
            assert np.allclose(ea.controls, eb.controls, atol=1e-9) if ea.controls else not eb.controls
            assert ea.arc == eb.arc
        assert np.allclose(pa.outline(), pb.outline(), atol=1e-9)
    assert a.seams == b.seams


def test_a_forward_listed_copy_imports_to_the_same_pattern(tmp_path):
    raw = _raw()
    fwd = copy.deepcopy(raw)
    slots = {}
    for name in raw["pattern"]["panels"]:
        fwd["pattern"]["panels"][name], slots[name] = _forward(raw, name)
    for pair in fwd["pattern"]["stitches"]:
        for side in pair:
            side["edge"] = slots[side["panel"]][side["edge"]]
    assert [ed["endpoints"] for ed in fwd["pattern"]["panels"]["front"]["edges"]][:2] == [[0, 1], [1, 2]]
    _same_geometry(_load(fwd, tmp_path), load_garmentcode(TEE))


def test_edges_listed_in_any_order_and_direction_give_the_same_outline(tmp_path):
    raw = _raw()
    ref = load_garmentcode(TEE)
    mixed = copy.deepcopy(raw)
    front = mixed["pattern"]["panels"]["front"]
    # the neckline (a list curvature) and a side seam listed against the loop, the same curves
    for k in (3, 6):
        ed = front["edges"][k]
        ed["endpoints"] = ed["endpoints"][::-1]
        if "curvature" in ed:
            ed["curvature"] = [1 - ed["curvature"][0], -ed["curvature"][1]]
    _same_geometry(_load(mixed, tmp_path, "mixed_specification.json"), ref)
    # the neckline's control point: the same absolute point whichever way its edge is listed
    v = np.asarray(raw["pattern"]["panels"]["front"]["vertices"], dtype=float)
    want = _control(v[5], v[4], raw["pattern"]["panels"]["front"]["edges"][3]["curvature"])
    assert want == pytest.approx([0.0, 52.4])
    assert np.allclose(ref.panel("front").edges[4].controls, (tuple(want),))
    # edges shuffled, the loop starting elsewhere: same outline up to where it starts, stitches on the same edges
    perm = [5, 2, 7, 0, 3, 6, 1, 4]
    shuffled = copy.deepcopy(raw)
    shuffled["pattern"]["panels"]["front"]["edges"] = [raw["pattern"]["panels"]["front"]["edges"][k] for k in perm]
    for pair in shuffled["pattern"]["stitches"]:
        for side in pair:
            if side["panel"] == "front":
                side["edge"] = perm.index(side["edge"])
    got = _load(shuffled, tmp_path, "shuffled_specification.json")
    a, b = got.panel("front"), ref.panel("front")
    shift = a.vertices.index(b.vertices[0])
    assert a.vertices[shift:] + a.vertices[:shift] == b.vertices
    assert _signed_area(a.outline(0.01)) == pytest.approx(_signed_area(b.outline(0.01)), rel=1e-12)
    for s, r in zip(got.seams, ref.seams, strict=True):
        assert (s.panel_a, s.panel_b, s.reverse) == (r.panel_a, r.panel_b, r.reverse)
        for name, k, rk in ((s.panel_a, s.edge_a, r.edge_a), (s.panel_b, s.edge_b, r.edge_b)):
            assert np.allclose(got.panel(name).edge_points(k), ref.panel(name).edge_points(rk))


def _square(edges: list[dict]) -> dict:
    return {"pattern": {"panels": {"p": {"vertices": [[0, 0], [30, 0], [30, 30], [0, 30]], "edges": edges,
                                         "translation": [0, 0, 0], "rotation": [0, 0, 0]}}, "stitches": []},
            "properties": {"units_in_meter": 100, "curvature_coords": "relative"}}


def test_reversed_cubic_circle_and_quadratic_edges_keep_their_curves(tmp_path):
    fwd = [{"endpoints": [0, 1]},
           {"endpoints": [1, 2], "curvature": {"type": "cubic", "params": [[0.2, -0.1], [0.7, -0.3]]}},
           {"endpoints": [2, 3], "curvature": {"type": "circle", "params": [0.8, False, True]}},
           {"endpoints": [3, 0], "curvature": [0.3, 0.2]}]
    against = {1: {"endpoints": [2, 1], "curvature": {"type": "cubic", "params": [[0.3, 0.3], [0.8, 0.1]]}},
               2: {"endpoints": [3, 2], "curvature": {"type": "circle", "params": [0.8, False, False]}},
               3: {"endpoints": [0, 3], "curvature": [0.7, -0.2]}}
    a = _load(_square(fwd), tmp_path, "a.json")
    edge = a.panel("p").edges
    assert edge[1].kind == "cubic" and np.allclose(edge[1].controls, ((33.0, 6.0), (39.0, 21.0)))
    assert edge[2].arc == (24.0, False, True)  # 0.8 of the 30 cm chord, bulging out (right of 2 -> 3)
    assert np.allclose(edge[3].controls, ((6.0, 21.0),))  # (0, 30) + 0.3 * (0, -30) + 0.2 * (30, 0)
    for flipped in ((1, 2), (2, 3), (1, 3)):  # two of four edges listed against the loop
        rev = [against[k] if k in flipped else ed for k, ed in enumerate(fwd)]
        _same_geometry(_load(_square(rev), tmp_path, "b.json"), a)


def test_units_and_centred_panels(tmp_path):
    raw = _raw()
    ref = load_garmentcode(TEE)
    mm = copy.deepcopy(raw)
    mm["properties"]["units_in_meter"] = 1000
    for p in mm["pattern"]["panels"].values():
        p["vertices"] = [[10 * x, 10 * y] for x, y in p["vertices"]]
        p["translation"] = [10 * x for x in p["translation"]]
    got = _load(mm, tmp_path, "mm.json")
    for pa, pb in zip(got.panels, ref.panels, strict=True):
        assert np.allclose(pa.vertices, pb.vertices) and np.allclose(pa.translation, pb.translation)
        assert pa.rotation == pb.rotation and np.allclose(pa.outline(), pb.outline())
    # normalize_panel_translation (as Garment-Pattern-Generator reads it): the origin moves to the vertex mean
    centred = copy.deepcopy(raw)
    centred["properties"]["normalize_panel_translation"] = True
    got = _load(centred, tmp_path, "centred.json")
    front, ref_front = got.panel("front"), ref.panel("front")
    assert np.allclose(np.mean(front.vertices, axis=0), 0.0)
    k = got.panel_names.index("front")
    assert np.allclose(placed_positions(got, k, front.outline()), placed_positions(ref, k, ref_front.outline()))


def test_early_from_to_stitches(tmp_path):
    raw = _raw()
    raw["pattern"]["stitches"] = [{"from": a, "to": b} for a, b in raw["pattern"]["stitches"]]
    assert _load(raw, tmp_path).seams == load_garmentcode(TEE).seams


# ---- malformed files ----

HUGE = 12345.678  # written as 1e400 into the text


_set = setter


P = ("pattern", "panels")
MALFORMED = [
    ("panels null", _set(("pattern", "panels"), None), "pattern.panels"),
    ("empty document", lambda d: d.clear(), "no pattern.panels"),
    ("edge a list", _set((*P, "front", "edges", 2), [6, 5]), "panel 'front': edge 2: must be an object"),
    ("endpoints a dict", _set((*P, "front", "edges", 0, "endpoints"), {"a": 0}), "panel 'front': edge 0: endpoints"),
    ("endpoint out of range", _set((*P, "back", "edges", 1, "endpoints"), [7, 8]), "panel 'back': edge 1: an endpoint"),
    ("endpoint a float", _set((*P, "back", "edges", 1, "endpoints"), [7.0, 6]), "panel 'back': edge 1: .*integer"),
    ("units_in_meter 0", _set(("properties", "units_in_meter"), 0), "units_in_meter is 0"),
    ("units_in_meter absurd", _set(("properties", "units_in_meter"), 1e7), "units_in_meter"),
    ("units_in_meter 1e400", _set(("properties", "units_in_meter"), HUGE), "units_in_meter must be a finite"),
    ("properties a list", _set(("properties",), [100]), "properties must be an object"),
    ("NaN vertex", _set((*P, "lfsleeve", "vertices", 2, 0), math.nan), "panel 'lfsleeve': vertex 2 must be a finite"),
    ("1e400 vertex", _set((*P, "front", "vertices", 1, 1), HUGE), "panel 'front': vertex 1"),
    ("10**400 translation", _set((*P, "front", "translation", 0), 10**400), "panel 'front': translation is too large"),
    ("vertex 1 km out", _set((*P, "front", "vertices", 1, 1), 1e5), "panel 'front': vertex 1 .* beyond"),
    ("vertices a dict", _set((*P, "back", "vertices"), {"0": [0, 0]}), "panel 'back': a panel needs at least three"),
    ("rotation a string", _set((*P, "back", "rotation"), "180"), "panel 'back': rotation must be a list"),
    ("curvature a string", _set((*P, "front", "edges", 1, "curvature"), "0.4"), "panel 'front': edge 1: a curvature"),
    ("curvature of 3", _set((*P, "front", "edges", 1, "curvature"), [0.4, 0.1, 2]), "panel 'front': edge 1: quadratic"),
    ("curvature_coords odd", _set(("properties", "curvature_coords"), "polar"), "curvature_coords"),
    ("unhashable panel_order entry", lambda d: d["pattern"]["panel_order"].append([1]), "panel_order entry 6"),
    ("panel_order unknown", lambda d: d["pattern"]["panel_order"].append("hood"), "panel_order entry 6 .*'hood'"),
    ("stitch missing panel", _set(("pattern", "stitches", 3, 1, "panel"), "ghost"), "stitch 3: .*'ghost'"),
    ("stitch edge out of range", _set(("pattern", "stitches", 0, 0, "edge"), 8), "stitch 0: the edge of panel"),
    ("stitch a string", _set(("pattern", "stitches", 1), "front:0"), "stitch 1: must be a pair"),
    ("stitches an object", _set(("pattern", "stitches"), {"0": 1}), "pattern.stitches must be a list"),
    ("broken chain", _set((*P, "front", "edges", 2, "endpoints"), [6, 4]), "panel 'front': edges .* meet at vertex"),
    ("two loops", _set((*P, "lfsleeve", "edges"), [{"endpoints": [0, 1]}, {"endpoints": [1, 0]},
                                                   {"endpoints": [2, 3]}, {"endpoints": [3, 2]}]),
     "panel 'lfsleeve': edges 0, 1 close a loop without edge"),
    ("edge missing", lambda d: d["pattern"]["panels"]["front"]["edges"].pop(), "panel 'front': 7 edges for 8"),
]


@pytest.mark.parametrize(("mutate", "msg"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_specifications_name_the_file_and_the_element(tmp_path, mutate, msg):
    d = _raw()
    mutate(d)
    path = tmp_path / "bad_tee_specification.json"
    path.write_text(json.dumps(d).replace(str(HUGE), "1e400"))
    with pytest.raises(ValueError, match=msg) as info:
        load_garmentcode(path)
    assert str(info.value).startswith(f"{path}: ")


def test_a_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.json"):
        load_garmentcode(tmp_path / "missing.json")


def test_a_slip_past_the_checks_is_still_a_value_error_naming_the_file(tmp_path, monkeypatch):
    def broken(*args):
        raise KeyError("vertices")

    monkeypatch.setattr(garmentcode, "_panel", broken)
    with pytest.raises(ValueError, match=r"neurips21_tee_specification.json: malformed .*KeyError"):
        load_garmentcode(TEE)


# ---- random mutations ----

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**30), 10**30) | st.sampled_from([10**400, -(10**400)])
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=8,
)
ODD_NUMBERS = [0, -1, -50.0, 1e9, -1e308, 1e308, math.nan, math.inf, -math.inf, 10**400, 1e-300, 3.5, 7]


@st.composite
def mutated_tees(draw) -> dict:
    """The tee with 1 to 3 of: a node anywhere replaced by random JSON, a key or item deleted, a number made odd."""
    d = _raw()
    pick = random.Random(draw(st.integers(0, 2**63)))  # spreads the node choice over the tree's ~700 nodes
    for _ in range(draw(st.integers(1, 3))):
        tree = list(nodes(d))[1:]
        if not tree:
            break
        paths = [p for p, _ in tree]
        how = draw(st.sampled_from(["replace", "delete", "number"]))
        numbers = [p for p, v in tree if is_number(v)]
        path = pick.choice(numbers if how == "number" and numbers else paths)
        parent = _get(d, path[:-1])
        if how == "number" and numbers:
            parent[path[-1]] = draw(st.sampled_from(ODD_NUMBERS) | st.floats(-1e4, 1e4))
        elif how == "delete":
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(JSON)
    return d


def _get(d, path):
    for key in path:
        d = d[key]
    return d


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=mutated_tees())
def test_random_mutations_load_cleanly_or_raise_value_errors(tmp_path_factory, spec):
    path = tmp_path_factory.getbasetemp() / "mutated_tee_specification.json"
    path.write_text(json.dumps(spec))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # seam-length warnings are allowed
        try:
            pattern = load_garmentcode(path)
        except (ValueError, FileNotFoundError) as exc:
            assert str(path) in str(exc)
            return
        assert isinstance(pattern, Pattern)
        pattern.validate()
        for panel in pattern.panels:
            assert _signed_area(panel.outline()) > 0  # counter-clockwise


def test_a_rotation_far_beyond_a_turn_is_refused(tmp_path):
    spec = json.loads(TEE.read_text())
    first = next(iter(spec["pattern"]["panels"]))
    spec["pattern"]["panels"][first]["rotation"] = [0.0, 1e9, 0.0]
    path = tmp_path / "spun.json"
    path.write_text(json.dumps(spec))
    with pytest.raises(ValueError, match="spun.json.*3600 degrees"):
        load_garmentcode(path)
