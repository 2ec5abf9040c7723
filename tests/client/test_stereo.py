"""Stereo on EGL, asserting on pixels: disparity, anaglyph channels, packed modes, wall edges."""

from __future__ import annotations

import numpy as np
import pytest

from client.errors import StereoUnavailable
from client.scene import ClientScene, DrawObject
from client.stereo import STEREO_MODES, eye_passes, resolve_mode
from tests.client.conftest import FRONT, LEFT, project_to_wall, to_pixel
from tests.client.test_render import quad, render

HEAD = np.array([0.1, 1.5, 1.0])


def centroid(img: np.ndarray) -> np.ndarray:
    """(column, row) centre of brightness, in pixel coordinates; sub-pixel with multisampling."""
    weight = img.sum(axis=2).astype(float)
    assert weight.sum() > 0, "nothing was drawn"
    rows, cols = np.indices(weight.shape)
    return np.array([(weight * (cols + 0.5)).sum(), (weight * (rows + 0.5)).sum()]) / weight.sum()


@pytest.mark.parametrize("depth", [-0.5, -3.0])  # in front of the wall and behind it
def test_left_right_disparity_equals_the_geometry(gl, depth):
    sep = 0.065
    centre = np.array([-0.2, 1.6, depth])
    obj = quad("p", centre[0] - 0.05, centre[0] + 0.05, centre[1] - 0.05, centre[1] + 0.05, depth)
    size = (600, 200)
    scene = ClientScene(connected=True, head_position=HEAD)
    scene.add(obj)
    got, want = {}, {}
    for eye, dx in (("left", -sep / 2), ("right", sep / 2)):
        img = render(gl, scene, mode=eye, size=size, sep=sep, samples=4)
        got[eye] = centroid(img)
        want[eye] = np.array(to_pixel(FRONT, size, project_to_wall(FRONT, HEAD + [dx, 0, 0],
                                                                   centre)))
    disparity = got["right"][0] - got["left"][0]
    expected = want["right"][0] - want["left"][0]
    # Closed form for eyes on a line parallel to the wall: sep * (1 - D / (D - depth_offset)).
    d_eye = HEAD[2] + 1.5
    closed = sep * (1 - d_eye / (HEAD[2] - depth)) / FRONT.width * size[0]
    assert abs(expected - closed) < 1e-9
    assert abs(disparity - closed) < 0.3, (disparity, closed)
    assert abs(got["left"][1] - got["right"][1]) < 0.1  # no vertical disparity
    assert np.sign(disparity) == (-1 if depth > -1.5 else 1)  # crossed in front, uncrossed behind


def test_eyes_from_the_frame_are_used_without_a_configured_separation(gl):
    obj = quad("p", -0.25, -0.15, 1.55, 1.65, -0.5)
    scene = ClientScene(connected=True, head_position=HEAD)
    scene.add(obj)
    scene.eyes = (HEAD + [-0.1, 0, 0], HEAD + [0.1, 0, 0])  # a wide (0.2 m) tracked pair
    size = (600, 200)
    left = centroid(render(gl, scene, mode="left", size=size, samples=4))
    right = centroid(render(gl, scene, mode="right", size=size, samples=4))
    expected = 0.2 * (1 - 2.5 / 1.5) / 3.0 * size[0]
    assert abs((right - left)[0] - expected) < 0.3
    mono = centroid(render(gl, scene, mode="mono", size=size, samples=4))
    assert abs(mono[0] - (left[0] + right[0]) / 2) < 0.3  # mono uses the head centre


def stereo_scene() -> ClientScene:
    scene = ClientScene(connected=True, head_position=HEAD)
    scene.add(quad("near", -0.6, -0.2, 1.2, 1.8, -0.3, colour=(1, 1, 1, 1)))
    scene.add(quad("far", 0.2, 0.9, 0.9, 2.1, -2.5, colour=(0.8, 0.7, 0.6, 1)))
    return scene


def test_anaglyph_left_in_red_right_in_green_and_blue(gl):
    scene = stereo_scene()
    size = (240, 160)
    left = render(gl, scene, mode="left", size=size, sep=0.2)
    right = render(gl, scene, mode="right", size=size, sep=0.2)
    ana = render(gl, scene, mode="anaglyph", size=size, sep=0.2)
    assert (left != right).any()
    np.testing.assert_array_equal(ana[..., 0], left[..., 0])
    np.testing.assert_array_equal(ana[..., 1:], right[..., 1:])


@pytest.mark.parametrize("mode", ["side-by-side", "top-bottom"])
def test_packed_modes_put_each_eye_in_its_half(gl, mode):
    scene = stereo_scene()
    size = (240, 160)
    packed = render(gl, scene, mode=mode, size=size, sep=0.2)
    if mode == "side-by-side":
        half = (120, 160)
        left_half, right_half = packed[:, :120], packed[:, 120:]
    else:
        half = (240, 80)
        left_half, right_half = packed[:80], packed[80:]  # image rows: top first
    np.testing.assert_array_equal(left_half, render(gl, scene, mode="left", size=half, sep=0.2))
    np.testing.assert_array_equal(right_half, render(gl, scene, mode="right", size=half, sep=0.2))


def test_adjacent_walls_show_a_line_across_their_shared_edge_without_a_break(gl):
    eye = np.array([0.3, 1.6, 0.4])
    a, b = np.array([-0.5, 1.0, -1.0]), np.array([-2.0, 2.0, 0.5])
    line = DrawObject("line", 1, np.array([a, b], np.float32), np.zeros((0, 3)),
                      np.array([[0, 1]]), np.zeros(0))
    scene = ClientScene(connected=True, head_position=eye)
    scene.add(line)
    size = (150, 150)
    front = render(gl, scene, wall=FRONT, size=size).sum(axis=2) > 300
    left = render(gl, scene, wall=LEFT, size=size).sum(axis=2) > 300
    # Closed form: the point of the line in the plane through the eye and the shared edge
    # (x = -1.5, z = -1.5, vertical), projected onto that edge.
    edge = np.array([-1.5, 0.0, -1.5])
    normal = np.cross(edge - eye * [1, 0, 1], [0, 1, 0])
    s = normal @ (eye * [1, 0, 1] - a * [1, 0, 1]) / (normal @ ((b - a) * [1, 0, 1]))
    q = a + s * (b - a)
    horiz = np.linalg.norm((edge - eye)[[0, 2]]) / np.linalg.norm((q - eye)[[0, 2]])
    height = eye[1] + (q[1] - eye[1]) * horiz
    row = size[1] - height / 3.0 * size[1]
    # The line reaches the edge on both walls, at the same height.
    front_rows = np.nonzero(front[:, :2].any(axis=1))[0]
    left_rows = np.nonzero(left[:, -2:].any(axis=1))[0]
    assert len(front_rows) and len(left_rows), "the line must reach the shared edge on both"
    assert abs(front_rows.mean() + 0.5 - row) < 1.5
    assert abs(left_rows.mean() + 0.5 - row) < 1.5
    # And each wall's part is one unbroken run of pixels (8-connected along its length).
    for img in (front, left):
        cols = np.nonzero(img.any(axis=0))[0]
        assert np.all(np.diff(cols) == 1), "a gap in the line"


def test_eye_passes_cover_the_framebuffer():
    assert eye_passes("side-by-side", 101, 50)[1].viewport == (50, 0, 51, 50)
    assert eye_passes("top-bottom", 100, 51)[0].viewport == (0, 26, 100, 25)
    for mode in STEREO_MODES:
        assert eye_passes(mode, 64, 48)
    with pytest.raises(ValueError, match="unknown stereo mode"):
        eye_passes("holographic", 10, 10)


def test_quad_buffer_falls_back_with_a_message():
    mode, message = resolve_mode("quad-buffer", "anaglyph", quad_buffer_available=False)
    assert mode == "anaglyph" and "not offered" in message and "anaglyph" in message
    assert resolve_mode("quad-buffer", "anaglyph", True) == ("quad-buffer", "")
    with pytest.raises(StereoUnavailable, match="name another mode"):
        resolve_mode("quad-buffer", "quad-buffer", False)
