"""What each panel of a pattern is (a bodice front, a left sleeve, a hood...), from its name, the seam graph and its
shape: the first step of auto-arrangement.

Names are read as pattern makers and CAD systems write them: words and abbreviations in any case and separator
(``left_sleeve_f``, ``RightFrontTorso``, ``right_ftorso``, ``SLV-BK-L``, ``Back Yoke``). What the name leaves open
is filled in from the seams: a panel sewn to a sleeve's cap is a bodice, a panel sewn at its top to another is
an upper-body piece, four leg-long pieces sewn in pairs with a crotch seam are trouser legs; and from the shape:
the taller of two pieces sewn side by side is not told apart, so the first is the front. A panel's left/right is
the wearer's.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from diffgi.garment.pattern import Pattern

PARTS = ("bodice", "skirt", "leg", "sleeve", "hood", "collar", "cuff", "band", "pocket")

_WORDS = {
    "front": ("front", "frt", "fr", "ft", "f", "fnt", "frnt"),
    "back": ("back", "bk", "bck", "rear", "b", "bac"),
    "left": ("left", "l", "lt", "lft"),
    "right": ("right", "r", "rt", "rgt", "rht"),
    "sleeve": ("sleeve", "sleeves", "slv", "sl", "slee", "arm"),
    "hood": ("hood", "hd", "hoodie"),
    "collar": ("collar", "col", "coll", "stand", "neckband"),
    "cuff": ("cuff", "cuffs", "cf"),
    "band": ("waistband", "wb", "band", "belt", "wband"),
    "pocket": ("pocket", "pkt", "pock", "pckt"),
    "skirt": ("skirt", "sk", "skrt", "peplum"),
    "leg": ("trouser", "trousers", "pant", "pants", "leg", "jean", "jeans", "short", "shorts", "trs"),
    "bodice": ("torso", "bodice", "body", "top", "shirt", "yoke", "bod", "tee", "blouse", "jacket", "dress"),
}
_LOOKUP = {w: k for k, words in _WORDS.items() for w in words}
_GLUED = re.compile(r"^([fblr])(torso|sleeve|skirt|leg|bodice|yoke|slv|hood|cuff|collar|pant)$")  # "ftorso", "lslv"


@dataclass(frozen=True)
class Role:
    """What a panel is.

    Attributes:
        part: one of :data:`PARTS`.
        face: ``"front"``, ``"back"`` or ``""`` (both, or neither: a hood, a band).
        side: ``"left"``, ``"right"`` or ``""`` (the whole width, or centred).
        named: which of these the name said (the rest was inferred).
    """

    part: str
    face: str = ""
    side: str = ""
    named: tuple[str, ...] = ()


def name_tokens(name: str) -> list[str]:
    """The words of a panel name, lower case: camelCase, digits and any separator split, glued face/side letters
    (``ftorso``) split off."""
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    words = [w for w in re.split(r"[^a-zA-Z]+", spaced.lower()) if w]
    out = []
    for w in words:
        m = _GLUED.match(w)
        out += [m.group(1), m.group(2)] if m else [w]
    return out


def _from_name(name: str) -> dict[str, str]:
    found: dict[str, str] = {}
    for w in name_tokens(name):
        k = _LOOKUP.get(w)
        if k in ("front", "back"):
            found.setdefault("face", k)
        elif k in ("left", "right"):
            found.setdefault("side", k)
        elif k is not None:
            found.setdefault("part", k)
    if name.endswith("_mirrored") and "side" not in found:
        found["mirrored"] = "1"
    return found


def _top_seamed(pattern: Pattern, k: int, partner=lambda name: True) -> bool:
    """Whether panel ``k`` is sewn to another panel (one ``partner`` accepts) along edges in the top 15% of its
    height (shoulders)."""
    p = pattern.panels[k]
    o = p.outline()
    top = o[:, 1].max() - 0.15 * (o[:, 1].max() - o[:, 1].min())
    name = p.name
    for s in pattern.seams:
        for me, e, other in ((s.panel_a, s.edge_a, s.panel_b), (s.panel_b, s.edge_b, s.panel_a)):
            if me == name and other != name and partner(other):
                pts = p.edge_points(e, 1.0)
                if pts[:, 1].min() > top - 1e-9:
                    return True
    return False


def _partners(pattern: Pattern, name: str) -> dict[str, int]:
    """Other panels sewn to ``name`` and on how many seams."""
    out: dict[str, int] = {}
    for s in pattern.seams:
        if s.panel_a == name and s.panel_b != name:
            out[s.panel_b] = out.get(s.panel_b, 0) + 1
        elif s.panel_b == name and s.panel_a != name:
            out[s.panel_a] = out.get(s.panel_a, 0) + 1
    return out


def _alike(a, b, tol: float = 0.02) -> bool:
    """Whether two panels have the same size (bounding box and area within ``tol``)."""
    from shapely.geometry import Polygon

    oa, ob = a.outline(2.0), b.outline(2.0)
    sa, sb = np.ptp(oa, axis=0), np.ptp(ob, axis=0)
    aa, ab = Polygon(oa).area, Polygon(ob).area
    return bool(np.all(np.abs(sa - sb) <= tol * np.maximum(sa, sb)) and abs(aa - ab) <= tol * max(aa, ab))


def panel_roles(pattern: Pattern, waist_height_cm: float = 110.0) -> dict[str, Role]:
    """The :class:`Role` of every panel, by name (see the module docstring).

    Args:
        pattern: the pattern.
        waist_height_cm: the body's waist height, to tell leg-long pieces (trousers) from shorter ones.
    """
    named = {p.name: _from_name(p.name) for p in pattern.panels}
    heights = {p.name: float(np.ptp(p.outline()[:, 1])) for p in pattern.panels}
    widths = {p.name: float(np.ptp(p.outline()[:, 0])) for p in pattern.panels}
    parts: dict[str, str] = {n: d["part"] for n, d in named.items() if "part" in d}
    sleeves = {n for n, v in parts.items() if v == "sleeve"}
    # trouser legs: long pieces, each with a left/right, not otherwise named, sewn to the other side's; not the
    # halves of a long front (sewn to a sleeve, or at their shoulders to a back)
    for k, p in enumerate(pattern.panels):
        d = named[p.name]
        if p.name not in parts and "side" in d and heights[p.name] > 0.6 * waist_height_cm:
            partners = _partners(pattern, p.name)
            crossed = any(named[o].get("side") not in (None, d["side"]) for o in partners)
            shoulders = _top_seamed(pattern, k, lambda o, d=d: "face" in d and named[o].get("face", d["face"]) !=
                                    d["face"])
            if crossed and not sleeves & set(partners) and not shoulders:
                parts[p.name] = "leg"
    for p in pattern.panels:
        if p.name in parts:
            continue
        partners = _partners(pattern, p.name)
        if sleeves & set(partners) or _top_seamed(pattern, pattern.panel_names.index(p.name)):
            parts[p.name] = "bodice"
        elif heights[p.name] > 0.6 * waist_height_cm and widths[p.name] < 0.5 * heights[p.name] and partners:
            parts[p.name] = "skirt"  # a long narrow piece: a skirt gore (a leg would have said left or right)
        else:
            parts[p.name] = "skirt" if partners else "bodice"
    faces = {n: d.get("face", "") for n, d in named.items()}
    # two panels of one part sewn together and neither named front or back: the larger is the front
    for p in pattern.panels:
        n = p.name
        if faces[n] or parts[n] in ("hood", "collar", "cuff", "band", "pocket"):
            continue
        twins = [o for o in _partners(pattern, n) if parts[o] == parts[n] and named[o].get("side") ==
                 named[n].get("side")]
        if not twins:  # not sewn (yet): a piece cut alike is its twin (a front and a back drawn the same)
            twins = [o for o in pattern.panel_names if o != n and parts[o] == parts[n] and not faces[o]
                     and named[o].get("side") == named[n].get("side") and _alike(p, pattern.panel(o))]
        if twins:
            other = twins[0]
            if faces[other] == "front":
                faces[n] = "back"
            elif faces[other] == "back":
                faces[n] = "front"
            else:
                first = pattern.panel_names.index(n) < pattern.panel_names.index(other)
                faces[n], faces[other] = ("front", "back") if first else ("back", "front")
        else:
            faces[n] = "front"
    out = {}
    for p in pattern.panels:
        d = named[p.name]
        side = d.get("side", "")
        if not side and p.mirror_of:  # the mirrored copy of a piece cut as a pair: the other side
            base = named.get(p.mirror_of, {}).get("side", "left")
            side = "right" if base == "left" else "left"
        out[p.name] = Role(parts[p.name], faces[p.name], side, tuple(k for k in ("part", "face", "side") if k in d))
    return out
