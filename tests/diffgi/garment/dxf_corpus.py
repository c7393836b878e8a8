"""A corpus of DXF pattern files in the structures CAD systems write, made with ezdxf, with the true geometry of
every piece (cm) to check an import against.

Structures: one closed polyline with bulges; a polyline per edge; lines and arcs; splines; with and without turn
points; curve points; graded blocks (one block per size) with a sample size; inches, millimetres, centimetres
(said by the annotation, the header, both in disagreement, or nothing); a piece cut as a mirrored pair
(``Quantity: 2``); a half cut on the fold (mirror line); pieces known by their annotation only; stray entities
(title block, texts, points and lines on other layers, a stray line on layer 1, an inserted symbol).

``python tests/diffgi/garment/dxf_corpus.py`` writes the corpus to a temporary folder, imports every file and
prints the table: structure -> pieces found, size error (mm), units found.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# a skirt-like piece (cm): bottom, right side, a concave arc for the waist, left side
ARC_C, ARC_R = np.array([25.0, 95.0]), float(np.hypot(17.0, 40.0))
P0, P1, P2, P3 = (0.0, 0.0), (50.0, 0.0), (42.0, 55.0), (8.0, 55.0)
A_START = float(np.degrees(np.arctan2(P3[1] - ARC_C[1], P3[0] - ARC_C[0]))) % 360  # at P3
A_END = float(np.degrees(np.arctan2(P2[1] - ARC_C[1], P2[0] - ARC_C[0]))) % 360  # at P2


def _arc_points(n: int) -> np.ndarray:
    """The waist arc from P2 to P3 (clockwise, through its lowest point)."""
    a = np.radians(np.linspace(A_END, A_START, n))
    return ARC_C + ARC_R * np.stack([np.cos(a), np.sin(a)], axis=1)


def skirt_truth() -> np.ndarray:
    """The skirt piece's exact outline, densely sampled (counter-clockwise)."""
    return np.concatenate([[P0, P1], _arc_points(20001)])


def _bspline_truth(ctrl: np.ndarray, n: int = 20001) -> np.ndarray:
    from scipy.interpolate import BSpline

    k = 3
    knots = np.concatenate([[0.0] * k, np.arange(len(ctrl) - k + 1, dtype=float), [len(ctrl) - k] * k])
    return BSpline(knots, ctrl, k)(np.linspace(0.0, len(ctrl) - k, n))


SPLINE_CTRL = np.array([P2, (36.0, 51.0), (25.0, 49.0), (14.0, 51.0), P3])


def spline_truth() -> np.ndarray:
    return np.concatenate([[P0, P1], _bspline_truth(SPLINE_CTRL)])


# an asymmetric sleeve-like piece (cut as a pair) and a half bodice cut on the fold (fold edge on x = 0)
SLEEVE = np.array([(0.0, 0.0), (30.0, 0.0), (34.0, 38.0), (17.0, 46.0), (-4.0, 36.0)])
HALF_BODICE = np.array([(0.0, 0.0), (24.0, 0.0), (26.0, 44.0), (14.0, 52.0), (0.0, 50.0)])


@dataclass
class Truth:
    """What a file holds: per piece name its true outline (cm), and the file's unit."""

    outlines: dict[str, np.ndarray]
    units: str
    sizes: list[str] = field(default_factory=list)
    size: str | None = None


def _bulge_of_waist() -> float:
    theta = 2 * np.arcsin(np.linalg.norm(np.subtract(P2, P3)) / 2 / ARC_R)
    return -float(np.tan(theta / 4))  # clockwise from P2 to P3


def _doc(insunits: int | None = None, units_text: str | None = None, style: dict | None = None):
    import ezdxf

    doc = ezdxf.new("R2000", units=insunits or 0)
    if insunits is None:  # no unit at all in the header
        for var in ("$INSUNITS", "$MEASUREMENT"):
            if var in doc.header:
                del doc.header[var]
    for layer in ("1", "2", "3", "4", "6", "7", "8", "13", "15"):
        doc.layers.add(layer)
    msp = doc.modelspace()
    lines = ([f"Units: {units_text}"] if units_text else []) + [f"{k}: {v}" for k, v in (style or {}).items()]
    for i, text in enumerate(lines):
        msp.add_text(text, height=1.0, dxfattribs={"layer": "1", "insert": (0.0, -10.0 - 2 * i)})
    return doc


def _texts(block, lines: list[str]) -> None:
    for i, t in enumerate(lines):
        block.add_text(t, height=1.0, dxfattribs={"layer": "1", "insert": (5.0, 20.0 - 2 * i)})


def _skirt_block(doc, name: str, form: str, scale: float = 1.0, turns: bool = True, texts=None) -> None:
    """The skirt piece as ``form``: "closed" (one closed polyline with a bulge), "per_edge" (a polyline per edge,
    the waist as a fine polyline), "lines_arcs" (LINEs and an ARC), "spline" (LINEs and a SPLINE)."""
    b = doc.blocks.new(name=name)
    s = scale
    lay = {"layer": "1"}
    if form == "closed":
        b.add_lwpolyline([(P0[0] * s, P0[1] * s, 0), (P1[0] * s, P1[1] * s, 0), (P2[0] * s, P2[1] * s,
                          _bulge_of_waist()), (P3[0] * s, P3[1] * s, 0)], format="xyb", close=True, dxfattribs=lay)
    elif form == "per_edge":  # out of order and some reversed, as exports write them
        b.add_lwpolyline([tuple(np.multiply(P3, s)), tuple(np.multiply(P0, s))], format="xy", dxfattribs=lay)
        b.add_lwpolyline([tuple(q * s) for q in _arc_points(41)[::-1]], format="xy", dxfattribs=lay)
        b.add_lwpolyline([tuple(np.multiply(P1, s)), tuple(np.multiply(P0, s))], format="xy", dxfattribs=lay)
        b.add_lwpolyline([tuple(np.multiply(P1, s)), tuple(np.multiply(P2, s))], format="xy", dxfattribs=lay)
    elif form == "lines_arcs":
        for a, c in ((P0, P1), (P2, P1), (P3, P0)):
            b.add_line(tuple(np.multiply(a, s)), tuple(np.multiply(c, s)), dxfattribs=lay)
        b.add_arc(tuple(ARC_C * s), ARC_R * s, A_START, A_END, dxfattribs=lay)
    elif form == "spline":
        for a, c in ((P0, P1), (P1, P2), (P3, P0)):
            b.add_line(tuple(np.multiply(a, s)), tuple(np.multiply(c, s)), dxfattribs=lay)
        knots = [0, 0, 0, 0, 1, 2, 2, 2, 2]
        b.add_open_spline([tuple(q * s) for q in SPLINE_CTRL], degree=3, knots=knots, dxfattribs=lay)
    else:
        raise ValueError(form)
    if turns:
        for q in (P0, P1, P2, P3):
            b.add_point(tuple(np.multiply(q, s)), dxfattribs={"layer": "2"})
    b.add_point((25.0 * s, 0.0), dxfattribs={"layer": "4"})  # a notch mid-hem
    b.add_line((25.0 * s, 5.0 * s), (25.0 * s, 45.0 * s), dxfattribs={"layer": "7"})
    b.add_point((25.0 * s, 25.0 * s), dxfattribs={"layer": "13"})
    _texts(b, texts if texts is not None else [f"Piece Name: {name}", "Quantity: 1", "Category: SHELL"])
    doc.modelspace().add_blockref(name, (0, 0))


def _polygon_block(doc, name: str, pts: np.ndarray, texts: list[str], mirror: bool = False, s: float = 1.0) -> None:
    b = doc.blocks.new(name=name)
    b.add_lwpolyline([tuple(q * s) for q in pts], format="xy", close=True, dxfattribs={"layer": "1"})
    for q in pts:
        b.add_point(tuple(q * s), dxfattribs={"layer": "2"})
    if mirror:
        b.add_line((0.0, 0.0), (0.0, 50.0 * s), dxfattribs={"layer": "6"})
    _texts(b, texts)
    doc.modelspace().add_blockref(name, (0, 0))


def crowded_piece(path: Path, n: int) -> Path:
    """A DXF file of one piece (block ``BOMB``): an ellipse of ``n`` outline vertices with a turn point on each."""
    import ezdxf

    doc = ezdxf.new("R2000", units=5)
    block = doc.blocks.new("BOMB")
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.stack([50 * np.cos(t), 30 * np.sin(t)], axis=1)
    block.add_lwpolyline([tuple(p) for p in pts], format="xy", close=True, dxfattribs={"layer": "1"})
    for p in pts:
        block.add_point(tuple(p), dxfattribs={"layer": "2"})
    doc.modelspace().add_blockref("BOMB", (0, 0))
    doc.saveas(path)
    return path


def build(folder: Path) -> dict[str, tuple[Path, Truth]]:
    """Write every corpus file into ``folder``; ``{structure: (file, truth)}``."""
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, tuple[Path, Truth]] = {}

    def save(key: str, doc, truth: Truth) -> None:
        path = folder / f"{key}.dxf"
        doc.saveas(path)
        out[key] = (path, truth)

    skirt = {"SKIRT": skirt_truth()}
    for form in ("closed", "per_edge", "lines_arcs"):
        doc = _doc(5, "METRIC")
        _skirt_block(doc, "SKIRT", form)
        save(f"{form}_turn_points", doc, Truth(skirt, "cm"))
    doc = _doc(5, "METRIC")
    _skirt_block(doc, "SKIRT", "per_edge", turns=False)
    save("per_edge_no_turn_points", doc, Truth(skirt, "cm"))
    doc = _doc(5, "METRIC")
    _skirt_block(doc, "SKIRT", "lines_arcs", turns=False)
    save("lines_arcs_no_turn_points", doc, Truth(skirt, "cm"))
    doc = _doc(5, "METRIC")
    _skirt_block(doc, "SKIRT", "spline", turns=False)
    save("spline_no_turn_points", doc, Truth({"SKIRT": spline_truth()}, "cm"))
    # units
    doc = _doc(None, "ENGLISH")
    _skirt_block(doc, "SKIRT", "closed", scale=1 / 2.54)
    save("inches_by_annotation", doc, Truth(skirt, "in"))
    doc = _doc(1, None)
    _skirt_block(doc, "SKIRT", "lines_arcs", scale=1 / 2.54)
    save("inches_by_header", doc, Truth(skirt, "in"))
    doc = _doc(None, "METRIC")
    _skirt_block(doc, "SKIRT", "per_edge", scale=10.0, turns=False)
    save("mm_metric_no_header", doc, Truth(skirt, "mm"))
    doc = _doc(5, "METRIC")  # a header that disagrees with the coordinates (mm)
    _skirt_block(doc, "SKIRT", "closed", scale=10.0)
    save("mm_header_says_cm", doc, Truth(skirt, "mm"))
    doc = _doc(None, None)
    _skirt_block(doc, "SKIRT", "closed", scale=10.0)
    save("mm_no_unit_at_all", doc, Truth(skirt, "mm"))
    doc = _doc(None, None)
    _skirt_block(doc, "SKIRT", "closed")
    save("cm_no_unit_at_all", doc, Truth(skirt, "cm"))
    # graded: 4 pieces x 5 sizes, each size 3% bigger than the one before
    sizes = ["34", "36", "38", "40", "42"]
    doc = _doc(4, "METRIC", {"Style Name": "GRADED SKIRT", "Sample Size": "38"})
    for i, size in enumerate(sizes):
        g = 1.0 + 0.03 * (i - 2)
        for piece in ("FRONT", "BACK", "FACING", "POCKET"):
            k = {"FRONT": 1.0, "BACK": 1.05, "FACING": 0.3, "POCKET": 0.25}[piece]
            _skirt_block(doc, f"{piece}_{size}", "closed", scale=10.0 * g * k,
                         texts=[f"Piece Name: {piece}", f"Size: {size}", "Quantity: 1"])
    truth = {p: skirt_truth() * {"FRONT": 1.0, "BACK": 1.05, "FACING": 0.3, "POCKET": 0.25}[p]
             for p in ("FRONT", "BACK", "FACING", "POCKET")}
    save("graded_blocks", doc, Truth(truth, "mm", sizes, "38"))
    # mirrored: a pair (Quantity: 2) and a half on the fold
    doc = _doc(5, "METRIC")
    _polygon_block(doc, "SLEEVE", SLEEVE, ["Piece Name: SLEEVE", "Quantity: 2"])
    _polygon_block(doc, "FRONT", HALF_BODICE, ["Piece Name: FRONT", "Quantity: 1"], mirror=True)
    mirrored = SLEEVE * [-1.0, 1.0]
    save("mirrored_pieces", doc, Truth({"SLEEVE": SLEEVE, "SLEEVE_mirrored": mirrored,
                                        "FRONT": np.concatenate([HALF_BODICE, HALF_BODICE[1:-1][::-1] * [-1, 1]])},
                                       "cm"))
    # pieces known by their annotation only (block names say nothing, no turn points, units in the text)
    doc = _doc(None, "METRIC", {"Style Name": "ANNOTATED"})
    _skirt_block(doc, "B001", "per_edge", turns=False, texts=["Piece Name: FRONT SKIRT", "Quantity: 1"])
    _skirt_block(doc, "B002", "lines_arcs", turns=False, texts=["Piece Name: BACK SKIRT", "Quantity: 1"])
    save("annotation_only", doc, Truth({"FRONT SKIRT": skirt_truth(), "BACK SKIRT": skirt_truth()}, "cm"))
    # stray entities
    doc = _doc(5, "METRIC")
    _skirt_block(doc, "SKIRT", "closed")
    title = doc.blocks.new(name="TITLE")
    title.add_text("Company: ACME", dxfattribs={"layer": "15"})
    title.add_line((0, 0), (10, 0), dxfattribs={"layer": "0"})
    msp = doc.modelspace()
    msp.add_blockref("TITLE", (200, 0))
    msp.add_text("Marker: 1", dxfattribs={"layer": "0", "insert": (100, 100)})
    msp.add_point((300, 300), dxfattribs={"layer": "99"})
    msp.add_circle((150, 150), 3.0, dxfattribs={"layer": "0"})
    doc.blocks.get("SKIRT").add_line((100.0, 100.0), (110.0, 100.0), dxfattribs={"layer": "1"})  # stray on layer 1
    save("stray_entities", doc, Truth(skirt, "cm"))
    return out


def measure(path: Path, truth: Truth) -> dict:
    """Import ``path`` and compare with the truth: pieces found, worst size error (mm), units found."""
    from shapely.geometry import Polygon

    from diffgi.garment.io.dxf import read_dxf

    got = read_dxf(path)
    by_name = {p.name: p for p in got.pattern.panels}
    size_err, area_err = 0.0, 0.0
    for name, outline in truth.outlines.items():
        panel = by_name[name]
        pts = panel.outline(0.05)
        w_true, h_true = np.ptp(outline, axis=0)
        w, h = np.ptp(pts, axis=0)
        size_err = max(size_err, abs(w - w_true) * 10, abs(h - h_true) * 10)
        true_area = Polygon(outline).area
        area_err = max(area_err, abs(Polygon(pts).area - true_area) / Polygon(outline).length * 10)
    return {"pieces": len(got.pattern.panels), "expected": len(truth.outlines), "size_err_mm": size_err,
            "area_err_mm": area_err, "units": got.units.name, "units_source": got.units.source,
            "sizes": got.sizes, "size": got.size, "warnings": got.warnings}


def main() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        corpus = build(Path(tmp))
        print("| structure | pieces found | size error (mm) | area error / perimeter (mm) | units found |")
        print("|---|---|---|---|---|")
        for key, (path, truth) in corpus.items():
            m = measure(path, truth)
            print(f"| {key} | {m['pieces']} of {m['expected']} | {m['size_err_mm']:.4f} | {m['area_err_mm']:.4f} | "
                  f"{m['units']} ({m['units_source']}) |")


if __name__ == "__main__":
    main()
