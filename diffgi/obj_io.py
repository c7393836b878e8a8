"""Wavefront OBJ exchange for :class:`~diffgi.mesh.UVMesh`, plus other formats via trimesh.

OBJ is read here rather than through trimesh because garment meshes rely on
what trimesh's loader merges away: UVs indexed apart from positions and one
``g`` group per panel. Other formats (PLY, GLB, STL, ...) go through trimesh.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from diffgi.atomic import atomic_path
from diffgi.mesh import UVMesh


def read_obj(path: str | os.PathLike[str]) -> UVMesh:
    """Read an OBJ file: ``v``, ``vt``, ``f`` (polygons are fan-triangulated), ``g``/``o``, ``l``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a malformed line (with its number) or no faces.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    verts: list[list[float]] = []
    uvs: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    face_uvs: list[tuple[int, int, int]] = []
    face_groups: list[int] = []
    lines: list[tuple[int, int]] = []
    group_names: list[str] = []
    group_index: dict[str, int] = {}
    current = -1
    any_uv_missing = False
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the file ({exc})") from exc
    for lineno, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        tag = parts[0]
        try:
            if tag == "v":
                verts.append([float(x) for x in parts[1:4]])
                if len(verts[-1]) != 3:
                    raise ValueError("a vertex needs three coordinates")
            elif tag == "vt":
                uvs.append([float(x) for x in parts[1:3]])
                if len(uvs[-1]) != 2:
                    raise ValueError("a texture coordinate needs two values")
            elif tag == "l":
                idx = [int(c.split("/")[0]) for c in parts[1:]]
                idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
                if len(idx) < 2:
                    raise ValueError("a line needs at least two vertices")
                lines += list(zip(idx[:-1], idx[1:], strict=True))
            elif tag in ("g", "o"):
                name = " ".join(parts[1:]) or f"group_{len(group_names)}"
                if name not in group_index:
                    group_index[name] = len(group_names)
                    group_names.append(name)
                current = group_index[name]
            elif tag == "f":
                if len(parts) < 4:
                    raise ValueError("a face needs at least three corners")
                vi, ti = [], []
                for corner in parts[1:]:
                    fields = corner.split("/")
                    v = int(fields[0])
                    vi.append(v - 1 if v > 0 else len(verts) + v)
                    if len(fields) > 1 and fields[1]:
                        t = int(fields[1])
                        ti.append(t - 1 if t > 0 else len(uvs) + t)
                if ti and len(ti) != len(vi):
                    raise ValueError("some corners of a face have UVs and others not")
                if not ti:
                    any_uv_missing = True
                if current < 0:
                    group_index["default"] = 0
                    group_names.append("default")
                    current = 0
                for k in range(1, len(vi) - 1):
                    faces.append((vi[0], vi[k], vi[k + 1]))
                    face_uvs.append((ti[0], ti[k], ti[k + 1]) if ti else (0, 0, 0))
                    face_groups.append(current)
        except ValueError as exc:
            raise ValueError(f"{path}:{lineno}: malformed '{tag}' line: {exc}") from exc
    if not faces:
        raise ValueError(f"{path}: the mesh is empty (no faces)")
    has_uv = bool(uvs) and not any_uv_missing
    mesh = UVMesh(
        verts_v3=np.array(verts, dtype=np.float64).reshape(-1, 3),
        faces_f3=np.array(faces, dtype=np.int64),
        uvs_t2=np.array(uvs, dtype=np.float64) if has_uv else None,
        face_uvs_f3=np.array(face_uvs, dtype=np.int64) if has_uv else None,
        face_groups_f=np.array(face_groups, dtype=np.int64),
        group_names=group_names,
        lines_e2=np.array(lines, dtype=np.int64).reshape(-1, 2) if lines else None,
    )
    mesh.validate(str(path))
    if mesh.lines_e2 is not None and (mesh.lines_e2.min() < 0 or mesh.lines_e2.max() >= len(mesh.verts_v3)):
        raise ValueError(f"{path}: an 'l' line names a vertex outside 1..{len(mesh.verts_v3)}")
    return mesh


def load_mesh(path: str | os.PathLike[str]) -> UVMesh:
    """Load a mesh file: OBJ natively, anything trimesh reads otherwise.

    Raises:
        FileNotFoundError: no such file.
        ValueError: unreadable, empty or invalid mesh (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    if path.suffix.lower() == ".obj":
        return read_obj(path)
    import trimesh

    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ValueError(f"{path}: not a readable mesh ({exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"{path}: the mesh is empty (no faces)")
    uv = getattr(loaded.visual, "uv", None)
    mesh = UVMesh(
        verts_v3=np.asarray(loaded.vertices),
        faces_f3=np.asarray(loaded.faces),
        uvs_t2=None if uv is None else np.asarray(uv),
        face_uvs_f3=None if uv is None else np.asarray(loaded.faces),
        group_names=[path.stem],
    )
    mesh.validate(str(path))
    return mesh


def write_obj(path: str | os.PathLike[str], mesh: UVMesh, precision: int = 6, comment: str = "") -> None:
    """Write ``mesh`` as OBJ (``v``, ``vt``, one ``g`` per group, ``f v/vt``), atomically.

    ``comment`` lines go into the header after ``#``.
    """
    mesh.validate(str(path))
    fmt = f"%.{precision}f"
    lines = ["# written by diffgi"] + [f"# {line}" for line in comment.splitlines()]
    lines += ["v " + " ".join(fmt % c for c in row) for row in mesh.verts_v3]
    if mesh.has_uvs:
        lines += ["vt " + " ".join(fmt % c for c in row) for row in mesh.uvs_t2]
    f = mesh.faces_f3 + 1
    fu = mesh.face_uvs_f3 + 1 if mesh.has_uvs else None
    for g, name in enumerate(mesh.group_names):
        idx = np.flatnonzero(mesh.face_groups_f == g)
        if len(idx) == 0:
            continue
        lines.append(f"g {name}")
        if fu is None:
            lines += [f"f {a} {b} {c}" for a, b, c in f[idx]]
        else:
            lines += [
                f"f {a}/{ta} {b}/{tb} {c}/{tc}"
                for (a, b, c), (ta, tb, tc) in zip(f[idx], fu[idx], strict=True)
            ]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
