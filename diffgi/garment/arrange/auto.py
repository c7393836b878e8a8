"""Auto-arrangement: a placement for every panel of a pattern, from what each panel is (:mod:`.roles`), the
arrangement points of the body (:mod:`.points`) and the seams.

Each panel gets a few candidate placements (an arrangement point, which way up, seen from outside or from inside,
which edge is the centre line, left or right when its name does not say); the arrangement is the choice of one
candidate per panel that brings sewn edges closest (the mean 3D distance between sewn points, summed over the
seams), found by sweeping the panels, largest first, three times. So a back drawn as seen from the front, a
sleeve drawn either way round or pieces named in no known way still start with their seams facing each other.

Where each part goes (cm): bodices hang from the shoulders (their top :data:`LIFT_CM` above the shoulder points),
wrapped round the chest; skirts and trouser legs from the waist, wrapped round the hips; sleeves along the upper
arm with their cap at the shoulder; hoods behind the head; collars round the neck; bands at the waist; cuffs at
the wrist, or, sewn to a trouser leg, along the thigh and shin at the height that meets its hem; pockets on the
front at the hip.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from diffgi.garment import curves
from diffgi.garment.arrange.place import Placement, bounding_centre, placement
from diffgi.garment.arrange.points import ArrangementPoint, arrangement_points
from diffgi.garment.arrange.roles import Role, panel_roles
from diffgi.garment.pattern import Panel, Pattern
from diffgi.garment.templates import Body

LIFT_CM = 8.0  # upper-body pieces start this far above their place (as the templates do)
SLEEVE_LIFT_CM = 3.0
# a skirt's or leg's top: this far below the waist (+1 cm), tried in turn (a lower tier of a skirt starts deep)
LOWER_START_CM = (0.0, 8.0, 16.0, 24.0, 32.0, 40.0, 48.0, 56.0)
UPSIDE_DOWN_CM = 5.0  # what a body piece (bodice, skirt, leg) placed upside down adds to its seams' distance: a
# lower skirt tier turned over sits its waist at the hem above it as closely as one hung in its place
LEG_CUFF_SHIFTS_CM = (-24.0, -16.0, -8.0, 0.0, 8.0, 16.0)  # a leg's cuff: tried this far along its thigh and shin
RING_PHASES = 8  # a band sewn round a ring is tried with its anchor at this many places along it
SWEEPS = 3
SEAM_SAMPLES = 7
MAX_WRAP_DEG = 65.0  # a bodice piece wraps at most this far either side of its point (wider: a wider cylinder),
# so that it stays clear of the arms (A-pose) and of the piece on the body's other face
MAX_SKIRT_WRAP_DEG = 90.0  # a skirt piece's widest part (its hem) reaches the body's side, not past it


@dataclass(frozen=True)
class Arrangement:
    """The result of :func:`auto_arrange`.

    Attributes:
        pattern: the pattern with a placement for every panel.
        roles: what each panel was taken for.
        points: the arrangement point each panel went to.
        seam_distance: mean 3D distance (cm) between sewn points at the start, per seam.
    """

    pattern: Pattern
    roles: dict[str, Role]
    points: dict[str, str]
    seam_distance: np.ndarray


@functools.lru_cache(maxsize=4)
def body_points(body: Body = Body()) -> dict[str, ArrangementPoint]:
    """The arrangement points of the realistic mannequin for ``body`` (computed once per body)."""
    from diffgi.garment.body import deformed_body

    return arrangement_points(deformed_body(body))


def _edge_samples(panel: Panel, edge: int, lo: float, hi: float, reverse: bool) -> np.ndarray:
    t = np.linspace(lo, hi, SEAM_SAMPLES)
    pts = curves.resample(panel.edge_points(edge, 0.5), t[::-1] if reverse else t)
    return pts


def _candidates(panel: Panel, role: Role, pts: dict[str, ArrangementPoint], on_leg: bool = False
                ) -> list[tuple[str, Placement]]:
    """``(point name, placement)`` for each way this panel could start (``on_leg``: a cuff sewn to a leg)."""
    o = panel.outline()
    lo, hi = o.min(axis=0), o.max(axis=0)
    cx, cy = bounding_centre(panel)
    sides = [role.side] if role.side else ["left", "right"]
    out: list[tuple[str, Placement]] = []

    def add(point: str, anchor=(cx, cy), **kw) -> None:
        out.append((point, placement(pts[point], anchor, **kw)))

    shoulder = float(np.mean([pts["left_shoulder"].centre[1], pts["right_shoulder"].centre[1]])) + 4.0
    waist_y = float(pts["front_waist"].position[1])
    face = role.face or "front"
    if role.part in ("bodice", "skirt", "leg"):
        level, top_y = ("chest", shoulder + LIFT_CM) if role.part == "bodice" else ("hip", waist_y + 1.0)
        p = pts[f"{face}_{level}"]
        half = role.side or role.part == "leg"  # anchored at its centre line, it wraps one way only
        reach = float(hi[0] - lo[0]) * (1.0 if half else 0.5)
        # a whole-width piece wider than its cylinder allows gets a wider one (a half piece reaches only one side)
        limit = None if half else {"bodice": MAX_WRAP_DEG, "skirt": MAX_SKIRT_WRAP_DEG}.get(role.part)
        radius = max(p.radius, reach / np.radians(limit)) if limit else p.radius
        # a skirt or a leg may start below the waist: where the bodice it is sewn to ends (a long bodice), a
        # leg at most 24 cm lower, a skirt's lower tier deeper
        depths = LOWER_START_CM if role.part == "skirt" else LOWER_START_CM[:4]
        tops = (top_y,) if role.part == "bodice" else tuple(top_y - d for d in depths)
        for up in ((0.0, 1.0), (0.0, -1.0)):
            top = hi[1] if up[1] > 0 else lo[1]
            xs = (lo[0], hi[0]) if half else (cx,)
            for y in tops:
                shift = y - float(p.position[1])
                for x in xs:
                    anchor = (float(x), float(top))
                    for inside in (False, True):
                        add(p.name, up_2d=up, inside=inside, anchor=anchor, shift_up=shift, radius=radius)
        sector = _ring_sector(panel) if role.part == "skirt" and not half else None
        if sector is not None:  # a circle skirt's piece: rolled onto a cone hanging from the waist
            (ax, ay), r_in = sector
            w = pts[f"{face}_waist"]
            sine = min(w.radius / r_in, 1.0)
            for y in tuple(top_y - d for d in LOWER_START_CM[:3]):
                for inside in (False, True):
                    add(w.name, anchor=(ax, ay - r_in), inside=inside, shift_up=y - float(w.position[1]),
                        cone=((ax, ay), sine))
    elif role.part == "cuff" and on_leg:  # a ring round the leg: its phase and direction are tried, not its face
        for side in sides:
            for name in (f"{side}_thigh_front", f"{side}_shin_front"):
                for anchor, up in _ring_anchors(o):
                    for shift in LEG_CUFF_SHIFTS_CM:
                        for inside in (False, True):
                            add(name, anchor=anchor, up_2d=up, inside=inside, shift_up=shift)
    elif role.part == "cuff":
        for side in sides:
            p = pts[f"{side}_forearm_front"]
            for anchor, up in _ring_anchors(o):
                ext = o @ np.asarray(up)
                for inside in (False, True):
                    add(p.name, anchor=anchor, up_2d=up, inside=inside, shift_up=-float(np.ptp(ext)) / 2)
    elif role.part == "sleeve":
        faces = [role.face] if role.face else ["front", "back"]
        for side in sides:
            for f in faces:
                name = f"{side}_upper_arm_{f}" if role.part == "sleeve" else f"{side}_forearm_{f}"
                p = pts[name]
                sh = pts[f"{side}_shoulder"].centre
                for up in _sleeve_ups(o):
                    u = np.asarray(up)
                    ext = o @ u
                    anchor = tuple(float(v) for v in np.array([cx, cy]) + (ext.max() - np.array([cx, cy]) @ u) * u)
                    shift = float((sh - p.centre) @ p.up) - 2.0 + SLEEVE_LIFT_CM
                    for inside in (False, True):
                        add(name, up_2d=up, inside=inside, anchor=anchor, shift_up=shift)
    else:
        point = {"hood": "head_back", "collar": "neck_back", "band": "waist", "pocket": "front_hip"}[role.part]
        if role.part == "hood" and role.side:  # a hood half lies on its side of the head
            point = f"head_{role.side}"
        p = pts[point]
        if role.part in ("collar", "band"):  # a ring round the neck or the waist: its phase and direction are tried
            for anchor, up in _ring_anchors(o):
                for inside in (False, True):
                    add(point, anchor=anchor, up_2d=up, inside=inside)
        else:
            for up in ((0.0, 1.0), (0.0, -1.0)):
                bottom = lo[1] if up[1] > 0 else hi[1]
                # a hood's neck edge starts at the neck; a pocket is centred on its point
                shift = float(pts["neck_back"].position[1]) + LIFT_CM - float(p.position[1]) \
                    if role.part == "hood" else 0.0
                for inside in (False, True):
                    add(point, anchor=(cx, float(bottom)) if role.part == "hood" else (cx, cy), up_2d=up,
                        inside=inside, shift_up=shift)
    if role.side:  # a panel named left or right stays on that side of the body (x > 0 is the wearer's left)
        sign = 1.0 if role.side == "left" else -1.0
        sided = [(n, c) for n, c in out if sign * float(c.positions(o[::8])[:, 0].mean()) > 0]
        out = sided or out
    return out


def _hanging(pattern: Pattern, seams, roles: dict[str, Role]) -> set[str]:
    """The body pieces (bodices, skirts, legs) sewn by their top edge to another's bottom edge: a skirt on a
    bodice, a lower tier on the one above it. They are placed after what they hang from."""
    body = {n for n, r in roles.items() if r.part in ("bodice", "skirt", "leg")}
    out = set()
    for s in seams:
        for (a, ea), (b, eb) in (((s.panel_a, s.edge_a), (s.panel_b, s.edge_b)),
                                 ((s.panel_b, s.edge_b), (s.panel_a, s.edge_a))):
            if a in body and b in body:
                pa, pb = pattern.panel(a), pattern.panel(b)
                ya, yb = pa.outline()[:, 1], pb.outline()[:, 1]
                top = pa.edge_points(ea)[:, 1].mean() > ya.max() - 0.15 * np.ptp(ya)
                bottom = pb.edge_points(eb)[:, 1].mean() < yb.min() + 0.15 * np.ptp(yb)
                if top and bottom:
                    out.add(a)
    return out


def _seam_order(pattern: Pattern, seams, roles: dict[str, Role]) -> list[str]:
    """The panels in the order they are placed: the largest that hangs from no other first (:func:`_hanging`),
    then breadth-first along the seams (larger neighbours first); panels sewn to nothing placed already start
    again from the largest left."""
    area = {p.name: float(np.ptp(p.outline(), axis=0).prod()) for p in pattern.panels}
    nbrs: dict[str, set[str]] = {n: set() for n in area}
    for s in seams:
        nbrs[s.panel_a].add(s.panel_b)
        nbrs[s.panel_b].add(s.panel_a)
    hangs = _hanging(pattern, seams, roles)
    order: list[str] = []
    left = sorted(area, key=lambda n: (n in hangs, -area[n]))
    while left:
        queue = [left[0]]
        while queue:
            n = queue.pop(0)
            if n in order:
                continue
            order.append(n)
            queue += sorted((m for m in nbrs[n] if m not in order), key=lambda m: -area[m])
        left = [n for n in left if n not in order]
    return order


def _kept(panel: Panel) -> Placement:
    """The placement a panel already has."""
    from scipy.spatial.transform import Rotation

    return Placement(Rotation.from_euler("xyz", panel.rotation, degrees=True).as_matrix(),
                     np.asarray(panel.translation, dtype=np.float64), panel.wrap)


def _ring_sector(panel: Panel) -> tuple[tuple[float, float], float] | None:
    """``((x, y), radius)``: the centre and radius of the circle a skirt piece's top edge (its waist) follows, when
    it is a ring sector's inner arc (centred above it, bowed by more than 1.5 cm, within 3 mm of the circle)."""
    n = len(panel.edges)
    tops = [float(panel.edge_points(k, 1.0)[:, 1].mean()) for k in range(n)]
    pts = curves.resample(panel.edge_points(int(np.argmax(tops)), 0.5), np.linspace(0.0, 1.0, 24))
    # the circle through them, by least squares: x^2 + y^2 = 2 a x + 2 b y + c
    a_mat = np.c_[2 * pts, np.ones(len(pts))]
    (a, b, c), *_ = np.linalg.lstsq(a_mat, (pts**2).sum(axis=1), rcond=None)
    r = float(np.sqrt(max(c + a * a + b * b, 0.0)))
    chord = np.linalg.norm(pts[-1] - pts[0])
    u, v = pts[-1] - pts[0], pts - pts[0]
    sag = float(np.abs(u[0] * v[:, 1] - u[1] * v[:, 0]).max() / max(chord, 1e-9))  # its bow off the chord
    off = float(np.abs(np.linalg.norm(pts - [a, b], axis=1) - r).max())
    if sag < 1.5 or off > 0.3 or b <= pts[:, 1].max() or not np.isfinite(r):
        return None
    return (float(a), float(b)), r


def _ring_anchors(outline: np.ndarray, phases: int = RING_PHASES) -> list[tuple[tuple[float, float],
                                                                                tuple[float, float]]]:
    """``(anchor, up)`` candidates for a band sewn round a ring (a cuff, a collar, a waistband): its long side goes
    round the body part, so its up is either way along its short side, and its anchor (what lands on the point,
    e.g. the front of the waist) is one of ``phases`` places along its length: where the garment's edge it meets
    lies there, which its seams decide."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    along = 0 if hi[0] - lo[0] >= hi[1] - lo[1] else 1
    mid = 0.5 * (lo + hi)
    out = []
    for k in range(phases):
        a = mid.copy()
        a[along] = lo[along] + (k + 0.5) / phases * (hi[along] - lo[along])
        for sign in (1.0, -1.0):
            up = [0.0, 0.0]
            up[1 - along] = sign
            out.append(((float(a[0]), float(a[1])), (up[0], up[1])))
    return out


def _sleeve_ups(outline: np.ndarray) -> list[tuple[float, float]]:
    """A sleeve's candidate up directions (towards the cap), the likeliest first: along its longer side, towards
    its wider end (a cap is wider than a cuff); then the other three."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    axis = 0 if hi[0] - lo[0] > hi[1] - lo[1] else 1
    mid = 0.5 * (lo[axis] + hi[axis])
    across = outline[:, 1 - axis]
    wide_high = np.ptp(across[outline[:, axis] > mid]) >= np.ptp(across[outline[:, axis] <= mid])
    first = [0.0, 0.0]
    first[axis] = 1.0 if wide_high else -1.0
    ups = [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0)]
    ups.remove(tuple(first))
    return [tuple(first)] + ups  # type: ignore[list-item]


def auto_arrange(pattern: Pattern, body: Body = Body(), reset: bool = False) -> Arrangement:
    """A placement for every panel (see the module docstring).

    Args:
        pattern: the pattern (cm).
        body: the body to arrange on (the realistic mannequin deformed to it).
        reset: arrange every panel; by default panels that already have a placement (a translation or rotation
            that is not all zero) keep it.

    Returns:
        The :class:`Arrangement`.

    Raises:
        ValueError: an empty pattern.
    """
    if not pattern.panels:
        raise ValueError("the pattern has no panels; draw or load one first")
    pts = body_points(body)
    roles = panel_roles(pattern, body.waist_height)
    names = pattern.panel_names
    keep = {p.name for p in pattern.panels
            if not reset and (any(p.translation) or any(p.rotation) or p.wrap is not None)}
    legs = {n for n, r in roles.items() if r.part == "leg"}
    on_leg = {n for s in pattern.seams for n, m in ((s.panel_a, s.panel_b), (s.panel_b, s.panel_a)) if m in legs}
    cands: dict[str, list[tuple[str, Placement]]] = {}
    for p in pattern.panels:
        cands[p.name] = [("kept", _kept(p))] if p.name in keep else \
            _candidates(p, roles[p.name], pts, p.name in on_leg)
    # the sewn points of every candidate, in 3D
    seams = [s for s in pattern.seams if s.panel_a != s.panel_b]
    ends: dict[tuple[int, str], list[np.ndarray]] = {}
    for j, s in enumerate(seams):
        for side, (pn, e, rg, rev) in enumerate(((s.panel_a, s.edge_a, s.range_a, False),
                                                 (s.panel_b, s.edge_b, s.range_b, s.reverse))):
            k = names.index(pn)
            uv = _edge_samples(pattern.panels[k], e, rg[0], rg[1], rev)
            ends[(j, "ab"[side])] = [c.positions(uv) for _, c in cands[pn]]
    choice = {n: 0 for n in names}
    decided: set[str] = set(keep)

    def upside_down(n: str, c: Placement) -> bool:
        return roles[n].part in ("bodice", "skirt", "leg") and float(c.rotation[1, 1]) < 0.0

    prior = {n: [UPSIDE_DOWN_CM if upside_down(n, c) else 0.0 for _, c in cands[n]] for n in names}

    def cost(n: str, i: int) -> float:
        total = prior[n][i]
        for j, s in enumerate(seams):
            other = s.panel_b if s.panel_a == n else s.panel_a if s.panel_b == n else None
            if other is not None and other in decided:
                ia = i if s.panel_a == n else choice[s.panel_a]
                ib = i if s.panel_b == n else choice[s.panel_b]
                total += float(np.linalg.norm(ends[(j, "a")][ia] - ends[(j, "b")][ib], axis=1).mean())
        return total

    # largest first, then outwards along the seams (each panel fitted, in the first sweep, to the panels placed
    # before it only: so a sewn pair is placed together, not each alone into two halves of a compromise)
    order = _seam_order(pattern, seams, roles)
    for sweep in range(SWEEPS):
        changed = False
        for n in order:
            best = min(range(len(cands[n])), key=lambda i: (cost(n, i), i))
            changed |= best != choice[n]
            choice[n] = best
            decided.add(n)
        if sweep > 0 and not changed:
            break
    placed = tuple(p if p.name in keep else cands[p.name][choice[p.name]][1].apply(p) for p in pattern.panels)
    dist = np.array([float(np.linalg.norm(ends[(j, "a")][choice[s.panel_a]] - ends[(j, "b")][choice[s.panel_b]],
                                          axis=1).mean()) for j, s in enumerate(seams)])
    return Arrangement(replace(pattern, panels=placed), roles, {n: cands[n][choice[n]][0] for n in names}, dist)
