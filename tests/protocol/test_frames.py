"""Ascension's angles, matrix and quaternion conventions, and the conversion to the room frame."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.motionstar import Format, TrackerToRoom, decode_records
from protocol.motionstar.frames import (
    angles_from_rotation,
    ascension_matrix,
    matrix_from_quat,
    quat_from_matrix,
    quat_normalise,
    rotation_from_angles,
)
from protocol.motionstar.poses import POSE_FORMATS, pose_record, room_poses

angle = st.floats(-179.0, 179.0)
quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(lambda v: quat_normalise(np.array(v)))


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(angle, st.floats(-85.0, 85.0), angle)
def test_ascension_matrix_closed_form(a, e, r):
    m = ascension_matrix(np.array([a, e, r]))
    A, E, R = np.radians([a, e, r])
    assert m[0, 1] == pytest.approx(np.cos(E) * np.sin(A), abs=1e-12)
    assert m[0, 2] == pytest.approx(-np.sin(E), abs=1e-12)
    assert m[1, 2] == pytest.approx(np.sin(R) * np.cos(E), abs=1e-12)
    assert m[0, 0] == pytest.approx(np.cos(E) * np.cos(A), abs=1e-12)
    assert np.allclose(angles_from_rotation(rotation_from_angles([a, e, r])), [a, e, r])


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(quats)
def test_quaternion_matrix_round_trip(q):
    m = matrix_from_quat(q)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12) and np.linalg.det(m) > 0
    back = quat_from_matrix(m)
    assert back[0] >= 0
    assert abs(abs(float(back @ q)) - 1.0) < 1e-12  # q and -q are one rotation
    assert np.allclose(matrix_from_quat(back), m, atol=1e-12)


def test_default_axes_transmitter_forward_is_room_minus_z():
    t = TrackerToRoom(translation_m=np.zeros(3))
    assert np.allclose(t.position_to_room([10.0, 0, 0]), [0, 0, -0.254])   # X forward
    assert np.allclose(t.position_to_room([0, 10.0, 0]), [0.254, 0, 0])    # Y right
    assert np.allclose(t.position_to_room([0, 0, 10.0]), [0, -0.254, 0])   # Z down
    # A sensor at zero angles points along the transmitter's X: the room identity orientation.
    assert np.allclose(t.quat_to_room(np.array([1.0, 0, 0, 0])), [1, 0, 0, 0])
    # Azimuth +90 deg (about Z, down) turns the sensor from forward to right: in the room that
    # is a turn about -y, so the sensor's forward axis (-z) ends on +x.
    q90 = quat_from_matrix(rotation_from_angles([90.0, 0, 0]))
    forward = matrix_from_quat(t.quat_to_room(q90)) @ np.array([0, 0, -1.0])
    assert np.allclose(forward, [1, 0, 0], atol=1e-12)


def test_transform_rejects_a_reflection():
    with pytest.raises(ValueError):
        TrackerToRoom(rotation=np.diag([1.0, 1.0, -1.0]))


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(st.sampled_from(sorted(POSE_FORMATS)), quats,
       st.tuples(*[st.floats(-2.5, 2.5)] * 3))
def test_room_pose_round_trip_every_format(fmt, q, p):
    t = TrackerToRoom()
    pos = np.array(p) + t.translation_m
    rec = decode_records(pose_record(2, fmt, pos, q, t).encode())
    got_p, got_q = room_poses(rec, t)
    if fmt in (Format.POSITION, Format.POS_ANGLES, Format.POS_MATRIX, Format.POS_QUAT):
        assert np.allclose(got_p[0], pos, atol=144 * 0.0254 / 32768)
    else:
        assert np.all(np.isnan(got_p[0]))
    if fmt == Format.POSITION:
        assert np.allclose(got_q[0], [1, 0, 0, 0])
    else:
        # Quantisation of words to 1/32768 (angles: 180/32768 deg) bounds the error.
        assert abs(abs(float(got_q[0] @ q)) - 1.0) < 1e-6


def test_transform_from_config():
    t = TrackerToRoom.from_config({"translation_m": [0, 2.0, 0], "metres_per_unit": 0.01})
    assert np.allclose(t.position_to_room([100.0, 0, 0]), [0, 2.0, -1.0])
    flipped = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])  # transmitter facing backwards
    t2 = TrackerToRoom.from_config({"rotation": flipped.tolist()})
    assert np.allclose(t2.body_rotation, flipped)
    assert np.allclose(t2.quat_to_room(np.array([1.0, 0, 0, 0])), [1, 0, 0, 0])
    for bad, key in [({"rotation": [[1, 0], [0, 1]]}, "rotation"), ({"spin": 1}, "spin"),
                     ({"translation_m": [0, "x", 0]}, "translation_m"),
                     ({"metres_per_unit": -1}, "metres_per_unit")]:
        with pytest.raises(ValueError, match=key):
            TrackerToRoom.from_config(bad)
