"""What DiffGI Studio writes besides the project: exports, autosave and crash recovery.

Exports: the draped garment as OBJ (UVs in pattern centimetres, one ``g``
group per panel, optionally the mannequin as one more group), its geometry
image as EXR, the pattern as SVG and DXF-AAMA. Every write is atomic.

Autosave: while the app runs, the project is written every so often to
``<home>/autosave/session-<pid>.dgs`` (``home`` is ``$DIFFGI_STUDIO_HOME`` or
``~/.local/share/diffgi-studio``); a clean exit removes it. A file left by a
process that no longer runs is a crashed session: :func:`recoverable` lists
every such file (an :class:`Orphan`: its path and time), :func:`recover` reads one back and
:func:`quarantine` moves one that cannot be read to ``<home>/autosave/quarantine/``, where it is
never offered again (but can still be opened by hand).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import replace
from pathlib import Path, PosixPath, WindowsPath

import numpy as np

from app.model.project import Project, project_from_dict, project_to_dict
from diffgi.mesh import UVMesh

AUTOSAVE_SUFFIX = ".dgs"
QUARANTINE = "quarantine"  # the autosave folder's subfolder of autosaves that could not be read
WRONG_SIDE_NOTE = "(cut wrong side out)"


def export_obj(path: str | os.PathLike[str], mesh: UVMesh, body: UVMesh | None = None, comment: str = "") -> None:
    """Write the garment as OBJ: ``vt`` in pattern cm, one ``g`` per panel; ``body`` adds a ``mannequin`` group.

    Raises:
        ValueError: a mesh without UVs (garments from the drape always have them).
    """
    from diffgi.obj_io import write_obj

    if not mesh.has_uvs:
        raise ValueError("the garment has no UVs; drape it again before exporting")
    if body is not None:
        nv, nt = len(mesh.verts_v3), len(mesh.uvs_t2)
        mesh = replace(
            mesh,
            verts_v3=np.concatenate([mesh.verts_v3, body.verts_v3]),
            faces_f3=np.concatenate([mesh.faces_f3, body.faces_f3 + nv]),
            uvs_t2=np.concatenate([mesh.uvs_t2, np.zeros((1, 2))]),  # the mannequin has no UVs: one shared (0, 0)
            face_uvs_f3=np.concatenate([mesh.face_uvs_f3, np.full((len(body.faces_f3), 3), nt)]),
            face_groups_f=np.concatenate([mesh.face_groups_f, np.full(len(body.faces_f3), len(mesh.group_names))]),
            group_names=[*mesh.group_names, "mannequin"],
        )
    write_obj(path, mesh, comment=comment)


def export_pattern(path: str | os.PathLike[str], project: Project) -> str:
    """Write the pattern as SVG or DXF-AAMA, by the suffix of ``path``; returns the format written.

    Raises:
        ValueError: another suffix.
    """
    suffix = Path(path).suffix.lower()
    panels = tuple(replace(p, label=" ".join(x for x in (p.label, WRONG_SIDE_NOTE) if x))
                   if p.name in project.wrong_side else p for p in project.pattern.panels)
    pattern = replace(project.pattern, panels=panels)
    if suffix == ".svg":
        from diffgi.garment.io.svg import save_svg

        save_svg(path, pattern)
        return "svg"
    if suffix == ".dxf":
        from diffgi.garment.io.dxf import save_dxf

        save_dxf(path, pattern)
        return "dxf"
    raise ValueError(f"{path}: export the pattern as .svg or .dxf (DXF-AAMA)")


def studio_home() -> Path:
    """The app's data folder (``$DIFFGI_STUDIO_HOME`` or ``~/.local/share/diffgi-studio``)."""
    env = os.environ.get("DIFFGI_STUDIO_HOME")
    return Path(env) if env else Path.home() / ".local" / "share" / "diffgi-studio"


def autosave_dir() -> Path:
    """Where autosaves go."""
    return studio_home() / "autosave"


def autosave_path(pid: int | None = None) -> Path:
    """This process's autosave file."""
    return autosave_dir() / f"session-{os.getpid() if pid is None else pid}{AUTOSAVE_SUFFIX}"


def write_autosave(project: Project, source: str | os.PathLike[str] | None = None, path: Path | None = None) -> Path:
    """Write the autosave of ``project`` (atomically); ``source`` is the file it was opened from, if any."""
    from diffgi.atomic import write_text_atomic

    path = path or autosave_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    d = project_to_dict(project)
    d["autosave"] = {"pid": os.getpid(), "time": time.time(), "source": None if source is None else str(source)}
    write_text_atomic(path, json.dumps(d, indent=1) + "\n")
    return path


def remove_autosave(path: Path | None = None) -> None:
    """Remove this process's autosave (on a clean exit or after a save)."""
    (path or autosave_path()).unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    from diffgi.atomic import pid_alive

    return pid_alive(pid)


class Orphan(WindowsPath if os.name == "nt" else PosixPath):
    """An autosave left by a session that no longer runs: a :class:`~pathlib.Path` (read it, remove it, pass it to
    :func:`recover`) with ``time``, when it was last written (seconds since the epoch), and the session's ``pid``."""

    time: float = 0.0
    pid: int = 0


def _orphan(path: Path, when: float, pid: int) -> Orphan:
    o = Orphan(path)
    o.time, o.pid = when, pid
    return o


def recoverable() -> list[Orphan]:
    """Every autosave left by a session that is no longer running, newest first.

    Temporaries of unfinished autosave writes are never listed (stale ones are removed here), nor are the
    files in ``quarantine/``.

    Raises:
        OSError: the autosave folder cannot be read.
    """
    from diffgi.atomic import is_temporary, remove_stale_temporaries

    folder = autosave_dir()
    if not folder.is_dir():
        return []
    remove_stale_temporaries(folder)  # what crashed sessions' writes left; their targets are never written again
    found = []
    for path in folder.glob(f"session-*{AUTOSAVE_SUFFIX}"):
        if path.name.startswith(".") or is_temporary(path.name):
            continue
        digits = path.stem.split("-", 1)[1]
        if not (digits.isascii() and digits.isdigit()) or _alive(pid := int(digits)):
            continue
        try:
            if path.is_file():
                found.append(_orphan(path, path.stat().st_mtime, pid))
        except OSError:  # removed meanwhile
            continue
    return sorted(found, key=lambda o: o.time, reverse=True)


def _clip(text: str, n: int = 300) -> str:
    return text if len(text) <= n else text[:n] + "..."


def _autosave_info(d: dict, path: Path) -> tuple[str | None, float]:
    """The ``source`` and ``time`` of an autosave's ``"autosave"`` entry (``time`` missing: the file's mtime)."""
    info = d.get("autosave", {})
    if not isinstance(info, dict):
        raise ValueError(f"{path}: \"autosave\" must be an object {{pid, time, source}}, got {type(info).__name__}")
    source = info.get("source")
    if source is not None and (not isinstance(source, str) or not source or "\x00" in source):
        raise ValueError(f"{path}: the autosave's \"source\" must be null or a file name, got {_clip(repr(source))}")
    when = info.get("time")
    if when is None:
        return source, path.stat().st_mtime
    if isinstance(when, bool) or not isinstance(when, int | float):
        raise ValueError(f"{path}: the autosave's \"time\" must be a number, got {_clip(repr(when))}")
    try:
        when = float(when)
    except OverflowError:
        when = math.inf
    if not 0.0 <= when <= 1e11:
        raise ValueError(f"{path}: the autosave's \"time\" must be seconds since 1970, got {_clip(repr(when))}")
    return source, when


def recover(path: str | os.PathLike[str]) -> tuple[Project, str | None, float]:
    """Read an autosave: ``(project, the file it came from or None, the time it was written)``.

    Whatever the file holds, only the two errors below come out (each naming the file); an unexpected error
    of the project reader is reported as a ``ValueError``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a readable autosave (damaged, foreign or unreadable).
    """
    from diffgi.atomic import read_json

    path = Path(path)
    try:
        d = read_json(path, "autosave")
        project = project_from_dict(d, str(path))
        source, when = _autosave_info(d, path)
    except FileNotFoundError:
        raise
    except ValueError as exc:
        if str(path) in str(exc):
            raise
        raise ValueError(f"{path}: not a readable autosave ({_clip(str(exc))})") from exc
    except Exception as exc:  # the boundary: any other error of any reader, for any content
        raise ValueError(f"{path}: not a readable autosave ({type(exc).__name__}: {_clip(str(exc))})") from exc
    return project, source, when


def quarantine(path: str | os.PathLike[str]) -> Path:
    """Move an autosave that cannot be read to ``<autosave folder>/quarantine/`` (never offered again; it can
    still be opened by hand); returns where it went. A name already there gets a number: ``session-12.1.dgs``.

    Raises:
        OSError: it could not be moved (the caller may remove it instead).
    """
    path = Path(path)
    folder = path.parent / QUARANTINE
    folder.mkdir(exist_ok=True)
    dest, k = folder / path.name, 0
    while os.path.lexists(dest):
        k += 1
        dest = folder / f"{path.stem}.{k}{path.suffix}"
    os.replace(path, dest)
    return dest
