"""Wavefront OBJ exchange for :class:`~diffgi.mesh.UVMesh`, plus other formats via trimesh.

OBJ is read here rather than through trimesh because garment meshes rely on
what trimesh's loader merges away: UVs indexed apart from positions and one
``g`` group per panel. Other formats (PLY, GLB, STL, ...) go through trimesh.
"""

from __future__ import annotations

import math
import os
from array import array
from pathlib import Path

import numpy as np

from diffgi.atomic import atomic_path
from diffgi.mesh import UVMesh

MAX_OBJ_BYTES = 2 * 2**30  # a larger OBJ file is refused before it is read
MAX_ELEMENTS = 20_000_000  # vertices, texture coordinates, triangles or stitch lines of one file
COORD_LIMIT = 1e9  # |coordinate|: beyond it float32 arithmetic downstream loses the mesh


def _index(token: str, count: int, what: str) -> int:
    """The 0-based index of a 1-based (or negative, relative) OBJ index ``token`` into ``count`` elements read
    so far; ``ValueError`` naming ``what`` for zero, a non-integer or an index beyond ``MAX_ELEMENTS``."""
    try:
        i = int(token)
    except ValueError:
        raise ValueError(f"{what} index {token[:20]!r} is not a whole number") from None
    if i == 0 or abs(i) > MAX_ELEMENTS:
        raise ValueError(f"{what} index {token[:20]} is out of range (OBJ indices start at 1)")
    if i < 0:
        if count + i < 0:
            raise ValueError(f"{what} index {i} reaches before the first of the {count} read so far")
        return count + i
    return i - 1


def _coords(parts: list[str], n: int, what: str, index: int) -> list[float]:
    """The first ``n`` numbers of a ``v``/``vt`` line, finite and within ``COORD_LIMIT``."""
    if len(parts) < n:
        raise ValueError(f"a {what} needs {('two', 'three')[n - 2]} {'values' if n == 2 else 'coordinates'}")
    xs = [float(x) for x in parts[:n]]
    if not all(math.isfinite(x) and abs(x) <= COORD_LIMIT for x in xs):
        raise ValueError(f"{what} {index} has a NaN or infinite coordinate, or one beyond ±{COORD_LIMIT:g}")
    return xs


def read_obj(path: str | os.PathLike[str]) -> UVMesh:
    """Read an OBJ file: ``v``, ``vt``, ``f`` (polygons are fan-triangulated), ``g``/``o``, ``l``.

    The file is read line by line into compact arrays; it may hold at most ``MAX_OBJ_BYTES`` bytes and
    ``MAX_ELEMENTS`` of each kind of element, coordinates finite within ``±COORD_LIMIT``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a malformed line (with its number), an index out of range, too large a file, or no faces.
        OSError: the file cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such mesh file")
    size = path.stat().st_size
    if size > MAX_OBJ_BYTES:
        raise ValueError(f"{path}: {size / 2**30:.1f} GiB is larger than the {MAX_OBJ_BYTES / 2**30:g} GiB "
                         "an OBJ file may be")
    verts, uvs = array("d"), array("d")
    faces, face_uvs, face_groups, lines = array("q"), array("q"), array("q"), array("q")
    group_names: list[str] = []
    group_index: dict[str, int] = {}
    current = -1
    any_uv_missing = False
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, start=1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            tag = parts[0]
            try:
                if tag == "v":
                    verts.extend(_coords(parts[1:], 3, "vertex", len(verts) // 3))
                elif tag == "vt":
                    uvs.extend(_coords(parts[1:], 2, "texture coordinate", len(uvs) // 2))
                elif tag == "l":
                    idx = [_index(c.split("/")[0], len(verts) // 3, "vertex") for c in parts[1:]]
                    if len(idx) < 2:
                        raise ValueError("a line needs at least two vertices")
                    for a, b in zip(idx[:-1], idx[1:], strict=True):
                        lines.extend((a, b))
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
                        vi.append(_index(fields[0], len(verts) // 3, "vertex"))
                        if len(fields) > 1 and fields[1]:
                            ti.append(_index(fields[1], len(uvs) // 2, "texture coordinate"))
                    if ti and len(ti) != len(vi):
                        raise ValueError("some corners of a face have UVs and others not")
                    if not ti:
                        any_uv_missing = True
                    if current < 0:
                        group_index["default"] = 0
                        group_names.append("default")
                        current = 0
                    for k in range(1, len(vi) - 1):
                        faces.extend((vi[0], vi[k], vi[k + 1]))
                        face_uvs.extend((ti[0], ti[k], ti[k + 1]) if ti else (0, 0, 0))
                        face_groups.append(current)
                else:
                    continue
                if max(len(verts) // 3, len(uvs) // 2, len(face_groups), len(lines) // 2) > MAX_ELEMENTS:
                    raise ValueError(f"more than {MAX_ELEMENTS} vertices, texture coordinates, triangles or "
                                     "lines; the mesh is too large")
            except ValueError as exc:
                raise ValueError(f"{path}:{lineno}: malformed '{tag[:20]}' line: {exc}") from exc
    if not face_groups:
        raise ValueError(f"{path}: the mesh is empty (no faces)")
    has_uv = bool(uvs) and not any_uv_missing
    mesh = UVMesh(
        verts_v3=np.frombuffer(verts, dtype=np.float64).reshape(-1, 3).copy(),
        faces_f3=np.frombuffer(faces, dtype=np.int64).reshape(-1, 3).copy(),
        uvs_t2=np.frombuffer(uvs, dtype=np.float64).reshape(-1, 2).copy() if has_uv else None,
        face_uvs_f3=np.frombuffer(face_uvs, dtype=np.int64).reshape(-1, 3).copy() if has_uv else None,
        face_groups_f=np.frombuffer(face_groups, dtype=np.int64).copy(),
        group_names=group_names,
        lines_e2=np.frombuffer(lines, dtype=np.int64).reshape(-1, 2).copy() if lines else None,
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
    parts = ["\n".join(["# written by diffgi"] + [f"# {line}" for line in comment.splitlines()]) + "\n"]
    # each block formatted by one C-level % over the whole array (a line per row, as a loop would write it)
    parts.append(_rows(f"v {fmt} {fmt} {fmt}\n", mesh.verts_v3))
    if mesh.has_uvs:
        parts.append(_rows(f"vt {fmt} {fmt}\n", mesh.uvs_t2))
    f = mesh.faces_f3 + 1
    fu = mesh.face_uvs_f3 + 1 if mesh.has_uvs else None
    for g, name in enumerate(mesh.group_names):
        idx = np.flatnonzero(mesh.face_groups_f == g)
        if len(idx) == 0:
            continue
        parts.append(f"g {name}\n")
        if fu is None:
            parts.append(_rows("f %d %d %d\n", f[idx]))
        else:
            parts.append(_rows("f %d/%d %d/%d %d/%d\n", np.stack([f[idx], fu[idx]], axis=2)))
    text = "".join(parts)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _rows(line: str, rows: np.ndarray) -> str:
    """``line`` (a %-format of one row's values) for every row of ``rows``."""
    return (line * len(rows)) % tuple(np.asarray(rows).ravel().tolist()) if len(rows) else ""
