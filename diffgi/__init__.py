"""DiffGI: differentiable geometry images for thin-shell 3D (garments).

The library has no GUI dependencies: it never imports Qt, pyvista, ``app`` or
``training``. The names below are imported on first use, so that ``import diffgi``
(and the command line's ``--help`` or a bad argument) costs no SciPy, torch or image library.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_LAZY = {
    "GIMeta": "diffgi.geometry_image",
    "GeometryImage": "diffgi.geometry_image",
    "UVMesh": "diffgi.mesh",
    "convert_file": "diffgi.convert",
    "load_mesh": "diffgi.obj_io",
    "mesh_to_gi": "diffgi.convert",
    "read_obj": "diffgi.obj_io",
    "write_obj": "diffgi.obj_io",
}

__all__ = [
    "GIMeta",
    "GeometryImage",
    "UVMesh",
    "__version__",
    "convert_file",
    "load_mesh",
    "mesh_to_gi",
    "read_obj",
    "write_obj",
]

if TYPE_CHECKING:
    from diffgi.convert import convert_file, mesh_to_gi
    from diffgi.geometry_image import GeometryImage, GIMeta
    from diffgi.mesh import UVMesh
    from diffgi.obj_io import load_mesh, read_obj, write_obj


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'diffgi' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
