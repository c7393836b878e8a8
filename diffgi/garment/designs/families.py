"""The design families: components combined into garments (cm) and sampled, seeded, around a body.

=========  ======================================================================================
family     what it is made of
=========  ======================================================================================
top        a bodice (cropped to long, loose or fitted with darts, any neckline, whole or open front)
           with any sleeves (none to long, flared, cuffed), sometimes a stand collar
hoodie     a top with elbow or long sleeves and a two-piece hood
dress      a bodice to the waist with any sleeves, sewn to any skirt
skirt      any skirt (:mod:`.skirts`), with or without a waistband
trousers   shorts to full length, slim to wide, cuffs, with or without a waistband
jumpsuit   a bodice to the waist with sleeves sewn to trousers, sometimes hooded
outfit     a top ending above the waist (any sleeves, sometimes a collar) worn over a skirt or trousers:
           two garments in one pattern, not sewn together
=========  ======================================================================================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, is_dataclass, replace
from typing import Any

import numpy as np

from diffgi.garment.designs.bottoms import TrouserDesign, trouser_garment, waist_edges
from diffgi.garment.designs.hoods import HoodDesign, with_hood
from diffgi.garment.designs.outline import Garment
from diffgi.garment.designs.perturb import perturbed
from diffgi.garment.designs.skirts import SkirtDesign, add_skirt
from diffgi.garment.designs.tops import (
    BodiceDesign,
    CollarDesign,
    SleeveDesign,
    add_band,
    add_bodice,
    add_collar,
    add_sleeves,
    bodice_length,
)
from diffgi.garment.pattern import Pattern
from diffgi.garment.templates import Body, sample_body

FAMILIES = ("top", "hoodie", "dress", "skirt", "trousers", "jumpsuit", "outfit")
TOPS = ("top", "hoodie", "dress", "jumpsuit", "outfit")  # the families with a bodice
COLLAR_NECKLINES = ("round", "v")  # what a stand collar is sampled on: necklines that hug the neck
PARTS = {"bodice": BodiceDesign, "sleeves": SleeveDesign, "hood": HoodDesign, "collar": CollarDesign,
         "skirt": SkirtDesign, "trousers": TrouserDesign}


@dataclass(frozen=True)
class Sample:
    """A sampled garment: its family, seed, body, components (``{part: design}``), waistband height (cm, 0 for
    none), perturbation and pattern (no placements: arrange it with :func:`~diffgi.garment.arrange.auto.auto_arrange`).
    """

    family: str
    seed: int
    body: Body
    parts: dict[str, Any]
    waistband: float
    perturbation: float
    pattern: Pattern

    def params(self) -> dict:
        """The design as plain JSON-ready values (what :func:`make` takes back)."""
        return {"family": self.family, "body": asdict(self.body),
                "parts": {k: asdict(v) for k, v in self.parts.items() if is_dataclass(v)},
                "waistband": self.waistband, "perturbation": self.perturbation, "seed": self.seed}


def _front_hem_parts(edges: dict, key: str = "hem") -> list[tuple[str, str]]:
    return [e for e in edges[key] if not e[0].endswith("back")]


def _build(family: str, body: Body, parts: dict, waistband: float) -> Pattern:
    g = Garment(family)
    if family in TOPS:
        edges = add_bodice(g, body, parts["bodice"])
        add_sleeves(g, body, parts["sleeves"], edges)
        if "collar" in parts:
            add_collar(g, parts["collar"], edges, parts["bodice"].front == "opening")
        fronts = _front_hem_parts(edges)
        back_hem = ("back", "hem")
        if family == "dress":
            waists = add_skirt(g, body, parts["skirt"], prefix="skirt_")
            if len(fronts) == 1:
                g.sew(fronts[0], waists[0])
            else:  # a split front: its left half meets the skirt's +x half
                g.sew(fronts[0], waists[0], range_b=(0.0, 0.5))
                g.sew(fronts[1], waists[0], range_b=(0.5, 1.0))
            g.sew(back_hem, waists[1])
        elif family == "jumpsuit":
            rf, lf, lb, rb = _add_legs(g, body, parts["trousers"])
            if len(fronts) == 1:
                g.sew(fronts[0], rf, range_a=(0.0, 0.5))
                g.sew(fronts[0], lf, range_a=(0.5, 1.0))
            else:
                g.sew(fronts[0], lf)
                g.sew(fronts[1], rf)
            g.sew(back_hem, lb, range_a=(0.0, 0.5))
            g.sew(back_hem, rb, range_a=(0.5, 1.0))
        elif family == "outfit":  # the bottom: its own garment below the top's hem
            _add_bottom(g, body, parts, waistband)
        pattern = g.pattern()
        if "hood" in parts:
            neck = [(name, g.edge(name, "neck")) for name, _ in edges["neck_front"]]
            front = ((neck[0][0], neck[0][1], (0.0, 0.5)), (neck[0][0], neck[0][1], (0.5, 1.0))) if len(neck) == 1 \
                else ((neck[0][0], neck[0][1], (0.0, 1.0)), (neck[1][0], neck[1][1], (0.0, 1.0)))
            pattern = with_hood(pattern, front, ("back", g.edge("back", "neck")), parts["hood"])
        return pattern
    if family in ("skirt", "trousers"):
        _add_bottom(g, body, parts, waistband)
        return g.pattern()
    raise ValueError(f"unknown design family {family!r}; choose one of {', '.join(FAMILIES)}")


def _add_legs(g: Garment, body: Body, t: TrouserDesign) -> list[tuple[str, str]]:
    """Add the trousers ``t`` to ``g``; returns their waist edges (:func:`~.bottoms.waist_edges`)."""
    legs = trouser_garment(body, t)
    for o in legs.outlines.values():
        g.add(o)
    g.seams += legs.seams
    return waist_edges(legs)


def _add_bottom(g: Garment, body: Body, parts: dict, waistband: float) -> None:
    """Add the skirt or the trousers of ``parts`` to ``g``, with a waistband ``waistband`` cm high (0: none)."""
    if "skirt" in parts:
        waists = add_skirt(g, body, parts["skirt"], prefix="skirt_")  # named: sewn at its top, it is still a skirt
    else:
        waists = _add_legs(g, body, parts["trousers"])
    if waistband > 0:
        add_band(g, "waistband", waists, waistband, sewn="bottom")


def make(family: str, body: Body = Body(), parts: dict | None = None, waistband: float = 0.0,
         perturbation: float = 0.0, seed: int = 0) -> Pattern:
    """The pattern of ``family`` from its components (``{part: design or dict of its fields}``; parts left out
    take their defaults), bowed free edges by ``perturbation`` (seeded by ``seed``).

    Raises:
        ValueError: an unknown family or part.
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown design family {family!r}; choose one of {', '.join(FAMILIES)}")
    parts = {k: (v if is_dataclass(v) else _part(k, v)) for k, v in (parts or {}).items()}
    defaults = {"top": ("bodice", "sleeves"), "hoodie": ("bodice", "sleeves", "hood"),
                "dress": ("bodice", "sleeves", "skirt"), "skirt": ("skirt",), "trousers": ("trousers",),
                "jumpsuit": ("bodice", "sleeves", "trousers"),
                "outfit": ("bodice", "sleeves") + (() if "trousers" in parts else ("skirt",))}[family]
    for k in defaults:
        if k not in parts:
            parts[k] = PARTS[k](length=None) if k == "bodice" and family in ("dress", "jumpsuit") else PARTS[k]()
    pattern = _build(family, body, parts, waistband)
    if perturbation > 0:
        pattern = perturbed(pattern, np.random.default_rng([seed, 11]), perturbation)
    return pattern


def _part(name: str, values: dict) -> Any:
    if name not in PARTS:
        raise ValueError(f"unknown part {name!r}; parts are {', '.join(PARTS)}")
    known = {f.name for f in fields(PARTS[name])}
    unknown = set(values) - known
    if unknown:
        raise ValueError(f"part {name!r}: unknown field(s) {', '.join(sorted(unknown))}")
    return PARTS[name](**values)


def sample(family: str | None = None, seed: int = 0) -> Sample:
    """A random garment of ``family`` (or of any), seeded: body, components, perturbation, pattern."""
    rng = np.random.default_rng([seed, 3])
    fam = family or FAMILIES[int(rng.integers(len(FAMILIES)))]
    if fam not in FAMILIES:
        raise ValueError(f"unknown design family {fam!r}; choose one of {', '.join(FAMILIES)}")
    body = sample_body(rng)
    parts: dict[str, Any] = {}
    if fam in TOPS:
        parts["bodice"] = BodiceDesign.sample(rng, to_waist=fam in ("dress", "jumpsuit"),
                                              drop=(2.0, 5.0) if fam == "jumpsuit" else (0.0, 0.0))
        if fam == "outfit":  # cropped 1-6 cm above the waist: the bottom's waist is not under it
            waist = bodice_length(body, BodiceDesign(length=None))
            parts["bodice"] = replace(parts["bodice"], length=float(rng.uniform(waist - 6.0, waist - 1.0)))
        kind = str(rng.choice(["elbow", "long"])) if fam == "hoodie" else None
        parts["sleeves"] = SleeveDesign.sample(rng, kind)
        if fam == "hoodie" or (fam == "jumpsuit" and rng.random() < 0.2):
            parts["hood"] = HoodDesign.sample(rng)
    if fam in ("dress", "skirt"):
        parts["skirt"] = SkirtDesign.sample(rng, length=(45.0, 90.0) if fam == "dress" else (35.0, 80.0))
    if fam in ("trousers", "jumpsuit"):
        parts["trousers"] = TrouserDesign.sample(rng)
    if fam == "outfit":
        if rng.random() < 0.6:
            parts["skirt"] = SkirtDesign.sample(rng, length=(35.0, 80.0))
        else:
            parts["trousers"] = TrouserDesign.sample(rng)
    # a half-circle skirt always has one: its waist runs on the bias, and the long ones without a band stretched
    # it over the hips and fell (4 of 6 from 60 cm, and one of 58 cm; none of the 5 with a band)
    half_circle = "skirt" in parts and parts["skirt"].kind == "half_circle"
    waistband = float(rng.uniform(3.0, 6.0)) if fam in ("skirt", "trousers", "outfit") and \
        (rng.random() < 0.4 or half_circle) else 0.0
    amount = float(rng.uniform(0.0, 0.06))
    # drawn last, so that a seed's other parts are what they were before collars; not on an open front (its
    # collar bunches behind the neck: 4.3% sharp folds), nor on a boat or square neckline (wider than the neck: the
    # collar crumples at the front; 4 of 6 such drapes were rejected)
    if fam in ("top", "dress", "jumpsuit", "outfit") and "hood" not in parts and rng.random() < 0.25 \
            and parts["bodice"].front != "opening" and parts["bodice"].neckline in COLLAR_NECKLINES:
        parts["collar"] = CollarDesign.sample(rng)
    pattern = make(fam, body, parts, waistband, amount, seed)
    return Sample(fam, seed, body, parts, waistband, amount, pattern)
