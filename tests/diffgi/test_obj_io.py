"""OBJ exchange: groups and separately indexed UVs survive; bad files are named."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from diffgi.obj_io import load_mesh, read_obj, write_obj


def test_write_then_read_keeps_everything(skirt, tmp_path):
    path = tmp_path / "skirt.obj"
    write_obj(path, skirt, precision=9)
    back = read_obj(path)
    assert back.group_names == skirt.group_names
    assert np.array_equal(back.faces_f3, skirt.faces_f3)
    assert np.array_equal(back.face_uvs_f3, skirt.face_uvs_f3)
    assert np.array_equal(back.face_groups_f, skirt.face_groups_f)
    assert np.abs(back.verts_v3 - skirt.verts_v3).max() < 1e-9
    assert np.abs(back.uvs_t2 - skirt.uvs_t2).max() < 1e-8


def test_trimesh_reads_what_we_write(skirt, tmp_path):
    path = tmp_path / "skirt.obj"
    write_obj(path, skirt)
    loaded = trimesh.load(path, force="mesh", process=False)
    assert len(loaded.faces) == len(skirt.faces_f3)
    assert loaded.visual.uv is not None


def test_polygons_negative_indices_and_shared_positions(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 5 5\n"
        "g left\nf -4/1 -3/2 -2/3 -1/4\n"
        "g right\nf 2/5 3/3 4/4\n"
    )
    mesh = read_obj(path)
    assert mesh.group_names == ["left", "right"]
    assert mesh.faces_f3.tolist() == [[0, 1, 2], [0, 2, 3], [1, 2, 3]]
    assert mesh.face_uvs_f3.tolist() == [[0, 1, 2], [0, 2, 3], [4, 2, 3]]
    assert mesh.face_groups_f.tolist() == [0, 0, 1]


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ("v 0 0\n", "2: malformed 'v'|1: malformed 'v'"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "4: malformed 'f'"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "malformed 'f'"),
        ("# nothing here\n", "empty"),
        ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "vertex 2 has a NaN"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "outside"),
    ],
)
def test_bad_obj_files_name_the_problem(tmp_path, text, msg):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(ValueError, match=msg):
        read_obj(path)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"\x00\x01garbage")
    with pytest.raises(ValueError, match="bad.ply"):
        load_mesh(bad)


def test_other_formats_through_trimesh(tmp_path):
    box = trimesh.creation.box()
    path = tmp_path / "box.ply"
    box.export(path)
    mesh = load_mesh(path)
    assert len(mesh.faces_f3) == 12 and not mesh.has_uvs


def test_stitch_lines(tmp_path):
    path = tmp_path / "l.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\nl 1 4\nl 2 3 4\n")
    mesh = read_obj(path)
    assert mesh.lines_e2.tolist() == [[0, 3], [1, 2], [2, 3]]
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nl 1 9\n")
    with pytest.raises(ValueError, match="'l' line"):
        read_obj(path)


def _line_by_line(mesh, precision: int = 6, comment: str = "") -> str:
    """The OBJ text written a line at a time, as the writer did before it formatted whole blocks."""
    fmt = f"%.{precision}f"
    lines = ["# written by diffgi"] + [f"# {line}" for line in comment.splitlines()]
    lines += ["v " + " ".join(fmt % c for c in row) for row in mesh.verts_v3]
    if mesh.has_uvs:
        lines += ["vt " + " ".join(fmt % c for c in row) for row in mesh.uvs_t2]
    f = mesh.faces_f3 + 1
    fu = mesh.face_uvs_f3 + 1 if mesh.has_uvs else None
    for g, name in enumerate(mesh.group_names):
        idx = np.flatnonzero(mesh.face_groups_f == g)
        if len(idx):
            lines.append(f"g {name}")
            if fu is None:
                lines += [f"f {a} {b} {c}" for a, b, c in f[idx]]
            else:
                pairs = zip(f[idx], fu[idx], strict=True)
                lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in pairs]
    return "\n".join(lines) + "\n"


def test_the_block_writer_writes_what_a_line_by_line_writer_would(skirt, tmp_path):
    import dataclasses

    rng = np.random.default_rng(0)
    moved = dataclasses.replace(skirt, verts_v3=skirt.verts_v3 + rng.normal(0, 1e3, skirt.verts_v3.shape))
    cases = [
        (moved, 6),
        (dataclasses.replace(moved, group_names=[*moved.group_names, "unused"]), 3),  # a group with no faces
        (dataclasses.replace(moved, verts_v3=moved.verts_v3.astype(np.float32)), 6),
        (dataclasses.replace(moved, uvs_t2=None, face_uvs_f3=None), 6),  # no UVs: f v v v
    ]
    for mesh, precision in cases:
        write_obj(tmp_path / "a.obj", mesh, precision=precision, comment="two\nlines")
        assert (tmp_path / "a.obj").read_text() == _line_by_line(mesh, precision, "two\nlines")
