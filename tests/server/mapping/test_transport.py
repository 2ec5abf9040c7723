"""The transported frame: orthonormal on long paths, holonomy of loops, through the antipode."""

import math

import numpy as np
import pytest

from server.mapping import (
    Mapper,
    MappingConfig,
    TransportedFrame,
    orthonormality_error,
    radial_frame,
    sphere_normal,
)
from server.mapping.transport import orthonormalise_tangent, rotate_tangent
from tests.server.mapping.paths import Walker, arc, line, plane_rotation_rows

R = 3.0 / math.pi
# walks beyond the tracker's reach need a larger full scale (the geometry is what is tested here)
WIDE = MappingConfig(full_scale_m=50.0)


def test_orthonormal_after_ten_million_random_steps():
    # 10^7 steps of the transport kernel with the frame's re-orthonormalisation cadence, as
    # 1000 independent chains of 10^4 random steps each, run side by side on numpy arrays.
    rng = np.random.default_rng(10)
    chains, steps = 1000, 10_000
    every = TransportedFrame().reortho_every
    eye = np.eye(4)
    rows = tuple(tuple(np.full(chains, eye[i, j]) for j in range(4)) for i in range(3))
    n = tuple(np.full(chains, eye[3, j]) for j in range(4))
    sizes = rng.uniform(1e-4, 0.3, chains)  # step sizes from tiny to wide, per chain
    for k in range(1, steps + 1):
        g = rng.normal(size=(4, chains)) * sizes
        v = [n[j] + g[j] for j in range(4)]
        norm = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2 + v[3] ** 2)
        v = tuple(x / norm for x in v)
        rows = rotate_tangent(rows, n, v)
        n = v
        if k % every == 0:
            rows = orthonormalise_tangent(*rows, n)
    frames = np.stack([np.stack(r, axis=-1) for r in (*rows, n)], axis=1)  # (chains, 4, 4)
    # The issue asks for 1e-12. The error does not build up at all: it stays at the level of a
    # few roundings (unrenormalised, it grows like sqrt(steps): 4e-14 after 10^4 steps, and
    # about 1e-12 after 10^7 on one chain).
    assert orthonormality_error(frames) < 1e-14
    assert np.allclose(np.linalg.det(frames), 1.0)


def test_one_frame_stays_orthonormal_on_a_long_random_walk():
    # the production object on one long chain: a random walk of the head (2 cm steps)
    rng = np.random.default_rng(11)
    steps = 300_000
    p = np.cumsum(rng.normal(scale=0.02, size=(steps, 3)), axis=0)
    r = np.linalg.norm(p, axis=1, keepdims=True)
    n = np.hstack([np.sin(r / R) * p / r, np.cos(r / R)])
    frame = TransportedFrame()
    errors = []
    for chunk in np.array_split(n, 6):
        for v in chunk.tolist():
            frame.move_to(tuple(v))
        errors.append(orthonormality_error(frame.as_array()))
    assert max(errors) < 1e-14  # bounded, not growing: see above
    assert frame.n == tuple(n[-1])
    assert np.linalg.det(frame.as_array()) == pytest.approx(1.0)


@pytest.mark.parametrize("phi", [math.pi / 2, 1.0])
def test_great_circle_loop_turns_the_frame_by_its_enclosed_area(phi):
    # Out along x to the equator (pi R / 2), along the equator by phi (|p| = pi R / 2 maps to
    # the great circle through x and z), back home: a geodesic triangle with area phi on the
    # unit sphere, so by Gauss-Bonnet the holonomy is a turn by phi in the x-z plane.
    walker = Walker(Mapper(WIDE))
    a = math.pi * R / 2
    walker.path(line((0, 0, 0), (a, 0, 0), 400))
    walker.path(arc(a, 0.0, phi, 400))
    end = (a * math.cos(phi), 0.0, a * math.sin(phi))
    frame = walker.path(line(end, (0, 0, 0), 400))[-1]
    assert np.allclose(frame, plane_rotation_rows(phi, 0, 2), atol=1e-9)


@pytest.mark.parametrize(("plane", "axes"), [("xz", (0, 2)), ("xy", (0, 1)), ("zy", (2, 1))])
@pytest.mark.parametrize("sense", [1, -1])
def test_small_loop_holonomy_is_the_enclosed_spherical_area(plane, axes, sense):
    # A circle of radius a about home maps to a latitude circle at polar angle a / R; the cap
    # it bounds has area 2 pi (1 - cos(a / R)) on the unit sphere (about pi a^2 / R^2 = K A).
    a = 0.1
    walker = Walker(Mapper(WIDE))
    first = arc(a, 0.0, 0.0, 1, plane)[0]
    walker.path(line((0, 0, 0), first, 20))
    walker.path(arc(a, 0.0, sense * 2 * math.pi, 4000, plane))
    frame = walker.path(line(first, (0, 0, 0), 20))[-1]
    omega = sense * 2 * math.pi * (1 - math.cos(a / R))
    assert omega == pytest.approx(sense * math.pi * a * a / (R * R), rel=2e-3)
    expected = plane_rotation_rows(omega, *axes)
    assert np.allclose(frame, expected, atol=1e-6)
    turned = math.atan2(frame[axes[0], axes[1]], frame[axes[0], axes[0]])
    assert turned == pytest.approx(omega, rel=1e-5)


def test_out_and_back_on_one_line_has_no_holonomy():
    walker = Walker(Mapper(WIDE))
    walker.path(line((0, 0, 0), (1.2, 0.3, -0.7), 300))
    frame = walker.path(line((1.2, 0.3, -0.7), (0, 0, 0), 300))[-1]
    assert np.allclose(frame, np.eye(4), atol=1e-12)


def test_straight_walk_through_the_antipode_is_continuous_and_periodic():
    walker = Walker(Mapper(WIDE))
    d = np.array([0.0, 0.6, -0.8])
    step = 0.01
    rs = np.arange(1, int(2.2 * math.pi * R / step) + 1) * step
    frames = walker.path([tuple(r * d) for r in rs])
    for r, f in zip(rs, frames, strict=True):
        assert np.allclose(f, radial_frame(*(r * d), R), atol=1e-11)
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) <= 2 * step / R * (1 + 1e-9)
    k = int(round(math.pi * R / step)) - 1  # r = pi R within rounding of the grid
    assert np.allclose(frames[k][3], (0, 0, 0, -1), atol=step / R)
    back = int(round(2 * math.pi * R / step)) - 1
    assert np.allclose(frames[back], np.eye(4), atol=step / R)


def test_walk_past_the_antipode_off_its_centre_line_is_continuous():
    walker = Walker(Mapper(WIDE))
    step = 0.005
    pts = [(x, 0.05, 0.2) for x in np.arange(-4.0, 4.0, step)]
    walker.step(pts[0])
    frames = walker.path(pts[1:])
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) <= 2 * step / R * (1 + 1e-9)
    assert max(orthonormality_error(f) for f in frames) < 1e-13


def test_walking_on_the_antipodal_sphere_does_not_turn_the_frame():
    # every point at distance pi R maps to the antipode: n stays put, so must the frame
    walker = Walker(Mapper(WIDE))
    a = math.pi * R
    before = walker.path(line((0, 0, 0), (a, 0, 0), 300))[-1]
    frames = walker.path([(a * math.cos(t), a * math.sin(t), 0) for t in np.linspace(0, 2, 200)])
    for f in frames:
        assert np.allclose(f, before, atol=1e-12)


def test_a_jump_is_integrated_along_the_straight_room_path():
    target = (2.5, 0.3, -0.4)  # beyond the antipode (pi R = 3 m) in one sample
    jumped = Mapper(MappingConfig(full_scale_m=50.0, max_speed_mps=None))
    Walker(jumped).step((0, 0, 0))
    out = Walker(jumped).step(target)
    assert jumped.stats.substeps > 0
    walked = Walker(Mapper(WIDE))
    slow = walked.path(line((0, 0, 0), target, 500))[-1]
    assert np.allclose(out.view.frame, slow, atol=1e-12)
    assert np.allclose(out.view.frame, radial_frame(*target, R), atol=1e-12)


def test_move_to_the_exact_antipode_stays_orthonormal():
    frame = TransportedFrame()
    frame.move_to((0.0, 0.0, 0.0, -1.0))
    assert frame.n == (0.0, 0.0, 0.0, -1.0)
    assert orthonormality_error(frame.as_array()) < 1e-15
    assert np.linalg.det(frame.as_array()) == pytest.approx(1.0)
    v = sphere_normal(0.3, -0.2, 0.1, R)
    frame.move_to(v)
    assert frame.n == v and orthonormality_error(frame.as_array()) < 1e-15


@pytest.mark.parametrize(("plane", "axes", "stretch_power"), [("xz", (0, 2), 1), ("yz", (1, 2), 2)])
def test_small_loop_away_from_home_turns_by_curvature_times_its_image_area(plane, axes,
                                                                         stretch_power):
    # Around p0 = (r0, 0, 0) the map stretches tangential directions by sin(r0/R) / (r0/R)
    # and keeps radial ones, so a small circle of radius a there has an image of area
    # pi a^2 (stretch)^k, k = 1 for a radial-tangential plane, 2 for a tangential one; the
    # holonomy is K times that area, K = 1 / R^2 (to relative order (a / R)^2).
    r0, a = 1.0, 0.05
    stretch = math.sin(r0 / R) / (r0 / R)
    i, j = "xyz".index(plane[0]), "xyz".index(plane[1])
    centre = np.array([r0, 0.0, 0.0])

    def on_circle(th):
        p = centre.copy()
        p[i] += a * math.cos(th)
        p[j] += a * math.sin(th)
        return tuple(p)

    walker = Walker(Mapper(WIDE))
    start = on_circle(0.0)
    walker.path(line((0, 0, 0), start, 100))
    walker.path([on_circle(th) for th in np.linspace(0, 2 * math.pi, 3001)[1:]])
    frame = walker.path(line(start, (0, 0, 0), 100))[-1]
    expected = math.pi * a * a * stretch ** stretch_power / (R * R)
    # the loop's tangent plane, carried home along the radial path, is the plane of `axes`
    turned = math.atan2(frame[axes[0], axes[1]], frame[axes[0], axes[0]])
    assert turned == pytest.approx(expected, rel=3e-3)  # measured: 2e-4 and 8e-4
    others = [k for k in range(4) if k not in axes]
    assert np.allclose(frame[np.ix_(others, others)], np.eye(2), atol=1e-9)
