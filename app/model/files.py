"""What DiffGI Studio writes besides the project: exports, autosave and crash recovery.

Exports: the draped garment as OBJ (UVs in pattern centimetres, one ``g``
group per panel, optionally the mannequin as one more group), its geometry
image as EXR, the pattern as SVG and DXF-AAMA. Every write is atomic.

Autosave: while the app runs, the project is written every so often to
``<home>/autosave/session-<pid>.dgs`` (``home`` is ``$DIFFGI_STUDIO_HOME`` or
``~/.local/share/diffgi-studio``); a clean exit removes it. A file left by a
process that no longer runs is a crashed session: :func:`recoverable` lists
it and :func:`recover` reads it back.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.model.project import Project, project_from_dict, project_to_dict
from diffgi.mesh import UVMesh

AUTOSAVE_SUFFIX = ".dgs"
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
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def recoverable() -> list[Path]:
    """Autosaves left by sessions that are no longer running, newest first."""
    folder = autosave_dir()
    if not folder.is_dir():
        return []
    found = []
    for path in folder.glob(f"session-*{AUTOSAVE_SUFFIX}"):
        try:
            pid = int(path.stem.split("-", 1)[1])
        except ValueError:
            continue
        if not _alive(pid):
            found.append(path)
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def recover(path: str | os.PathLike[str]) -> tuple[Project, str | None, float]:
    """Read an autosave: ``(project, the file it came from or None, the time it was written)``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a readable autosave.
    """
    from diffgi.atomic import read_json

    path = Path(path)
    d = read_json(path, "autosave")
    info = d.get("autosave", {}) if isinstance(d, dict) else {}
    return project_from_dict(d, str(path)), info.get("source"), float(info.get("time", path.stat().st_mtime))
