"""The colours of DiffGI Studio: one per panel (2D canvas and 3D viewport alike) and one per seam."""

from __future__ import annotations

# matplotlib's tab10, the palette the training pictures use for panels
PANEL_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
             (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
# seams: a palette distinct from the panels' (Set1 without its yellow), drawn thick on both sewn edges
SEAM_RGB = ((228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0), (166, 86, 40),
            (247, 129, 191), (0, 0, 0))
SUGGESTION_RGB = (255, 0, 200)  # a suggested seam, drawn dashed until the designer accepts or drops it
PROBLEM_RGB = (220, 0, 0)  # a panel that cannot be cut (self-intersecting): drawn in this, left out of the drape


def panel_rgb(k: int) -> tuple[int, int, int]:
    """The RGB (0..255) of panel ``k`` (in pattern order)."""
    return PANEL_RGB[k % len(PANEL_RGB)]


def seam_rgb(k: int) -> tuple[int, int, int]:
    """The RGB (0..255) of seam ``k`` (in pattern order)."""
    return SEAM_RGB[k % len(SEAM_RGB)]
