"""Mutated DXF files: the reader returns a pattern or raises the project's own errors (ValueError,
FileNotFoundError), never a library's exception."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from diffgi.garment.io.dxf import read_dxf

sys.path.insert(0, str(Path(__file__).resolve().parent))
import dxf_corpus  # noqa: E402
from dxf_corpus import crowded_piece  # noqa: E402


def _seed_pairs() -> tuple[list[str], list[list[str]]]:
    """The seed file's lines before its BLOCKS section, and the (group code, value) pairs from there on."""
    with tempfile.TemporaryDirectory() as tmp:
        doc = dxf_corpus._doc(5, "METRIC", {"Sample Size": "38"})
        for size in ("36", "38"):
            dxf_corpus._skirt_block(doc, f"SKIRT_{size}", "lines_arcs", texts=["Piece Name: SKIRT", f"Size: {size}"])
        dxf_corpus._polygon_block(doc, "FRONT", dxf_corpus.HALF_BODICE, ["Piece Name: FRONT", "Quantity: 2"],
                                  mirror=True)
        path = Path(tmp) / "seed.dxf"
        doc.saveas(path)
        lines = path.read_text().split("\n")
    start = next(i for i in range(0, len(lines) - 1, 2) if lines[i + 1] == "BLOCKS") - 2  # the "0 SECTION" pair
    body = lines[start:]
    return lines[:start], [body[i:i + 2] for i in range(0, len(body) - 1, 2)]


HEAD, PAIRS = _seed_pairs()
VALUES = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e400", "0", "-1", "99999999999999999999",
                                    "", "LINE", "POINT", "SPLINE", "ARC", "LWPOLYLINE", "ENDBLK", "EOF", "8", "10",
                                    "Quantity: 1e9", "Size: ", "Units: ENGLISH", "Sample Size: 38", "1", "2", "6"]),
                    st.text(max_size=12).filter(lambda t: "\n" not in t and "\r" not in t),
                    st.integers(-10**20, 10**20).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr))
EDIT = st.tuples(st.sampled_from(["value", "code", "delete", "duplicate", "swap"]), st.integers(0, len(PAIRS) - 1),
                 VALUES)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(EDIT, min_size=1, max_size=6))
def test_a_mutated_file_reads_or_fails_with_the_projects_error(edits):
    pairs = [list(p) for p in PAIRS]
    for op, i, value in edits:
        i %= len(pairs)
        if op == "value":
            pairs[i][1] = value
        elif op == "code":
            pairs[i][0] = value
        elif op == "delete":
            del pairs[i]
        elif op == "duplicate":
            pairs[i:i] = [list(p) for p in pairs[i:i + 6]]
        else:
            j = (i * 7 + 3) % len(pairs)
            pairs[i], pairs[j] = pairs[j], pairs[i]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mutated.dxf"
        path.write_text("\n".join(HEAD + [x for p in pairs for x in p]), encoding="utf-8", errors="surrogateescape")
        try:
            got = read_dxf(path)
        except (ValueError, FileNotFoundError):
            return
        assert got.pattern.panels and all(len(p.vertices) >= 3 for p in got.pattern.panels)


@settings(max_examples=60, deadline=None)
@given(data=st.binary(max_size=3000))
def test_random_bytes_are_refused_cleanly(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bytes.dxf"
        path.write_bytes(b"  0\nSECTION\n" + data)
        with pytest.raises((ValueError, FileNotFoundError)):
            read_dxf(path)


def test_a_piece_with_thousands_of_turn_points_is_refused_with_a_message(tmp_path):
    with pytest.raises(ValueError, match="piece 'BOMB': 3000 corners on the outline"):
        read_dxf(crowded_piece(tmp_path / "bomb.dxf", 3000))


def test_a_large_file_with_a_crowded_piece_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    from diffgi.garment.io.dxf import reader

    parsed = []
    monkeypatch.setattr(reader, "_read_doc", lambda *a: parsed.append(a))
    monkeypatch.setattr(reader, "FAST_BYTES", 0)  # the pre-scan of large files, on a small one
    with pytest.raises(ValueError, match=r"piece 'BOMB' has 1200 points .* at most 1000"):
        monkeypatch.setattr(reader, "MAX_MARKS", 1000)
        read_dxf(crowded_piece(tmp_path / "bomb.dxf", 1200))
    assert parsed == []


def test_a_coordinate_far_out_is_refused_naming_the_piece(tmp_path):
    doc = dxf_corpus._doc(5, "METRIC")
    dxf_corpus._skirt_block(doc, "SKIRT", "closed")
    doc.blocks.get("SKIRT").add_point((1e9, 0.0), dxfattribs={"layer": "13"})  # a drill hole 10,000 km out
    doc.saveas(tmp_path / "far.dxf")
    with pytest.raises(ValueError, match="piece 'SKIRT': a drill hole lies beyond"):
        read_dxf(tmp_path / "far.dxf")


def test_a_huge_arc_is_refused_after_a_bounded_number_of_points(tmp_path, monkeypatch):
    """An arc of a 10^12 mm radius flattens to ~10^7 points at the reader's flatness: the reader stops at its limit
    (it drew them all before, for minutes, then refused)."""
    from ezdxf.path import Path as EzPath

    from diffgi.garment.io.dxf import geometry

    drawn = [0]
    flattening = EzPath.flattening

    def counted(self, *args, **kwargs):
        for v in flattening(self, *args, **kwargs):
            drawn[0] += 1
            yield v

    monkeypatch.setattr(EzPath, "flattening", counted)
    doc = dxf_corpus._doc(4, "METRIC")
    block = doc.blocks.new("HUGE")
    block.add_arc((0.0, 0.0), 1e12, 0.0, 90.0, dxfattribs={"layer": "1"})
    block.add_line((1e12, 0.0), (0.0, 0.0), dxfattribs={"layer": "1"})
    block.add_line((0.0, 0.0), (0.0, 1e12), dxfattribs={"layer": "1"})
    doc.modelspace().add_blockref("HUGE", (0, 0))
    doc.saveas(tmp_path / "huge.dxf")
    with pytest.raises(ValueError, match="flattens to more than"):
        read_dxf(tmp_path / "huge.dxf")
    assert 0 < drawn[0] <= geometry.MAX_POINTS + 1
