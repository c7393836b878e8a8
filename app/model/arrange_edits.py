"""Pure arrangement edits of a :class:`~app.model.project.Project`: place one panel at an arrangement point,
arrange every panel, sew suggested seams. Each returns a new project (undoable through the window's commands).

The body is the project's (:attr:`~app.model.project.Project.body_measurements`).
"""

from __future__ import annotations

from dataclasses import replace

from app.model.project import Project
from diffgi.garment.arrange.auto import auto_arrange, body_points
from diffgi.garment.arrange.place import place
from diffgi.garment.arrange.seam_suggest import SeamSuggestion, suggest_seams
from diffgi.garment.pattern import Seam
from diffgi.garment.templates import Body


def project_body(project: Project) -> Body:
    """The body the project's garment is made for."""
    return project.body_measurements


def point_labels(project: Project) -> dict[str, str]:
    """``name -> words`` of the arrangement points of the project's body, in the body's order."""
    return {name: p.label for name, p in body_points(project_body(project)).items()}


def nearest_point(project: Project, xyz_m) -> str:
    """The name of the project body's arrangement point nearest a point on the mannequin (metres, as a click in
    the 3D view gives it): by the distance to each point's place on the body, ``clearance`` off it."""
    import numpy as np

    points = body_points(project_body(project))
    names = list(points)
    at = np.array([points[n].position for n in names]) / 100.0
    return names[int(np.argmin(np.linalg.norm(at - np.asarray(xyz_m, float).reshape(1, 3), axis=1)))]


def place_panel(project: Project, name: str, point: str, inside: bool = False, wrap: bool = True) -> Project:
    """Place panel ``name`` at arrangement point ``point`` (seen from inside with ``inside``, bent round the body
    with ``wrap``), its up along the body part, anchored at its centre.

    Raises:
        ValueError: an unknown panel or point.
    """
    points = body_points(project_body(project))
    if point not in points:
        raise ValueError(f"no arrangement point {point!r}; choose one of {', '.join(points)}")
    pattern = project.pattern
    placed = place(pattern.panel(name), points[point], inside=inside, wrap=wrap)
    return project.with_pattern(replace(pattern, panels=tuple(placed if p.name == name else p
                                                              for p in pattern.panels)))


def arrange_all(project: Project) -> tuple[Project, dict[str, str]]:
    """Every panel auto-arranged from scratch; also the point each panel went to."""
    a = auto_arrange(project.pattern, project_body(project), reset=True)
    return project.with_pattern(a.pattern), a.points


def seam_suggestions(project: Project) -> list[SeamSuggestion]:
    """Seams the pattern's unsewn edges likely make (:func:`~diffgi.garment.arrange.seam_suggest.suggest_seams`)."""
    return suggest_seams(project.pattern, project_body(project))


def add_seams(project: Project, seams: list[Seam]) -> Project:
    """The project with ``seams`` sewn too.

    Raises:
        ValueError: a seam on an edge that is sewn already, or on a missing panel.
    """
    pattern = project.pattern
    used = {(s.panel_a, s.edge_a) for s in pattern.seams} | {(s.panel_b, s.edge_b) for s in pattern.seams}
    for s in seams:
        for end in ((s.panel_a, s.edge_a), (s.panel_b, s.edge_b)):
            pattern.panel(end[0])  # raises for a missing panel
            if end in used:
                raise ValueError(f"edge {end[1]} of '{end[0]}' is sewn already")
            used.add(end)
    return project.with_pattern(replace(pattern, seams=pattern.seams + tuple(seams)))
