"""DiffGI: differentiable geometry images for thin-shell 3D (garments).

The library has no GUI dependencies: it never imports Qt, pyvista, ``app`` or
``training``.
"""

from diffgi.convert import convert_file, mesh_to_gi
from diffgi.geometry_image import GeometryImage, GIMeta
from diffgi.mesh import UVMesh
from diffgi.obj_io import load_mesh, read_obj, write_obj

__version__ = "0.1.0"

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
