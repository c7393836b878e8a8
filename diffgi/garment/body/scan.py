"""The realistic mannequin: GarmentCode's average body, deformed to measurements.

The body (``resources/body/mean_all.npz``, MIT, see ``mean_all.ATTRIBUTION.md``) is a watertight scan-like mesh of
23,752 vertices in metres, standing on ``y = 0``, facing ``+z``, arms about 45 degrees down, with a part label per
vertex (torso and head, arms, legs).

The deformation keeps the body's shape and moves its landmarks (:mod:`.landmarks`) to the measurements:

- heights: a piecewise-linear map of ``y`` through the floor, crotch, hip, waist, bust, armpit, shoulder and top
  of the head, from the body's own heights to the requested ones;
- girths: the torso and legs scaled horizontally about the body's axis by a factor that varies with height,
  equal at the hip, waist and bust to requested / measured girth (the shoulders scaled in x to the shoulder width;
  feet and head unscaled);
- arms: moved with their shoulder point, turned about it to the arm angle and stretched along their axis to the
  arm length; a weight diffused from the arm labels over the mesh blends the arm's motion into the torso's, so the
  surface stays continuous at the armpits.

The result is measured again and the factors corrected (four rounds), so the measurements of the deformed mesh
meet the request to a few millimetres (``benchmarks/bench_body.py`` gives the figures over sampled bodies).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from diffgi.garment.body.landmarks import LEFT_ARM, RIGHT_ARM, Landmarks, Measurer
from diffgi.garment.templates import Body
from diffgi.mesh import UVMesh
from diffgi.paths import resources_dir

ROUNDS = 4  # measure-and-correct rounds of the deformation


@dataclass(frozen=True)
class SegmentedBody:
    """A body mesh with a part label per vertex (see :mod:`.landmarks`).

    Attributes:
        verts_v3: ``(V, 3)`` metres.
        faces_f3: ``(F, 3)`` outward-wound triangles.
        part_v: ``(V,)`` uint8 part labels.
    """

    verts_v3: np.ndarray
    faces_f3: np.ndarray
    part_v: np.ndarray

    def mesh(self) -> UVMesh:
        """The body as a :class:`~diffgi.mesh.UVMesh` of one group ``"body"`` (its own copy of the arrays)."""
        return UVMesh(verts_v3=self.verts_v3.copy(), faces_f3=self.faces_f3.copy(), group_names=["body"])

    def landmarks(self) -> Landmarks:
        """Its landmarks (:class:`.landmarks.Landmarks`)."""
        return Measurer(self.verts_v3, self.faces_f3, self.part_v).landmarks()


@functools.lru_cache(maxsize=1)
def average_body() -> SegmentedBody:
    """GarmentCode's average body as shipped (undeformed).

    Raises:
        FileNotFoundError: the resources folder lacks ``body/mean_all.npz`` (a broken install).
    """
    path = resources_dir() / "body" / "mean_all.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: the realistic body is missing; reinstall diffgi or use the dress form "
                                f"(mannequin(kind='dress_form'))")
    with np.load(path, allow_pickle=False) as d:
        return SegmentedBody(d["verts"].astype(np.float64), d["faces"].astype(np.int64), d["part"].copy())


@functools.lru_cache(maxsize=1)
def _source() -> tuple[SegmentedBody, Landmarks, np.ndarray]:
    body = average_body()
    return body, body.landmarks(), _arm_weight(body)


def _arm_weight(body: SegmentedBody, rounds: int = 150) -> np.ndarray:
    """``(V, 2)`` weight of the left and right arm's motion: the arm labels diffused over the mesh's edges."""
    from scipy import sparse

    f = body.faces_f3
    n = len(body.verts_v3)
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    adj = sparse.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    adj.data[:] = 1.0
    walk = sparse.diags(1.0 / np.asarray(adj.sum(axis=1)).ravel()) @ adj
    w = np.stack([(body.part_v == LEFT_ARM), (body.part_v == RIGHT_ARM)], axis=1).astype(np.float64)
    for _ in range(rounds):
        w = walk @ w
    return w


def _check(body: Body) -> None:
    order = [("inseam", body.inseam), ("hip height", body.hip_height), ("waist height", body.waist_height),
             ("shoulder height", body.shoulder_height), ("height", body.height)]
    for (a, va), (b, vb) in zip(order[:-1], order[1:], strict=True):
        if not 0 < va < vb:
            raise ValueError(f"the body's {a} ({va:.1f} cm) must be above the floor and below its {b} ({vb:.1f} cm)")
    for name in ("bust", "waist", "hip", "shoulder_width", "arm_length"):
        if not 10.0 <= getattr(body, name) <= 300.0:
            raise ValueError(f"the body's {name} of {getattr(body, name):.1f} cm is outside 10-300 cm")
    if not 0.0 <= body.arm_angle <= 80.0:
        raise ValueError(f"the arm angle of {body.arm_angle:.1f} degrees is outside 0-80")


@dataclass
class _Factors:
    """What the deformation is asked for, in the units it works in (metres, ratios, radians); corrected each round."""

    knots_t: np.ndarray  # target heights of the source's height knots
    girth: dict[str, float]  # scale factors at hip, waist, bust
    shoulder_x: float
    arm_length: float
    arm_turn: float


def _knots(src: Landmarks) -> np.ndarray:
    sh = float(src.shoulder[:, 1].mean())
    return np.array([0.0, src.crotch_y, src.hip_y, src.waist_y, src.bust_y, src.armpit_y, sh, src.height])


def _targets(src: Landmarks, body: Body) -> np.ndarray:
    """Target heights (metres) of the source knots: floor, crotch, hip, waist, bust, armpit, shoulder, top."""
    k = _knots(src)
    waist, sh = body.waist_height / 100, body.shoulder_height / 100

    def between(y: float) -> float:  # bust and armpit keep their place between waist and shoulder
        return waist + (y - k[3]) / (k[6] - k[3]) * (sh - waist)

    return np.array([0.0, body.inseam / 100, body.hip_height / 100, waist, between(k[4]), between(k[5]), sh,
                     body.height / 100])


def _deform(src_body: SegmentedBody, src: Landmarks, weight: np.ndarray, f: _Factors) -> np.ndarray:
    """``(V, 3)`` the deformed vertices."""
    v = src_body.verts_v3
    ks = _knots(src)
    y = v[:, 1]
    # horizontal factors at the knots: feet and head 1, legs towards the hip's, torso its own girths
    s_hip, s_waist, s_bust = f.girth["hip"], f.girth["waist"], f.girth["bust"]
    ys = np.array([0.0, 0.5 * ks[1], ks[1], ks[2], ks[3], ks[4], ks[5], ks[6], ks[6] + 0.06, ks[7]])
    sx = np.array([1.0, 0.5 * (1 + s_hip), s_hip, s_hip, s_waist, s_bust, s_bust, f.shoulder_x, 1.0, 1.0])
    sz = np.array([1.0, 0.5 * (1 + s_hip), s_hip, s_hip, s_waist, s_bust, s_bust, 0.5 * (1 + s_bust), 1.0, 1.0])
    zc = np.interp(y, [src.hip_y, src.waist_y, src.bust_y],
                   [src.torso_z["hip"], src.torso_z["waist"], src.torso_z["bust"]])
    torso = np.stack([v[:, 0] * np.interp(y, ys, sx), np.interp(y, ks, f.knots_t),
                      zc + (v[:, 2] - zc) * np.interp(y, ys, sz)], axis=1)
    out = torso.copy()
    for side, arm in ((0, LEFT_ARM), (1, RIGHT_ARM)):
        w = weight[:, side]
        near = w > 1e-4
        s_pt = src.shoulder[side]
        s_new = np.array([s_pt[0] * f.shoulder_x, np.interp(s_pt[1], ks, f.knots_t),
                          s_pt[2]])  # where the torso map takes the shoulder point (x scaled, depth kept)
        u = (src.wrist[side] - s_pt) / np.linalg.norm(src.wrist[side] - s_pt)
        q = v[near] - s_pt
        q = q + (f.arm_length - 1.0) * (q @ u)[:, None] * u  # stretched along the arm
        a = f.arm_turn if arm == LEFT_ARM else -f.arm_turn
        c, s = np.cos(a), np.sin(a)
        q = np.stack([c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1], q[:, 2]], axis=1)  # turned about z
        out[near] = (1 - w[near, None]) * out[near] + w[near, None] * (s_new + q)
    return out


def average_measurements() -> Body:
    """The measurements of the average body itself (:class:`~diffgi.garment.templates.Body`, cm), as
    :mod:`.landmarks` takes them: the body GarmentCode's patterns were drafted on, so that
    ``deformed_body(average_measurements())`` is the average body within millimetres."""
    m = _source()[1].measurements()
    return Body(**{k: round(float(v), 2) for k, v in m.items()})


def drafted_on(kind: str) -> Body | None:
    """The body a pattern format's placements were made for: GarmentCode's average body for GarmentCode and
    NeurIPS'21 specifications (``kind`` as :func:`diffgi.garment.io.sniff` names them), ``None`` (no particular
    body) otherwise."""
    return average_measurements() if kind in ("garmentcode", "neurips21") else None


def deformed_body(body: Body = Body()) -> SegmentedBody:
    """The average body deformed to ``body``'s measurements (see the module docstring); 2-3 s the first time,
    then read from the cache folder (:func:`diffgi.paths.cache_root`, ``body/``) in milliseconds, and kept in the
    process for the last 8 bodies asked for.

    Raises:
        ValueError: measurements out of order (inseam above the hip, ...) or out of range.
    """
    _check(body)
    return _deformed(body)


BODY_CACHE_VERSION = 1  # bump when a change outside the hashed files changes the deformation


def _cache_path(body: Body) -> Path:
    """The cache file of ``body``'s deformed mesh: keyed by the measurements, the source body's bytes, the
    deformation's own source files and the numerical libraries' versions."""
    import hashlib
    import sys

    import scipy

    from diffgi.paths import cache_root

    h = hashlib.sha256(f"v{BODY_CACHE_VERSION} {body!r} numpy {np.__version__} scipy {scipy.__version__}".encode())
    here = Path(__file__).resolve().parent
    for f in (resources_dir() / "body" / "mean_all.npz", here / "scan.py", here / "landmarks.py",
              here / "sections.py", Path(sys.modules[Body.__module__].__file__)):
        h.update(f.read_bytes())
    return cache_root() / "body" / f"{h.hexdigest()[:32]}.npz"


def _from_cache(body: Body) -> SegmentedBody | None:
    """The deformed body kept on disk by an earlier process, if any (an unreadable file is ignored)."""
    from diffgi.paths import read_cached

    d = read_cached(_cache_path(body), ("verts", "faces", "part"))
    return None if d is None else SegmentedBody(d["verts"].astype(np.float64), d["faces"].astype(np.int64), d["part"])


def _to_cache(body: Body, made: SegmentedBody) -> None:
    """Keep ``made`` on disk for the next process; a cache that cannot be written is skipped."""
    from diffgi.paths import keep_cached

    keep_cached(_cache_path(body), verts=made.verts_v3, faces=made.faces_f3, part=made.part_v)


@functools.lru_cache(maxsize=8)
def _deformed(body: Body) -> SegmentedBody:
    kept = _from_cache(body)
    if kept is not None:
        return kept
    made = _deform_to(body)
    _to_cache(body, made)
    return made


def _deform_to(body: Body) -> SegmentedBody:
    src_body, src, weight = _source()
    m = src.measurements()
    f = _Factors(_targets(src, body), {k: getattr(body, k) / m[k] for k in ("hip", "waist", "bust")},
                 body.shoulder_width / m["shoulder_width"], body.arm_length / m["arm_length"],
                 np.radians(body.arm_angle - m["arm_angle"]))
    for r in range(ROUNDS):
        out = SegmentedBody(_deform(src_body, src, weight, f), src_body.faces_f3, src_body.part_v)
        if r == ROUNDS - 1:
            return out
        got = out.landmarks()
        have = got.measurements()
        for k in ("hip", "waist", "bust"):
            f.girth[k] *= getattr(body, k) / have[k]
        f.shoulder_x *= body.shoulder_width / have["shoulder_width"]
        f.arm_length *= body.arm_length / have["arm_length"]
        f.arm_turn += np.radians(body.arm_angle - have["arm_angle"])
        miss = _targets(src, body) - _knots(got)
        f.knots_t[[1, 6, 7]] += miss[[1, 6, 7]]  # crotch, shoulder, top: the heights a Body asks for
    raise AssertionError("unreachable")
