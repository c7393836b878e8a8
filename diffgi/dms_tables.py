"""Marching-squares triangulation tables for the inside region of a cell.

A cell joins four pixel centres. Local vertex ids: corners ``0`` top-left,
``1`` top-right, ``2`` bottom-right, ``3`` bottom-left (canvas ``y`` points
down); edge crossings ``4`` top, ``5`` right, ``6`` bottom, ``7`` left. The
case id sets bit ``k`` when corner ``k`` is inside (TSDF > 0).

The two saddle cases (``5``: top-left and bottom-right inside; ``10``:
top-right and bottom-left) are always two separate regions. Triangles are
counter-clockwise in UV (``u`` right, ``v`` up), i.e. clockwise on the canvas.
The tables are built from these rules at import, not typed in.
"""

from __future__ import annotations

import numpy as np

# walk around the cell on the canvas: corner, edge, corner, edge, ...
_WALK = (0, 4, 1, 5, 2, 6, 3, 7)
# edge id -> its two corners
EDGE_CORNERS = {4: (0, 1), 5: (1, 2), 6: (3, 2), 7: (0, 3)}
# representative canvas positions (edge crossings at midpoints), for orientation
_XY = {0: (0, 0), 1: (1, 0), 2: (1, 1), 3: (0, 1), 4: (0.5, 0), 5: (1, 0.5), 6: (0.5, 1), 7: (0, 0.5)}
SADDLES = (5, 10)
MAX_TRIANGLES = 4


def _regions(case: int) -> list[list[int]]:
    inside = [(case >> k) & 1 == 1 for k in range(4)]
    if case in SADDLES:
        # each inside corner with the crossings on its two edges, in walk order
        out = []
        for corner in (k for k in range(4) if inside[k]):
            pos = _WALK.index(corner)
            out.append([_WALK[(pos - 1) % 8], corner, _WALK[(pos + 1) % 8]])
        return out
    poly = []
    for v in _WALK:
        if v < 4:
            if inside[v]:
                poly.append(v)
        else:
            a, b = EDGE_CORNERS[v]
            if inside[a] != inside[b]:
                poly.append(v)
    return [poly] if poly else []


def _oriented(tri: list[int]) -> list[int]:
    (x0, y0), (x1, y1), (x2, y2) = (_XY[v] for v in tri)
    # counter-clockwise in UV (v = -y) means negative area on the canvas
    area_canvas = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    return tri if area_canvas < 0 else [tri[0], tri[2], tri[1]]


def _build() -> np.ndarray:
    table = np.full((16, MAX_TRIANGLES, 3), -1, dtype=np.int64)
    for case in range(16):
        tris = []
        for poly in _regions(case):
            tris += [_oriented([poly[0], poly[k], poly[k + 1]]) for k in range(1, len(poly) - 1)]
        if tris:
            table[case, : len(tris)] = tris
    return table


TRIANGLES = _build()  # (16, 4, 3) local vertex ids, -1 where a case has fewer triangles
