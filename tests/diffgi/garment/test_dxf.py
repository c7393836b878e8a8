"""DXF-AAMA/ASTM import as CAD systems write it (the generated corpus of ``dxf_corpus.py``), grading, units,
mirrored pieces, the kept marks and the export's round trip; the reader raises the project's own errors only."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from diffgi.garment.io import read_any
from diffgi.garment.io.dxf import load_dxf, read_dxf, save_dxf

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dxf_corpus  # noqa: E402

CM_TOL = 0.01  # 0.1 mm


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> dict:
    return dxf_corpus.build(tmp_path_factory.mktemp("dxf"))


STRUCTURES = ["closed_turn_points", "per_edge_turn_points", "lines_arcs_turn_points", "per_edge_no_turn_points",
              "lines_arcs_no_turn_points", "spline_no_turn_points", "inches_by_annotation", "inches_by_header",
              "mm_metric_no_header", "mm_header_says_cm", "mm_no_unit_at_all", "cm_no_unit_at_all", "graded_blocks",
              "mirrored_pieces", "annotation_only", "stray_entities"]


def test_the_corpus_holds_every_structure(corpus):
    assert sorted(corpus) == sorted(STRUCTURES)


@pytest.mark.parametrize("structure", STRUCTURES)
def test_every_structure_imports_at_its_true_size(corpus, structure):
    path, truth = corpus[structure]
    got = read_dxf(path)
    assert got.units.name == truth.units, got.units
    assert got.sizes == truth.sizes and got.size == truth.size
    by_name = {p.name: p for p in got.pattern.panels}
    assert sorted(by_name) == sorted(truth.outlines)
    for name, outline in truth.outlines.items():
        panel = by_name[name]
        assert panel.problem() is None, (name, panel.problem())
        pts = panel.outline(0.02)
        assert np.abs(np.ptp(pts, axis=0) - np.ptp(outline, axis=0)).max() < CM_TOL, name
        true = Polygon(outline)
        assert abs(Polygon(pts).area - true.area) < CM_TOL * true.length, name
        x, y = pts.T
        assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise


def test_turn_points_or_the_geometry_give_the_corners(corpus):
    for structure in ("closed_turn_points", "per_edge_turn_points", "lines_arcs_turn_points",
                      "per_edge_no_turn_points", "lines_arcs_no_turn_points", "spline_no_turn_points"):
        (panel,) = load_dxf(corpus[structure][0]).panels
        corners = {(round(x, 4), round(y, 4)) for x, y in panel.vertices}
        assert corners == {dxf_corpus.P0, dxf_corpus.P1, dxf_corpus.P2, dxf_corpus.P3}, structure
        kinds = sorted(e.kind for e in panel.edges)
        assert kinds == ["line", "line", "line", "polyline"], (structure, kinds)


def test_notches_grain_and_drill_holes_are_kept(corpus):
    (panel,) = load_dxf(corpus["lines_arcs_no_turn_points"][0]).panels
    (k, t), = panel.notches
    assert panel.vertices[k] == pytest.approx(dxf_corpus.P0) and t == pytest.approx(0.5)
    assert np.allclose(panel.grain_line, ((25.0, 5.0), (25.0, 45.0)))
    assert np.allclose(panel.drill_holes, [(25.0, 25.0)])
    assert panel.quantity == 1 and "Category: SHELL" in panel.annotation


def test_a_graded_file_lists_its_sizes_and_reads_the_sample_or_the_asked_size(corpus):
    path, _ = corpus["graded_blocks"]
    sample = read_dxf(path)
    assert sample.sizes == ["34", "36", "38", "40", "42"] and sample.size == sample.sample_size == "38"
    assert len(sample.pattern.panels) == 4  # never every size as panels
    big = read_dxf(path, size="42")
    w38 = np.ptp(sample.pattern.panel("FRONT").outline(), axis=0)
    w42 = np.ptp(big.pattern.panel("FRONT").outline(), axis=0)
    assert w42 == pytest.approx(w38 * 1.06 / 1.0, rel=1e-6)
    with pytest.raises(ValueError, match="no size '44'; the file has sizes 34, 36, 38, 40, 42"):
        read_dxf(path, size="44")
    with pytest.raises(ValueError, match="not graded"):
        read_dxf(corpus["closed_turn_points"][0], size="38")


def test_a_graded_file_without_a_sample_size_reads_its_middle_size_and_says_so(tmp_path):
    doc = dxf_corpus._doc(5, "METRIC")
    for i, size in enumerate(["S", "M", "L"]):
        dxf_corpus._skirt_block(doc, f"FRONT_{size}", "closed", scale=1 + 0.05 * i,
                                texts=["Piece Name: FRONT", f"Size: {size}"])
    doc.saveas(tmp_path / "g.dxf")
    got = read_dxf(tmp_path / "g.dxf")
    assert got.sizes == ["S", "M", "L"] and got.size == "M"
    assert any("no sample size" in w for w in got.warnings)


def test_mirrored_pairs_and_pieces_on_the_fold(corpus):
    got = read_dxf(corpus["mirrored_pieces"][0])
    sleeve, copy, front = (got.pattern.panel(n) for n in ("SLEEVE", "SLEEVE_mirrored", "FRONT"))
    assert sleeve.quantity == 2 and copy.mirror_of == "SLEEVE"
    a, b = sleeve.outline(), copy.outline()
    assert Polygon(a).area == pytest.approx(Polygon(b).area)
    # the copy is the mirror image: reflecting it back gives the sleeve's outline
    back = b * [-1.0, 1.0]
    back += a.min(axis=0) - back.min(axis=0)
    assert Polygon(back).symmetric_difference(Polygon(a)).area < 1e-6
    # the half on the fold is unfolded: twice the area, symmetric about x = 0, the fold line kept
    half = Polygon(dxf_corpus.HALF_BODICE)
    assert Polygon(front.outline()).area == pytest.approx(2 * half.area)
    assert np.allclose(front.mirror_line, ((0.0, 0.0), (0.0, 50.0)))


def test_the_export_round_trips_marks_mirrors_and_curves(corpus, tmp_path):
    first = read_dxf(corpus["mirrored_pieces"][0]).pattern
    skirt = load_dxf(corpus["lines_arcs_no_turn_points"][0])
    pattern = first.__class__("mixed", first.panels + skirt.panels)
    save_dxf(tmp_path / "out.dxf", pattern)
    back = load_dxf(tmp_path / "out.dxf")
    assert back.panel_names == pattern.panel_names  # the pair comes back as a pair, the half unfolded once
    for p, q in zip(pattern.panels, back.panels, strict=True):
        assert Polygon(q.outline()).symmetric_difference(Polygon(p.outline())).area < CM_TOL * Polygon(
            p.outline()).length, p.name
        assert len(q.notches) == len(p.notches) and np.allclose(q.drill_holes, p.drill_holes)
        assert (q.grain_line is None) == (p.grain_line is None) and q.quantity == p.quantity
        assert q.mirror_of == p.mirror_of and q.annotation == p.annotation and q.label == p.label
        assert (q.mirror_line is None) == (p.mirror_line is None)


def test_curve_points_make_smooth_edges_through_them(tmp_path):
    doc = dxf_corpus._doc(5, "METRIC")
    b = doc.blocks.new(name="YOKE")
    curve = [(40.0, 10.0), (36.0, 16.0), (30.0, 19.0), (22.0, 20.0)]
    outline = [(0.0, 0.0), (40.0, 0.0), *curve, (0.0, 20.0)]
    b.add_lwpolyline(outline, format="xy", close=True, dxfattribs={"layer": "1"})
    for q in [(0.0, 0.0), (40.0, 0.0), (40.0, 10.0), (22.0, 20.0), (0.0, 20.0)]:
        b.add_point(q, dxfattribs={"layer": "2"})
    for q in curve[1:-1]:
        b.add_point(q, dxfattribs={"layer": "3"})
    b.add_text("Piece Name: YOKE", dxfattribs={"layer": "1"})
    doc.modelspace().add_blockref("YOKE", (0, 0))
    doc.saveas(tmp_path / "yoke.dxf")
    (panel,) = load_dxf(tmp_path / "yoke.dxf").panels
    spline = [e for e in panel.edges if e.kind == "spline"]
    assert len(panel.vertices) == 5 and len(spline) == 1 and spline[0].controls == tuple(curve[1:-1])
    k = [e.kind for e in panel.edges].index("spline")
    pts = panel.edge_points(k, 0.1)
    assert all(np.linalg.norm(pts - q, axis=1).min() < 1e-9 for q in curve)  # through every curve point
    turn = np.degrees(np.abs(np.diff(np.unwrap(np.arctan2(*np.diff(pts, axis=0).T[::-1])))))
    assert turn.max() < 5.0  # smooth: no kinks at the curve points (a polyline turns ~20 degrees there)
    save_dxf(tmp_path / "again.dxf", load_dxf(tmp_path / "yoke.dxf"))
    assert load_dxf(tmp_path / "again.dxf").panels[0].edges == panel.edges


def test_the_library_noise_stays_out_of_the_terminal(tmp_path):
    """ezdxf's recover mode logs a warning per repaired value; the CLI prints only its own lines."""
    src = tmp_path / "ok.dxf"
    doc = dxf_corpus._doc(5, "METRIC")
    dxf_corpus._skirt_block(doc, "SKIRT", "closed")
    doc.saveas(src)
    text = src.read_text()
    entities = text.index("ENTITIES")
    broken = text[:entities] + re.sub(r"\n 70\n(\d+)\n", r"\n 70\n \1.0x\n", text[entities:], count=3)
    assert broken != text
    bad = tmp_path / "recovered.dxf"
    bad.write_text(broken)
    r = subprocess.run([sys.executable, "-m", "diffgi.cli", "info", str(bad)], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "SKIRT" in r.stdout


def test_info_json_names_format_units_sizes_panels_seams_and_warnings(corpus):
    path, _ = corpus["graded_blocks"]
    r = subprocess.run([sys.executable, "-m", "diffgi.cli", "info", str(path), "--json", "--size", "36"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["format"] == "dxf" and d["units"] == "mm" and d["sizes"] == ["34", "36", "38", "40", "42"]
    assert d["size"] == "36" and d["seams"] == 0 and isinstance(d["warnings"], list)
    front = next(p for p in d["panels"] if p["name"] == "FRONT")
    w, h = np.ptp(dxf_corpus.skirt_truth(), axis=0) * 0.97
    assert front["width_cm"] == pytest.approx(w, abs=CM_TOL) and front["height_cm"] == pytest.approx(h, abs=CM_TOL)
    assert front["area_cm2"] == pytest.approx(Polygon(dxf_corpus.skirt_truth()).area * 0.97**2, rel=1e-3)
    text = subprocess.run([sys.executable, "-m", "diffgi.cli", "info", str(path)], capture_output=True, text=True)
    assert "sizes: 34 36 [38] 40 42" in text.stdout and "FRONT" in text.stdout


def test_info_refuses_a_missing_size_in_one_line(corpus):
    r = subprocess.run([sys.executable, "-m", "diffgi.cli", "info", str(corpus["graded_blocks"][0]), "--size", "99"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "sizes 34, 36" in r.stderr


def test_read_any_says_the_dxf_units_and_sizes(corpus):
    got = read_any(corpus["inches_by_annotation"][0])
    assert got.format == "dxf" and got.units == "in" and got.units_source == "annotation" and got.sizes == []
