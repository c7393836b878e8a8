"""A drape rasterised in pattern space: the geometry image whose TSDF comes from the pattern.

The drape's vertices carry their pattern coordinates (cm) as UVs and their
panel as group, so :func:`diffgi.convert.mesh_to_gi` lays the panels out and
samples the 3D positions; the boundary channel is then replaced by the exact
TSDF of the pattern's own (curved) outlines in that layout, and the chart ids
by the panels' pixels.
"""

from __future__ import annotations

import numpy as np

from diffgi.convert import mesh_to_gi
from diffgi.garment.layout import pattern_fields, seams_meta
from diffgi.garment.pattern import Pattern
from diffgi.geometry_image import GeometryImage


def drape_to_gi(mesh, pattern: Pattern, resolution: int = 256, base_resolution: int = 1024,
                rotations: np.ndarray | None = None, layout=None) -> GeometryImage:
    """Geometry image of a draped garment (a :class:`~diffgi.mesh.UVMesh` with pattern UVs, one group per panel).

    ``rotations`` (``(C,)`` quarter turns, one per panel) turns the panels in
    the layout before packing: the augmentation that re-lays out the same
    garment. ``layout`` (a :class:`~diffgi.charts.Layout` of the panels, e.g.
    :meth:`diffgi.garment.family_layout.FamilySlots.mesh_layout`) places them
    instead of packing.

    Raises:
        ValueError: the mesh's groups are not the pattern's panels.
    """
    if list(mesh.group_names) != pattern.panel_names:
        raise ValueError(f"the drape's groups {mesh.group_names} are not the panels {pattern.panel_names}")
    gi = mesh_to_gi(mesh, resolution=resolution, base_resolution=base_resolution, charts="groups",
                    seams=seams_meta(pattern), source=pattern.name, rotations=rotations, layout=layout)
    layout = gi.meta.layout
    tsdf, chart = pattern_fields(pattern, layout, resolution, gi.meta.truncation)
    return GeometryImage(gi.position, tsdf, chart, gi.meta)
