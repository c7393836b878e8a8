"""A garment of a family by way of its sewing pattern: a design drawn from the family's design space, draped.

The label DiT (:class:`~diffgi.free_pipelines.LabelPipeline`) samples a garment's geometry image from its family
name alone; trained here on a few hundred garments, its samples sit where the family goes but are mostly crumpled
sheets (``docs/results.md``). A designer asking for "a hoodie" can also be given one through the parts the project
already does well: :func:`design_for` draws a design of the family (:func:`diffgi.garment.designs.sample`: bodice,
sleeves, hood, skirt or trousers, their parameters seeded), sizes it for the mannequin the drape model drapes on
(:class:`~diffgi.garment.body.Body`'s defaults), and gives every panel its place
(:func:`~diffgi.garment.arrange.auto.auto_arrange`); :func:`garment_by_pattern` drapes it with the drape pipeline
(:class:`~diffgi.pipeline.DrapePipeline`). The garment comes with its pattern, which the designer can open and edit.
With ``tries`` above one, seeds ``seed, seed + 1, ...`` are drawn until a drape is whole
(:mod:`diffgi.wholeness`) and, with ``regions``, fits its family (:mod:`diffgi.garment_regions`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from diffgi.garment.pattern import Pattern
from diffgi.pipeline_config import GarmentResult

if TYPE_CHECKING:
    from diffgi.garment.body import Body
    from diffgi.garment_regions import GarmentRegions
    from diffgi.pipeline import DrapePipeline


@dataclass(frozen=True)
class DesignedGarment:
    """A garment made by way of its pattern: the design's ``family`` and ``seed``, the arranged ``pattern`` and
    the drape (``result``, its ``garment_class`` the family)."""

    family: str
    seed: int
    pattern: Pattern
    result: GarmentResult


def design_families() -> tuple[str, ...]:
    """The families the design space draws (:data:`diffgi.garment.designs.families.FAMILIES`)."""
    from diffgi.garment.designs.families import FAMILIES

    return tuple(FAMILIES)


def design_for(family: str, seed: int = 0, body: Body | None = None) -> Pattern:
    """A seeded design of ``family`` sized for ``body`` (default: the default mannequin's measurements), every
    panel placed on it (the studio's "New from design space" makes the same).

    Raises:
        ValueError: a family the design space does not have (the message lists them).
    """
    from diffgi.garment.arrange.auto import auto_arrange
    from diffgi.garment.body import Body
    from diffgi.garment.designs import sample
    from diffgi.garment.designs.families import make

    if family not in design_families():
        raise ValueError(f"no designs of family {family!r}; choose one of {', '.join(design_families())}")
    body = Body() if body is None else body
    smp = sample(family, seed)
    pattern = make(family, body, smp.parts, smp.waistband, smp.perturbation, smp.seed)
    return auto_arrange(pattern, body, reset=True).pattern


def garment_by_pattern(drape: DrapePipeline, family: str, seed: int = 0, tries: int = 1,
                       regions: GarmentRegions | None = None) -> DesignedGarment:
    """Design a garment of ``family`` (:func:`design_for`) and drape it with ``drape`` (a
    :class:`~diffgi.pipeline.DrapePipeline`, sampled with seed 0).

    With ``tries`` above one, designs of seeds ``seed, seed + 1, ...`` until one drapes whole (and, with ``regions``
    (:class:`~diffgi.garment_regions.GarmentRegions`), fits the family: no
    :func:`~diffgi.free_pipelines.garment_faults`), else the design of ``seed``; the drape's ``timings["tries"]``
    says how many were drawn and its source which design it is.

    Raises:
        ValueError: an unknown family, or ``tries`` below one.
    """
    from diffgi.free_pipelines import garment_faults

    if tries < 1:
        raise ValueError(f"tries must be at least 1 design, got {tries}")
    t0 = time.perf_counter()
    first = kept = None
    drawn = 0
    for k in range(tries):
        pattern = design_for(family, seed + k)
        result = replace(drape(pattern, seed=0), garment_class=family)
        if tries > 1:  # the faults found once, kept with the result
            result = replace(result, faults=tuple(garment_faults(result, regions)))
        made = DesignedGarment(family, seed + k, pattern, result)
        first, drawn = first or made, k + 1
        if tries == 1 or not made.result.faults:
            kept = made
            break
    if kept is None:
        kept, note = first, f"design {seed}, none of {tries} whole"
    else:
        note = f"design {kept.seed}" + (f", try {drawn} of {tries}" if tries > 1 else "")
    gi = replace(kept.result.gi, meta=replace(kept.result.gi.meta, source=f"pattern:{family} ({note})"))
    timings = {**kept.result.timings, "total": time.perf_counter() - t0}
    if tries > 1:
        timings["tries"] = float(drawn)
    return replace(kept, result=replace(kept.result, gi=gi, timings=timings))
