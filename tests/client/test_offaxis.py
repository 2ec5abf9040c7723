"""Off-axis projection against its closed form and against where wall corners must land."""

from __future__ import annotations

import numpy as np
import pytest

from client.errors import WallError
from client.offaxis import Wall, eye_positions, off_axis, wall_matrix
from tests.client.conftest import FLOOR, FRONT, LEFT, RIGHT


def test_front_wall_matrix_equals_closed_form():
    eye = np.array([0.4, 1.7, 0.3])
    near, far = 0.1, 50.0
    proj, view = off_axis(FRONT, eye, near, far)
    d = eye[2] + 1.5  # distance from the eye to the plane z = -1.5
    l, r = (-1.5 - eye[0]) * near / d, (1.5 - eye[0]) * near / d
    b, t = (0.0 - eye[1]) * near / d, (3.0 - eye[1]) * near / d
    expected = np.array([
        [2 * near / (r - l), 0, (r + l) / (r - l), 0],
        [0, 2 * near / (t - b), (t + b) / (t - b), 0],
        [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0, 0, -1, 0],
    ])
    np.testing.assert_allclose(proj, expected, atol=1e-12)
    # The front wall's basis is the room's: the view is a pure translation by -eye.
    expected_view = np.eye(4)
    expected_view[:3, 3] = -eye
    np.testing.assert_allclose(view, expected_view, atol=1e-12)


@pytest.mark.parametrize("wall", [FRONT, LEFT, RIGHT, FLOOR], ids=lambda w: w.name)
@pytest.mark.parametrize("eye", [(0, 1.6, 0), (0.7, 1.2, 0.9), (-1.1, 2.2, -0.8)])
def test_wall_corners_land_on_viewport_corners(wall, eye):
    m = wall_matrix(wall, np.array(eye, float))
    corners = [wall.corners()[0], wall.corners()[1], wall.corners()[2], wall.upper_right]
    expected = [(-1, -1), (1, -1), (-1, 1), (1, 1)]
    for c, e in zip(corners, expected, strict=True):
        clip = m @ np.append(c, 1.0)
        np.testing.assert_allclose(clip[:2] / clip[3], e, atol=1e-9)
        assert -1 < clip[2] / clip[3] < 1  # between the near and far planes


def test_point_beyond_wall_projects_along_the_eye_ray():
    eye = np.array([0.3, 1.5, 0.5])
    point = np.array([0.9, 0.7, -3.0])  # behind the front wall (negative parallax)
    m = wall_matrix(FRONT, eye)
    clip = m @ np.append(point, 1.0)
    ndc = clip[:2] / clip[3]
    t = (-1.5 - eye[2]) / (point[2] - eye[2])
    hit = eye + t * (point - eye)
    np.testing.assert_allclose(ndc, [hit[0] / 1.5, (hit[1] - 1.5) / 1.5], atol=1e-9)


def test_eye_behind_wall_is_an_error():
    with pytest.raises(WallError, match="not in front"):
        off_axis(FRONT, np.array([0.0, 1.5, -2.0]))


def test_degenerate_walls_are_rejected():
    with pytest.raises(WallError, match="zero length"):
        Wall("w", (0, 0, 0), (0, 0, 0), (0, 1, 0))
    with pytest.raises(WallError, match="perpendicular"):
        Wall("w", (0, 0, 0), (1, 0, 0), (1, 1, 0))


def test_eye_positions_follow_the_head_orientation():
    head = np.array([0.0, 1.6, 0.0])
    left, right = eye_positions(head, np.array([1.0, 0, 0, 0]), 0.064)
    np.testing.assert_allclose(left, [-0.032, 1.6, 0.0])
    np.testing.assert_allclose(right, [0.032, 1.6, 0.0])
    # Turned 90 degrees to the left about +y, the head's right points to -z.
    q = np.array([np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])
    left, right = eye_positions(head, q, 0.064)
    np.testing.assert_allclose(right - head, [0, 0, -0.032], atol=1e-12)


def test_an_eye_behind_the_wall_is_pushed_just_in_front_of_it():
    from client.offaxis import eye_in_front

    eye, behind = eye_in_front(FRONT, np.array([0.3, 1.5, -2.0]), 0.05)
    assert behind and np.allclose(eye, [0.3, 1.5, -1.45])  # the front wall is at z = -1.5
    same, behind = eye_in_front(FRONT, np.array([0.3, 1.5, 0.2]), 0.05)
    assert not behind and np.array_equal(same, [0.3, 1.5, 0.2])


def test_an_eye_just_in_front_of_the_wall_is_not_called_behind_it():
    from client.offaxis import eye_in_front

    # 2 mm in front: nudged off the plane for the frustum, but it is not behind the wall
    eye, behind = eye_in_front(FRONT, np.array([0.3, 1.5, -1.498]), 0.01)
    assert not behind and np.allclose(eye, [0.3, 1.5, -1.49])
    eye, behind = eye_in_front(FRONT, np.array([0.3, 1.5, -1.5]), 0.01)
    assert not behind  # on the plane: the visitor's nose on the screen
