import numpy as np
import pytest

from src.data.primitives import Box, Capsule, Cylinder, box, capsule_between, cylinder_between, rotation_zyx

PRIMS = [
    box((0.1, -0.2, 0.3), (0.4, 0.2, 0.6), yaw=0.4, pitch=0.2, roll=-0.3),
    cylinder_between((0, 0, 0), (0.2, 0.1, 0.5), 0.15),
    capsule_between((-0.3, 0, 0), (0.3, 0.1, 0.2), 0.1),
    Capsule(radius=0.2, half_length=0.0),  # a sphere
]


@pytest.mark.parametrize("prim", PRIMS, ids=["box", "cylinder", "capsule", "sphere"])
def test_sdf_matches_brute_force_distance_to_surface(prim, rng):
    surface, _ = prim.sample_surface(200000, rng)
    query = rng.uniform(-0.8, 0.8, size=(300, 3))
    from scipy.spatial import cKDTree

    brute, _ = cKDTree(surface).query(query)
    d = prim.sdf(query)
    # |sdf| is the distance to the surface; dense samples give an upper bound within their spacing
    assert np.all(np.abs(d) <= brute + 1e-9)
    assert np.allclose(np.abs(d), brute, atol=0.01)


@pytest.mark.parametrize("prim", PRIMS, ids=["box", "cylinder", "capsule", "sphere"])
def test_surface_samples_and_normals(prim, rng):
    pts, nrm = prim.sample_surface(5000, rng)
    assert np.abs(prim.sdf(pts)).max() < 1e-9
    assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0)
    # a small step along the normal goes outside, against it inside
    assert (prim.sdf(pts + 1e-3 * nrm) > 0).all() and (prim.sdf(pts - 1e-3 * nrm) < 0).mean() > 0.99


def test_area_matches_sampling_density(rng):
    b = Box(half=np.array([0.5, 0.25, 0.1]))
    assert b.area == pytest.approx(2 * (1.0 * 0.5 + 0.5 * 0.2 + 1.0 * 0.2))
    c = Cylinder(radius=0.5, half_height=0.5)
    assert c.area == pytest.approx(2 * np.pi * 0.5 * 1.0 + 2 * np.pi * 0.25)


def test_rotation_is_orthonormal():
    r = rotation_zyx(0.3, -0.2, 1.1)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)


def test_uniform_scaling_keeps_sdf_exact(rng):
    prim = PRIMS[0]
    scaled = prim.transformed(2.0, np.array([1.0, 0.0, 0.0]))
    q = rng.normal(size=(100, 3))
    assert np.allclose(scaled.sdf(2.0 * q + [1.0, 0, 0]), 2.0 * prim.sdf(q))


@pytest.mark.parametrize("prim", PRIMS, ids=["box", "cylinder", "capsule", "sphere"])
def test_aabb_is_exact_under_rotation(prim, rng):
    rot = rotation_zyx(0.7, 0.3, -0.4)
    pts, _ = prim.sample_surface(200000, rng)
    world = pts @ rot.T
    box_ = prim.aabb(rot)
    assert (world >= box_[0] - 1e-9).all() and (world <= box_[1] + 1e-9).all()
    assert np.allclose(world.min(0), box_[0], atol=0.01) and np.allclose(world.max(0), box_[1], atol=0.01)
