"""The body a dataset garment was draped on: the one its push-out and its plausibility must be judged against.

A design-space garment is arranged on and draped over the realistic mannequin of its own sampled body (its
manifest entry's ``design["body"]``, :mod:`training.make_dataset`): measurements and arm pose vary from garment
to garment. Judged against another body (the default mannequin, say) even its physics drape looks wrong: a
val jumpsuit's Newton drape has 10.7% of its vertices inside the default mannequin and none inside its own, and
pushing a learned drape out of the wrong body stretches its sleeves to 1.2-1.4x their flat area.
"""

from __future__ import annotations

from diffgi.garment.templates import Body
from diffgi.mesh import UVMesh


def recorded_body(entry: dict) -> Body | None:
    """The :class:`~diffgi.garment.templates.Body` a manifest entry's design records, ``None`` when it records
    none (template-sampler sets, converted meshes).

    Raises:
        ValueError: a recorded body with unknown measurements (a manifest from another version).
    """
    design = entry.get("design")
    params = design.get("body") if isinstance(design, dict) else None
    if not params:
        return None
    try:
        return Body(**params)
    except TypeError as exc:
        raise ValueError(f"garment {entry.get('index', '?')}: its recorded body {params} is not a Body "
                         f"({exc}); remake the manifest with training/make_dataset.py") from exc


class BodyMeshes:
    """Mannequin meshes by body, the last ``size`` kept (a mannequin takes seconds to build).

    Args:
        size: how many mannequins to keep.
    """

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._kept: dict[Body, UVMesh] = {}

    def __call__(self, body: Body) -> UVMesh:
        """The realistic mannequin of ``body`` (:func:`diffgi.garment.body.mannequin`)."""
        if body not in self._kept:
            from diffgi.garment.body import mannequin

            if len(self._kept) >= self.size:
                self._kept.pop(next(iter(self._kept)))
            self._kept[body] = mannequin(body)
        return self._kept[body]
