"""DXF-AAMA/ASTM pattern files: :func:`read_dxf` / :func:`load_dxf` read what CAD systems write (outlines of
any entity mix, turn and curve points, grading, units, mirrored pieces); :func:`save_dxf` writes what they read.
"""

from diffgi.garment.io.dxf.reader import DxfPattern, load_dxf, read_dxf
from diffgi.garment.io.dxf.units import Units
from diffgi.garment.io.dxf.writer import save_dxf

__all__ = ["DxfPattern", "Units", "load_dxf", "read_dxf", "save_dxf"]
