"""The exponential map of the head's displacement onto S^3 (Murata & Hashimoto §5.2)."""

import math

import numpy as np
import pytest

from server.mapping import geodesic_angle, radial_frame, sphere_normal, sphere_point

R = 3.0 / math.pi
W = (0.0, 0.0, 0.0, 1.0)


def random_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_home_is_the_pole_and_points_are_on_the_sphere():
    assert sphere_normal(0.0, 0.0, 0.0, R) == W
    rng = np.random.default_rng(1)
    for p in rng.uniform(-5, 5, size=(200, 3)):
        n = np.array(sphere_normal(*p, R))
        assert abs(np.linalg.norm(n) - 1.0) < 1e-15
        assert np.allclose(sphere_point(p, R), R * n, rtol=0, atol=1e-15)


def test_geodesic_distance_from_home_equals_the_walked_distance():
    rng = np.random.default_rng(2)
    for d, r in zip(random_directions(rng, 300), rng.uniform(0, math.pi * R, 300), strict=True):
        n = sphere_normal(*(r * d), R)
        assert R * geodesic_angle(n, W) == pytest.approx(r, abs=1e-12)
        # and in the direction walked: the xyz part points along d
        assert np.allclose(np.array(n[:3]) / max(math.sin(r / R), 1e-300), d, atol=1e-9)


def test_geodesic_distance_between_points_on_one_radial_walk_is_their_separation():
    rng = np.random.default_rng(3)
    for d in random_directions(rng, 50):
        r1, r2 = sorted(rng.uniform(0, math.pi * R, 2))
        a, b = sphere_normal(*(r1 * d), R), sphere_normal(*(r2 * d), R)
        assert R * geodesic_angle(a, b) == pytest.approx(r2 - r1, abs=1e-12)


def test_antipode_at_pi_r_and_back_home_at_two_pi_r():
    for d in random_directions(np.random.default_rng(4), 20):
        assert np.allclose(sphere_normal(*(math.pi * R * d), R), (0, 0, 0, -1), atol=1e-15)
        assert np.allclose(sphere_normal(*(2 * math.pi * R * d), R), W, atol=2e-15)


def test_periodic_with_period_two_pi_r_along_every_direction():
    rng = np.random.default_rng(5)
    for d, r in zip(random_directions(rng, 100), rng.uniform(0.01, 3, 100), strict=True):
        a = sphere_normal(*(r * d), R)
        b = sphere_normal(*((r + 2 * math.pi * R) * d), R)
        assert np.allclose(a, b, atol=1e-14)


def test_the_map_never_stretches_so_it_is_continuous_across_pi_r():
    # |n(p) - n(q)| <= |p - q| / R everywhere (radially an isometry, sideways it shrinks by
    # sin(r/R)/(r/R)); in particular across the sphere |p| = pi R where it is singular.
    rng = np.random.default_rng(6)
    for d in random_directions(rng, 50):
        for r in (math.pi * R, 2 * math.pi * R, 1e-9):
            for _ in range(5):
                p = r * d
                q = p + rng.normal(scale=1e-3, size=3)
                gap = geodesic_angle(sphere_normal(*p, R), sphere_normal(*q, R))
                assert gap <= np.linalg.norm(p - q) / R * (1 + 1e-9)
    # a fine walk straight through pi R: every step of n is the step of p
    rs = np.linspace(math.pi * R - 0.05, math.pi * R + 0.05, 101)
    d = np.array([0.6, 0.0, 0.8])
    ns = [sphere_normal(*(r * d), R) for r in rs]
    steps = [R * geodesic_angle(a, b) for a, b in zip(ns, ns[1:], strict=False)]
    assert np.allclose(steps, 0.001, atol=1e-12)


def test_series_near_home_matches_the_closed_form():
    for r in (1e-12, 1e-9, 1e-7, 2e-6):
        n = sphere_normal(r, 0.0, 0.0, R)
        assert n[0] == pytest.approx(math.sin(r / R), rel=1e-15)
        assert n[3] == pytest.approx(math.cos(r / R), abs=1e-16)


def test_radial_frame_is_orthonormal_and_carries_w_to_n():
    rng = np.random.default_rng(7)
    for p in rng.uniform(-6, 6, size=(100, 3)):
        f = radial_frame(*p, R)
        assert np.allclose(f @ f.T, np.eye(4), atol=1e-14)
        assert np.linalg.det(f) == pytest.approx(1.0)
        assert np.allclose(f[3], sphere_normal(*p, R), atol=1e-15)
    # tangent directions orthogonal to the walk are untouched
    f = radial_frame(1.0, 0.0, 0.0, R)
    assert np.allclose(f[1], (0, 1, 0, 0)) and np.allclose(f[2], (0, 0, 1, 0))
    assert np.allclose(f[0], (math.cos(1 / R), 0, 0, -math.sin(1 / R)))
