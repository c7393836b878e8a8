"""The finish of a learned drape: smoothing, the relax in rounds, the push-out after each round."""

from __future__ import annotations

import numpy as np
import pytest

from diffgi.finish import Finish, rounds_of
from diffgi.garment import templates
from diffgi.garment.layout import flat_mesh
from diffgi.relax import rest_edges


def test_relax_steps_split_into_rounds():
    assert rounds_of(40, 5) == [8, 8, 8, 8, 8] and rounds_of(20, 3) == [7, 7, 6]
    assert rounds_of(2, 5) == [1, 1] and rounds_of(0, 4) == [0]


class _Floor:
    """A collider that keeps vertices above ``y = 0`` and counts its calls."""

    calls = 0

    def push_out(self, verts, clearance, band=None):
        self.calls += 1
        moved = verts[:, 1] < clearance
        out = verts.copy()
        out[moved, 1] = clearance
        return out, moved


@pytest.fixture(scope="module")
def skirt():
    return flat_mesh(templates.sample(seed=1, family="skirt")[3], max_area=20.0)


def test_the_finish_smooths_relaxes_and_pushes_out_in_rounds(skirt):
    rng = np.random.default_rng(0)
    rough = skirt.verts_v3 + rng.normal(0, 0.004, skirt.verts_v3.shape)
    rough[:, 1] -= rough[:, 1].min() + 0.02  # the hem below the floor
    finish = Finish(skirt, anchor=1e-4, inner=10)
    timings: dict[str, float] = {}
    same, none_moved = finish(rough, smooth=0, relax=0, rounds=3)
    assert np.array_equal(same, rough) and not none_moved.any()
    assert finish._relaxer is None and finish._smoother is None  # nothing built for nothing
    floor = _Floor()
    out, moved = finish(rough, smooth=5, relax=12, rounds=3, collider=floor, clearance=0.001, timings=timings)
    assert floor.calls == 3 and set(timings) == {"smooth", "relax", "collide"}
    assert moved.any() and out[:, 1].min() >= 0.001 - 1e-12
    edges, rest = rest_edges(skirt)

    def strain(v):
        return np.median(np.abs(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) / rest - 1))

    assert strain(out) < 0.5 * strain(rough)
    smoothed_only, _ = finish(rough, smooth=5, relax=0, rounds=1)
    assert not np.array_equal(smoothed_only, rough) and strain(smoothed_only) < strain(rough)


def test_given_starts_the_push_out_goes_back_toward_them(skirt):
    """With where each vertex started, the finish asks the collider for the way back, not the nearest surface."""
    import trimesh

    from diffgi.garment.collision import BodyCollider
    from diffgi.mesh import UVMesh

    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))  # a block the skirt's middle was put into, from the front
    collider = BodyCollider(UVMesh(verts_v3=box.vertices, faces_f3=box.faces), samples=20_000)
    verts = skirt.verts_v3 - skirt.verts_v3.mean(0)
    verts = verts * (0.3 / np.abs(verts).max())  # within the block's extent
    verts[:, 2] = -0.15  # a flat sheet 5 cm from the block's back face, 15 cm past its middle
    starts = verts + np.array([0.0, 0.0, 0.6])  # it came from in front of the block
    finish = Finish(skirt, anchor=1e-4, inner=10)
    near, _ = finish(verts, smooth=0, relax=0, rounds=1, collider=collider, clearance=0.005)
    back, moved = finish(verts, smooth=0, relax=0, rounds=1, collider=collider, clearance=0.005, starts_v3=starts)
    inside = (np.abs(verts[:, :2]) < 0.2).all(axis=1)
    middle = (np.abs(verts[:, :2]) < 0.12).all(axis=1)  # nearer the back face than any side face
    assert middle.any() and moved[inside].all()
    assert (near[middle, 2] < -0.2).all() and (back[middle, 2] > 0.2).all()  # behind the block; in front of it


def test_systems_built_on_two_threads_at_once_are_built_once(skirt):
    from concurrent.futures import ThreadPoolExecutor

    finish = Finish(skirt, anchor=1e-4, inner=10)
    with ThreadPoolExecutor(4) as pool:
        smoothers = list(pool.map(lambda _: finish.smoother, range(4)))
        relaxers = list(pool.map(lambda _: finish.relaxer, range(4)))
    assert all(s is smoothers[0] for s in smoothers) and all(r is relaxers[0] for r in relaxers)
