"""BodyCollider: signed distance to the mannequin, inside test and push-out."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from diffgi.garment.body import mannequin
from diffgi.garment.collision import Band, BodyCollider, inside_body
from diffgi.garment.templates import Body
from diffgi.mesh import UVMesh


def _ball():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    return UVMesh(verts_v3=sphere.vertices, faces_f3=sphere.faces)


def test_inside_body_on_a_sphere_and_the_mannequin():
    ball = _ball()
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(2000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radii = rng.uniform(0.0, 2.0, size=2000)
    radii = radii[np.abs(radii - 1.0) > 0.02]  # leave out the faceting band
    points = dirs[: len(radii)] * radii[:, None]
    assert np.array_equal(inside_body(ball, points, samples=50_000), radii < 1.0)
    # the mannequin: points along the spine are inside, a ring of points 10 cm out from the waist is not
    body = mannequin(Body())
    spine = np.stack([np.zeros(20), np.linspace(0.85, 1.65, 20), np.zeros(20)], axis=1)
    assert inside_body(body, spine).all()
    angle = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    ring = np.stack([0.25 * np.cos(angle), np.full(36, 1.0), 0.25 * np.sin(angle)], axis=1)
    assert not inside_body(body, ring).any()
    with pytest.raises(ValueError, match=r"\(P, 3\)"):
        inside_body(body, np.zeros((4, 2)))


def test_push_out_moves_only_points_inside_or_too_close():
    collider = BodyCollider(_ball(), samples=50_000)
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(500, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radii = rng.uniform(0.5, 1.5, size=500)
    points = dirs * radii[:, None]
    out, moved = collider.push_out(points, clearance=0.01)
    assert moved[radii < 1.0].all() and not moved[radii > 1.02].any()  # inside or too close; far ones stay
    assert np.array_equal(out[~moved], points[~moved])  # the rest stay bitwise
    r_out = np.linalg.norm(out[moved], axis=1)
    assert r_out.min() > 1.0 and np.abs(r_out - 1.01).max() < 0.01  # on the offset surface, up to the faceting
    assert not collider.inside(out).any()
    with pytest.raises(ValueError, match="clearance"):
        collider.push_out(points, clearance=-1.0)
    with pytest.raises(ValueError, match="no faces"):
        BodyCollider(UVMesh(verts_v3=np.zeros((3, 3)), faces_f3=np.zeros((0, 3))))


def test_a_second_pass_frees_points_deep_in_the_mannequin():
    """Points 3 to 10 cm deep in the torso and legs: one pass leaves about a tenth inside, three free them."""
    body = mannequin(Body())
    collider = BodyCollider(body)
    rng = np.random.default_rng(2)
    points = rng.uniform([-0.2, 0.2, -0.1], [0.2, 1.5, 0.1], size=(4000, 3))
    depth = collider.signed_distance(points)
    points = points[(depth < -0.03) & (depth > -0.10)]
    once, _ = collider.push_out(points, passes=1)
    thrice, moved = collider.push_out(points, passes=3)
    assert moved.all()
    check = BodyCollider(body, samples=200_000, seed=1)  # judged by another sampling
    assert check.inside(once).mean() > 0.03 and check.inside(thrice).mean() < 0.005


def test_push_out_toward_the_start_keeps_each_point_on_its_starts_side():
    """A point past a ball's middle, started in front of it: the nearest surface is behind, the way back in front."""
    collider = BodyCollider(_ball(), samples=50_000)
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-0.3, 0.3, (200, 2)), rng.uniform(-0.8, -0.2, 200)]  # inside, behind the middle
    starts = points + np.array([0.0, 0.0, 3.0])  # in front of the ball (z = 2.2..2.8), straight ahead
    near, _ = collider.push_out(points, clearance=0.01)
    back, moved = collider.push_out_toward(points, starts, clearance=0.01)
    assert moved.all() and (near[:, 2] < 0).all()  # the nearest surface is the far side
    assert (back[:, 2] > 0).all()  # back toward the start: the near side
    assert np.allclose(back[:, :2], points[:, :2])  # along the way to the start, not along a normal
    assert np.abs(np.linalg.norm(back, axis=1) - 1.01).max() < 0.01 and not collider.inside(back).any()
    # points already clear stay bitwise; a point whose start is inside too falls back to the nearest surface
    clear = np.array([[0.0, 0.0, 1.5]])
    assert np.array_equal(collider.push_out_toward(clear, clear + 1.0)[0], clear)
    deep = np.array([[0.0, 0.0, -0.5]])
    stuck, moved = collider.push_out_toward(deep, np.array([[0.0, 0.0, -0.4]]), clearance=0.01)
    assert moved.all() and stuck[0, 2] < -1.0
    with pytest.raises(ValueError, match=r"\(P, 3\)"):
        collider.push_out_toward(points, starts[:10])
    with pytest.raises(ValueError, match="steps"):
        collider.push_out_toward(points, starts, steps=0)


def test_a_start_inside_the_body_shows_no_way_out():
    """A point past the middle of one ball whose start lies inside another ball: the way to it leaves the first
    ball in front, but a start inside the body is no place the cloth came from, so the point goes to the nearest
    surface (behind), as a point with no way out does."""
    one, two = trimesh.creation.icosphere(subdivisions=4), trimesh.creation.icosphere(subdivisions=4)
    two.apply_translation([0.0, 0.0, 3.0])
    balls = trimesh.util.concatenate([one, two])
    collider = BodyCollider(UVMesh(verts_v3=balls.vertices, faces_f3=balls.faces), samples=50_000)
    point = np.array([[0.0, 0.0, -0.5]])
    got, moved = collider.push_out_toward(point, np.array([[0.0, 0.0, 3.0]]), clearance=0.01)
    near, _ = collider.push_out(point, clearance=0.01)
    assert moved.all() and np.array_equal(got, near) and got[0, 2] < -1.0
    ahead, _ = collider.push_out_toward(point, np.array([[0.0, 0.0, 1.8]]), clearance=0.01)  # a start between them
    assert 1.0 < ahead[0, 2] < 1.05


def test_a_band_looks_again_only_at_points_that_may_have_come_near_and_pushes_the_same():
    """Points around the mannequin, pushed out, moved a little (and some a lot, into the body) and pushed again:
    with a band the second push-out looks up a fraction of them and gives the very same points."""
    collider = BodyCollider(mannequin(Body()))
    rng = np.random.default_rng(4)
    points = rng.uniform([-0.35, 0.1, -0.25], [0.35, 1.7, 0.25], size=(6000, 3))
    band = Band()
    plain, plain_moved = collider.push_out(points, 0.003)
    banded, banded_moved = collider.push_out(points, 0.003, band=band)
    assert np.array_equal(plain, banded) and np.array_equal(plain_moved, banded_moved) and band.queried == 6000
    moved = banded + rng.normal(scale=0.002, size=banded.shape)  # a relax round's worth of moving
    dropped = rng.choice(len(moved), 200, replace=False)
    moved[dropped] = np.array([0.0, 1.2, 0.0])  # and some moved far, into the chest
    for toward in (False, True):
        again = Band(at_p3=band.at_p3.copy(), reach_p=band.reach_p.copy())
        if toward:
            starts = moved + np.array([0.0, 0.0, 1.0])
            want, want_moved = collider.push_out_toward(moved, starts, 0.003)
            got, got_moved = collider.push_out_toward(moved, starts, 0.003, band=again)
        else:
            want, want_moved = collider.push_out(moved, 0.003)
            got, got_moved = collider.push_out(moved, 0.003, band=again)
        assert np.array_equal(want, got) and np.array_equal(want_moved, got_moved)
        assert want_moved[dropped].all()  # the far-moved points were looked at and pushed out
        assert again.queried < 0.3 * len(moved)  # the rest, far out and moved little, were not looked up
    assert len(Band().near(moved)) == len(moved)  # a band that has seen nothing looks at everything
    assert len(band.near(moved[:10])) == 10  # nor does it hold for points of another count


def test_the_body_samples_are_kept_on_disk_and_read_back_without_sampling(tmp_path, monkeypatch):
    monkeypatch.setenv("DIFFGI_CACHE", str(tmp_path))
    ball = _ball()
    first = BodyCollider(ball, samples=5000, seed=3)
    assert len(list((tmp_path / "collider").glob("*.npz"))) == 1

    def no_sampling(*args, **kwargs):
        raise AssertionError("sampled again")

    monkeypatch.setattr(trimesh.sample, "sample_surface", no_sampling)
    again = BodyCollider(ball, samples=5000, seed=3)
    assert np.array_equal(again.points_s3, first.points_s3) and np.array_equal(again.normals_s3, first.normals_s3)
    with pytest.raises(AssertionError, match="sampled again"):  # another body, seed or count is its own entry
        BodyCollider(ball, samples=5000, seed=4)
    moved = UVMesh(verts_v3=ball.verts_v3 * 1.01, faces_f3=ball.faces_f3)
    with pytest.raises(AssertionError, match="sampled again"):
        BodyCollider(moved, samples=5000, seed=3)
    (next((tmp_path / "collider").glob("*.npz"))).write_bytes(b"not a cache")  # unreadable: sampled afresh
    monkeypatch.undo()
    monkeypatch.setenv("DIFFGI_CACHE", str(tmp_path))
    fresh = BodyCollider(ball, samples=5000, seed=3)
    assert np.array_equal(fresh.points_s3, first.points_s3)
