"""Transforms against their definitions: plane rotations, composition order, frames, cross4."""

import math

import numpy as np
import pytest

from server.fourd import GeometryError
from server.fourd.transforms import (
    PLANES,
    compose,
    cross4,
    frame_from_normal,
    parse_rotations,
    rotation,
    rotation_deg,
    rotation_from_frame,
    scale,
    translation,
)


@pytest.mark.parametrize("plane", PLANES)
def test_quarter_turn_takes_first_axis_to_second(plane):
    a, b = "xyzw".index(plane[0]), "xyzw".index(plane[1])
    r = rotation(plane, math.pi / 2)
    e = np.eye(4)
    assert np.allclose(r.apply(e[a]), e[b])
    assert np.allclose(r.apply(e[b]), -e[a])
    others = [i for i in range(4) if i not in (a, b)]
    assert np.allclose(r.apply(e[others]), e[others])
    assert np.isclose(np.linalg.det(r.linear), 1.0)


def test_composition_applies_in_the_order_given():
    p = np.array([1.0, 0, 0, 0])
    t = compose(translation(w=2), rotation_deg("xw", 90))  # translate first, then rotate
    # (1,0,0,2) rotated in xw by 90 deg: x' = -w, w' = x
    assert np.allclose(t.apply(p), [-2, 0, 0, 1])
    t2 = compose(rotation_deg("xw", 90), translation(w=2))
    assert np.allclose(t2.apply(p), [0, 0, 0, 3])
    assert np.allclose(t.inverse().apply(t.apply(p)), p)


def test_scale_and_parse_rotations():
    assert np.allclose(scale(3).apply([1, 2, 3, 4]), [3, 6, 9, 12])
    r = parse_rotations("xw=30, yz=10")
    expect = rotation_deg("yz", 10).linear @ rotation_deg("xw", 30).linear
    assert np.allclose(r.linear, expect)
    for bad in ("xq=3", "xw", "xw=abc", "xx=1"):
        with pytest.raises(GeometryError):
            parse_rotations(bad)
    with pytest.raises(GeometryError):
        scale(0)


def test_rotation_from_frame_maps_world_to_frame_coordinates():
    frame = frame_from_normal([1, 2, -1, 0.5])
    r = rotation_from_frame(frame)
    assert np.allclose(r.apply(frame[3]), [0, 0, 0, 1])
    assert np.allclose(r.apply(frame[0]), [1, 0, 0, 0])
    with pytest.raises(GeometryError, match="orthonormal"):
        rotation_from_frame(np.diag([1, 1, 1, 2.0]))


def test_cross4_is_orthogonal_and_positively_oriented():
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=(3, 50, 4))
    x = cross4(a, b, c)
    for v in (a, b, c):
        assert np.allclose(np.einsum("ij,ij->i", x, v), 0, atol=1e-9)
    dets = np.linalg.det(np.stack([a, b, c, x], axis=1))
    assert np.allclose(dets, np.einsum("ij,ij->i", x, x))
    e = np.eye(4)
    assert np.allclose(cross4(e[0], e[1], e[2]), e[3])


def test_frame_from_normal():
    assert np.allclose(frame_from_normal([0, 0, 0, 2]), np.eye(4))
    rng = np.random.default_rng(2)
    for n in list(rng.normal(size=(20, 4))) + [np.array([0, 0, 0, -1.0])]:
        f = frame_from_normal(n)
        assert np.allclose(f @ f.T, np.eye(4))
        assert np.isclose(np.linalg.det(f), 1.0)
        assert np.allclose(f[3], n / np.linalg.norm(n))
    with pytest.raises(GeometryError):
        frame_from_normal([0, 0, 0, 0])
