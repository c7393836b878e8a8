"""Malformed OBJ files: ``read_obj`` returns a valid mesh or raises the project's own errors (ValueError,
FileNotFoundError, OSError) naming the file (and the line), never a library's exception."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from diffgi import obj_io
from diffgi.obj_io import read_obj

CLEAN = (ValueError, FileNotFoundError, OSError)
TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


def _seed() -> str:
    """A 3 x 3 quad grid in two groups with UVs, and a stitch line."""
    lines = [f"v {x} {y} {0.1 * x * y}" for y in range(4) for x in range(4)]
    lines += [f"vt {x / 3} {y / 3}" for y in range(4) for x in range(4)]
    for g in range(2):
        lines.append(f"g panel_{g}")
        for y in range(3):
            for x in range(g, 3, 2):
                a = 1 + x + 4 * y
                lines.append(f"f {a}/{a} {a + 1}/{a + 1} {a + 5}/{a + 5} {a + 4}/{a + 4}")
    return "\n".join([*lines, "l 1 2 3", ""])


SEED = _seed()


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        (TRI + "f 1 2 9223372036854775808\n", r":4: malformed 'f' line: vertex index 9223372036854775808 is out of "),
        (TRI + "f 1 2 99999999999999999999\n", ":4: malformed 'f' line: vertex index 99999999999999999999 is out"),
        (TRI + "f 1 2 -9223372036854775809\n", ":4: malformed 'f' line: vertex index -9223372036854775809 is out"),
        (TRI + "f 0 1 2\n", ":4: malformed 'f' line: vertex index 0 is out of range .OBJ indices start at 1"),
        (TRI + "f 1 2 -4\n", ":4: malformed 'f' line: vertex index -4 reaches before the first of the 3"),
        (TRI + "f 1 2 3.0\n", ":4: malformed 'f' line: vertex index '3.0' is not a whole number"),
        (TRI + "f 1 2 nan\n", ":4: malformed 'f' line: vertex index 'nan' is not a whole number"),
        (TRI + "vt 0 0\nf 1/1 2/1 3/2\n", "a UV index is outside the UV list"),
        (TRI + "vt 0 0\nf 1/1 2/99999999999999999999 3/1\n", ":5: malformed 'f' line: texture coordinate index 9"),
        (TRI + "f 1 2 4\n", "a face index is outside 0..2"),
        (TRI + "f 1 2\n", ":4: malformed 'f' line: a face needs at least three corners"),
        ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", ":3: malformed 'v' line: vertex 2 has a NaN or infinite"),
        ("v 0 0 0\nv 1 inf 0\nv 0 1 0\nf 1 2 3\n", ":2: malformed 'v' line: vertex 1 has a NaN or infinite"),
        ("v 0 0 0\nv 1 1e400 0\nv 0 1 0\nf 1 2 3\n", ":2: malformed 'v' line: vertex 1 has a NaN"),
        ("v 0 0 0\nv 1 1e300 0\nv 0 1 0\nf 1 2 3\n", r"or one beyond ±1e\+09"),
        ("v 0 0 x\n", ":1: malformed 'v' line: could not convert string to float"),
        ("v 0 0\n", ":1: malformed 'v' line: a vertex needs three coordinates"),
        (TRI + "vt 0 nan\nf 1/1 2/1 3/1\n", ":4: malformed 'vt' line: texture coordinate 0 has a NaN"),
        (TRI + "vt 0\n", ":4: malformed 'vt' line: a texture coordinate needs two values"),
        (TRI + "vt 0 0\nf 1/1 2 3/1\n", "some corners of a face have UVs and others not"),
        (TRI + "f 1 2 3\nl 1 0\n", ":5: malformed 'l' line: vertex index 0 is out of range"),
        (TRI + "f 1 2 3\nl 1\n", ":5: malformed 'l' line: a line needs at least two vertices"),
        (TRI + "f 1 2 3\nl 1 7\n", "an 'l' line names a vertex outside 1..3"),
        (TRI, "the mesh is empty"),
    ],
)
def test_malformed_lines_are_refused_naming_the_file_and_line(tmp_path, text, msg):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(ValueError, match=msg) as info:
        read_obj(path)
    assert str(info.value).startswith(f"{path}")


def test_the_seed_reads_as_its_grid(tmp_path):
    path = tmp_path / "grid.obj"
    path.write_text(SEED)
    mesh = read_obj(path)
    assert mesh.verts_v3.shape == (16, 3) and mesh.faces_f3.shape == (18, 3) and mesh.uvs_t2.shape == (16, 2)
    assert mesh.group_names == ["panel_0", "panel_1"] and np.bincount(mesh.face_groups_f).tolist() == [12, 6]
    assert mesh.lines_e2.tolist() == [[0, 1], [1, 2]]
    assert mesh.faces_f3[0].tolist() == [0, 1, 5] and mesh.verts_v3[15].tolist() == pytest.approx([3, 3, 0.9])


def test_counts_are_capped_while_reading(tmp_path, monkeypatch):
    monkeypatch.setattr(obj_io, "MAX_ELEMENTS", 4)
    path = tmp_path / "many.obj"
    path.write_text("v 0 0 0\n" * 5 + "f 1 2 3\n")
    with pytest.raises(ValueError, match="many.obj:5: malformed 'v' line: more than 4 vertices"):
        read_obj(path)
    path.write_text("v 0 0 0\n" * 4 + "f 1 2 3 4 1 2 3\n")  # one polygon fans into 5 triangles
    with pytest.raises(ValueError, match="many.obj:5: malformed 'f' line: more than 4"):
        read_obj(path)
    path.write_text(TRI + "f 1 2 5\n")  # an index beyond the cap is refused on its line
    with pytest.raises(ValueError, match="many.obj:4: .*vertex index 5 is out of range"):
        read_obj(path)


def test_a_file_too_large_is_refused_before_it_is_read(tmp_path, monkeypatch):
    path = tmp_path / "big.obj"
    path.write_text(TRI + "f 1 2 3\n")
    assert len(read_obj(path).faces_f3) == 1
    monkeypatch.setattr(obj_io, "MAX_OBJ_BYTES", 16)
    with pytest.raises(ValueError, match="big.obj: 0.0 GiB is larger than"):
        read_obj(path)


def test_unreadable_bytes_are_replaced_not_raised(tmp_path):
    path = tmp_path / "latin.obj"
    path.write_bytes(TRI.encode() + b"g caf\xe9\nf 1 2 3\n")
    assert read_obj(path).group_names == ["caf\ufffd"]


# -- line and token mutations --------------------------------------------------------------------------------
TOKENS = st.sampled_from(["nan", "inf", "-inf", "0", "-0", "1", "-1", "-99", "2", "17", "1e400", "1e300",
                          "9223372036854775808", "99999999999999999999", "1/2/3", "1//2", "//", "/", "1/", "x",
                          "v", "vt", "f", "l", "g", "", "0.5", "3/-1"]) | st.integers(-40, 40).map(str)
LINES = st.sampled_from(["f 1 2", "f 1 2 3 4 5 6", "v 1", "vt", "g", "f -99 1 2", "l 1", "f 0 1 2", "v nan 0 0",
                         "vt inf 0", "f 1/1 2/2 3/99", "l 1 99999999999999999999", "f 1 2 9223372036854775807",
                         "o other", "# comment", "v 1e9 0 0", "vt 0 0 0"])
INDEX = st.sampled_from(["0", "-0", "-99", "17", "1.5", "x", "nan", "", "9223372036854775807", "99999999999999999999",
                         "9223372036854775808", "-9223372036854775809", "18446744073709551616", "1" + "0" * 30])
EDIT = st.tuples(st.sampled_from(["token", "delete", "insert", "truncate", "duplicate", "index"]), TOKENS | LINES,
                 INDEX)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(EDIT, min_size=1, max_size=6), rng=st.randoms(use_true_random=True))
def test_a_mutated_file_reads_as_a_valid_mesh_or_fails_cleanly(edits, rng):
    lines = SEED.split("\n")
    for op, value, index in edits:  # where: uniform over the lines (and tokens), so the faces at the end are hit too
        i = rng.randrange(len(lines))
        tokens = lines[i].split()
        corners = [k for k, line in enumerate(lines) if line[:2] in ("f ", "l ")]
        if op == "index" and corners:  # one index of one corner of a face or stitch line
            k = rng.choice(corners)
            tokens = lines[k].split()
            c = rng.randrange(1, len(tokens)) if len(tokens) > 1 else 0
            fields = tokens[c].split("/")
            fields[rng.randrange(len(fields))] = index
            tokens[c] = "/".join(fields)
            lines[k] = " ".join(tokens)
        elif op == "token" and tokens:
            tokens[rng.randrange(len(tokens))] = value
            lines[i] = " ".join(tokens)
        elif op == "delete":
            del lines[i]
        elif op == "insert":
            lines.insert(i, value)
        elif op == "truncate":
            lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)]
        else:
            lines[i:i] = lines[i:i + 3]
        lines = lines or [""]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mutated.obj"
        path.write_text("\n".join(lines))
        try:
            mesh = read_obj(path)
        except CLEAN as exc:
            assert str(path) in str(exc)
            return
    mesh.validate("mutated")
    v, f = mesh.verts_v3, mesh.faces_f3
    assert v.dtype == np.float64 and np.isfinite(v).all() and np.abs(v).max() <= obj_io.COORD_LIMIT
    assert f.dtype == np.int64 and len(f) > 0 and 0 <= f.min() and f.max() < len(v)
    if mesh.has_uvs:
        assert np.isfinite(mesh.uvs_t2).all() and mesh.face_uvs_f3.max() < len(mesh.uvs_t2)
    if mesh.lines_e2 is not None:
        assert 0 <= mesh.lines_e2.min() and mesh.lines_e2.max() < len(v)
