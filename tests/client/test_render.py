"""Rendering on EGL, asserting on pixels: coverage, colour, lighting, modes, transparency, text."""

from __future__ import annotations

import numpy as np
import pytest

from client.colormap import hue_map
from client.headless import Offscreen
from client.renderer import Renderer, RenderOptions
from client.scene import ClientScene, Colouring, DrawObject
from client.stereo import compose_frame
from tests.client.conftest import FRONT, project_to_wall, to_pixel

BG = (0.0, 0.0, 0.0)
EYE = np.array([0.2, 1.4, 1.0])


def quad(oid, x0, x1, y0, y1, z, colour=(1, 1, 1, 1), **kw) -> DrawObject:
    """An axis-aligned rectangle facing +z at depth z (room frame)."""
    pos = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], np.float32)
    colors = kw.pop("colors", np.tile(np.asarray(colour, np.float32), (4, 1)))
    return DrawObject(oid, 1, pos, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((0, 2)),
                      np.zeros(0), colors=colors, **kw)


def scene_of(*objects, eye=EYE, connected=True, tracking="ok") -> ClientScene:
    s = ClientScene(connected=connected, tracking=tracking, head_position=np.asarray(eye, float))
    for o in objects:
        s.add(o)
    return s


def render(gl, scene, wall=FRONT, mode="mono", size=(240, 240), sep=None, samples=0, **opts):
    options = RenderOptions(background=BG, legend=opts.pop("legend", False), **opts)
    r = Renderer(gl, options)
    off = Offscreen(gl, size, samples=samples)
    try:
        r.sync(scene)
        compose_frame(r, scene, wall, mode, off.fbo, size, sep)
        return off.read().astype(int)
    finally:
        off.release()
        r.release()


def rect_pixels(wall, eye, corners, size):
    """Pixel bounding box (c0, c1, r0, r1) of room points projected onto the wall from eye."""
    px = np.array([to_pixel(wall, size, project_to_wall(wall, eye, c)) for c in corners])
    return px[:, 0].min(), px[:, 0].max(), px[:, 1].min(), px[:, 1].max()


def test_known_mesh_covers_expected_region_and_not_the_rest(gl):
    obj = quad("q", -0.5, 0.3, 0.8, 1.9, -0.6)
    size = (240, 240)
    img = render(gl, scene_of(obj), size=size)
    c0, c1, r0, r1 = rect_pixels(FRONT, EYE, obj.positions, size)
    lit = img.sum(axis=2) > 600
    inside = lit[int(np.ceil(r0)) + 1:int(r1) - 1, int(np.ceil(c0)) + 1:int(c1) - 1]
    assert inside.all(), "the quad must fill its projected rectangle"
    outside = lit.copy()
    outside[int(r0) - 1:int(np.ceil(r1)) + 1, int(c0) - 1:int(np.ceil(c1)) + 1] = False
    assert not outside.any(), "nothing may be drawn outside the projected rectangle"
    assert abs(lit.sum() - (c1 - c0) * (r1 - r0)) < 2 * ((c1 - c0) + (r1 - r0))


def test_gouraud_colours_and_server_intensity(gl):
    colors = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1], [1, 1, 1, 1]], np.float32)
    lit = quad("q", -1, 1, 0.5, 2.5, -1.5, colors=colors, intensity=np.full(4, 0.5, np.float32))
    img = render(gl, scene_of(lit, eye=(0, 1.5, 1.0)), size=(120, 120))
    # Centre of the quad (the shared diagonal's midpoint): the mean of vertices 0 and 2.
    centre = img[59:61, 59:61].reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(centre, 255 * 0.5 * np.array([0.5, 0, 0.5]), atol=6)
    # Near the lower-left corner (vertex 0): red, at half intensity.
    np.testing.assert_allclose(img[98, 22], 255 * 0.5 * np.array([1, 0, 0]), atol=12)
    flat = quad("q", -1, 1, 0.5, 2.5, -1.5, colour=(0.2, 0.6, 1.0, 1),
                intensity=np.full(4, 0.25, np.float32), colouring=Colouring("flat"))
    img = render(gl, scene_of(flat, eye=(0, 1.5, 1.0)), size=(120, 120))
    np.testing.assert_allclose(img[60, 60], 255 * np.array([0.2, 0.6, 1.0]), atol=2)


@pytest.mark.parametrize("t", [0.0, 0.3, 0.55, 1.0])
def test_hue_colour_map_of_a_scalar(gl, t):
    obj = quad("q", -1, 1, 0.5, 2.5, -1.5, scalars={"w": np.full(4, -2 + 4 * t, np.float32)},
               colouring=Colouring("scalar", "w", -2.0, 2.0))
    img = render(gl, scene_of(obj, eye=(0, 1.5, 1.0)), size=(64, 64))
    np.testing.assert_allclose(img[32, 32], 255 * hue_map(t), atol=2)


def test_hue_map_runs_from_blue_to_red():
    np.testing.assert_allclose(hue_map(0.0), [0, 0, 1])
    np.testing.assert_allclose(hue_map(0.5), [0, 1, 0])
    np.testing.assert_allclose(hue_map(1.0), [1, 0, 0])


def test_wireframe_draws_edges_only_and_points_draws_vertices(gl):
    eye = (0, 1.5, 1.0)
    obj = quad("q", -1, 1, 0.5, 2.5, -1.5, draw_mode="wireframe")
    img = render(gl, scene_of(obj, eye=eye), size=(120, 120))
    lit = img.sum(axis=2) > 300
    assert not lit[30:45, 30:45].any(), "the inside of a wireframe quad stays background"
    # Left and bottom edges (a line on a pixel boundary may land on either side of it).
    assert lit[20:100, 19:22].any(axis=1).sum() > 70
    assert lit[99:102, 20:100].any(axis=0).sum() > 70
    cols = np.arange(25, 95)
    # The diagonal edge from vertex 0 to vertex 2.
    assert (lit[118 - cols, cols] | lit[119 - cols, cols] | lit[120 - cols, cols]).sum() > 60
    obj.draw_mode = "points"
    img = render(gl, scene_of(obj, eye=eye), size=(120, 120), point_size=5.0)
    lit = img.sum(axis=2) > 300
    for col, row in [(20, 100), (100, 100), (100, 20), (20, 20)]:
        assert lit[row - 1:row + 2, col - 1:col + 2].all()
    assert lit.sum() < 4 * 7 * 7


def test_transparent_drawn_after_opaque_and_sorted(gl):
    eye = (0, 1.5, 1.0)
    red = quad("a_red", -1, 1, 0.5, 2.5, -1.5, colour=(1, 0, 0, 1))
    # Two half-transparent layers in front, given near-first so the renderer must sort them.
    near = quad("b_near", -1, 1, 0.5, 2.5, -0.5, colour=(0, 0, 1, 0.5))
    far = quad("c_far", -1, 1, 0.5, 2.5, -1.0, colour=(0, 1, 0, 0.5))
    img = render(gl, scene_of(near, red, far, eye=eye), size=(64, 64))
    # Back to front: red, then green over it, then blue over that.
    after_green = 0.5 * np.array([1, 0, 0]) + 0.5 * np.array([0, 1, 0])
    expected = 0.5 * after_green + 0.5 * np.array([0, 0, 1])
    np.testing.assert_allclose(img[32, 32], 255 * expected, atol=3)


def test_depth_test_hides_the_farther_opaque_object(gl):
    eye = (0, 1.5, 1.0)
    near = quad("a", -0.3, 0.3, 1.2, 1.8, -0.5, colour=(0, 1, 0, 1))
    far = quad("b", -1, 1, 0.5, 2.5, -1.5, colour=(1, 0, 0, 1))
    img = render(gl, scene_of(near, far, eye=eye), size=(64, 64))
    assert tuple(img[32, 32]) == (0, 255, 0)
    assert tuple(img[14, 14]) == (255, 0, 0)


def test_transform_places_the_object_without_uploading(gl):
    obj = quad("q", -0.25, 0.25, -0.25, 0.25, 0.0)
    scene = scene_of(obj, eye=(0, 1.5, 1.0))
    r = Renderer(gl, RenderOptions(background=BG, legend=False))
    try:
        assert r.sync(scene) > 0
        assert r.sync(scene) == 0, "nothing changed: nothing may be uploaded"
        m = np.eye(4)
        m[:3, 3] = (0.5, 2.0, -1.5)  # move the quad to the upper right of the front wall
        obj.set_transform(m)
        assert r.sync(scene) == 0, "a transform is a uniform, not a buffer upload"
        off = Offscreen(gl, (120, 120), samples=0)
        compose_frame(r, scene, FRONT, "mono", off.fbo, off.size, None)
        img = off.read().astype(int)
        off.release()
        c0, c1, r0, r1 = rect_pixels(FRONT, (0, 1.5, 1.0),
                                     obj.positions + np.array([0.5, 2.0, -1.5]), (120, 120))
        lit = np.argwhere(img.sum(axis=2) > 600)
        assert abs(lit[:, 1].mean() - (c0 + c1) / 2) < 1
        assert abs(lit[:, 0].mean() - (r0 + r1) / 2) < 1
        obj.set_positions(obj.positions * 2)
        assert r.sync(scene) == obj.positions.nbytes
    finally:
        r.release()


def test_status_text_and_legend(gl):
    obj = quad("q", -1, 1, 0.5, 2.5, -3.0, colour=(0, 0, 0, 1),
               scalars={"w": np.array([0, 1, 1, 0], np.float32)},
               colouring=Colouring("scalar", "w", 0, 1, legend=True))
    obj.visible = False

    def white_in_centre(img):
        return int((img[100:140, 60:180].min(axis=2) > 200).sum())

    ok = render(gl, scene_of(obj), legend=True)
    waiting = render(gl, scene_of(obj, connected=False), legend=True)
    lost = render(gl, scene_of(obj, tracking="lost"), legend=True)
    assert white_in_centre(ok) == 0
    assert white_in_centre(waiting) > 20 and white_in_centre(lost) > 20
    assert (waiting != lost).any(), "the two messages differ"
    # The legend (top right) shows the hue bar: a saturated red and a saturated blue pixel.
    corner = ok[:, 150:].reshape(-1, 3)
    assert ((corner[:, 0] > 200) & (corner[:, 1] < 60) & (corner[:, 2] < 60)).any()
    assert ((corner[:, 2] > 200) & (corner[:, 0] < 60) & (corner[:, 1] < 60)).any()


def test_floor_grid_lines_lie_on_the_floor(gl):
    eye = np.array([0.0, 1.5, 1.0])
    size = (200, 200)
    img = render(gl, scene_of(eye=eye), size=size, floor_grid=True, grid_step=0.5,
                 grid_colour=(1.0, 1.0, 1.0, 1.0))
    lit = img.sum(axis=2) > 300
    # The grid's far edge z = -3 (behind the wall) is seen 0.5625 m up the wall: row 162.5.
    far_row = size[1] - project_to_wall(FRONT, eye, (0, 0, -3))[1] / 3 * size[1]
    assert abs(far_row - 162.5) < 1e-9
    assert not lit[: int(far_row) - 1].any()
    assert lit[int(far_row) - 1:int(far_row) + 3].any(axis=0).sum() > 100  # the far edge line
    # The x = 0 grid line (a floor line going away from the eye) projects to column 100.
    assert lit[int(far_row) + 2:199, 99:102].any(axis=1).all()


def test_transparent_triangles_of_one_object_are_sorted(gl):
    eye = (0, 1.5, 1.0)
    near = quad("x", -1, 1, 0.5, 2.5, -0.5, colour=(0, 0, 1, 0.5))
    far = quad("x", -1, 1, 0.5, 2.5, -1.0, colour=(0, 1, 0, 0.5))
    # One object whose index buffer lists the near layer first.
    both = DrawObject("both", 1, np.concatenate([near.positions, far.positions]),
                      np.concatenate([near.triangles, far.triangles + 4]), np.zeros((0, 2)),
                      np.zeros(0), colors=np.concatenate([near.colors, far.colors]))
    img = render(gl, scene_of(both, eye=eye), size=(64, 64))
    expected = 0.5 * (0.5 * np.array([0, 1, 0])) + 0.5 * np.array([0, 0, 1])
    np.testing.assert_allclose(img[32, 32], 255 * expected, atol=3)



def test_the_blending_order_is_far_to_near_by_each_centroid_in_the_room():
    """Small triangles of mixed sizes, placed by a turned, scaled and shifted model: the
    order is that of their centroids' distances from the eye in the room (a key that summed
    each corner's distance would put the big triangles farther than they are)."""
    rng = np.random.default_rng(3)
    centres = rng.uniform(-1, 1, (400, 3))
    sizes = np.where(rng.random(400) < 0.5, 0.01, 0.3)[:, None, None]
    corners = centres[:, None, :] + sizes * rng.standard_normal((400, 3, 3))
    obj = DrawObject("t", 1, corners.reshape(-1, 3), np.arange(1200).reshape(-1, 3),
                     np.zeros((0, 2)), np.zeros(0))
    turn, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    model = np.eye(4)
    model[:3, :3] = 0.4 * turn
    model[:3, 3] = (0.1, 1.5, -1.0)
    eye = np.array([0.2, 1.4, 0.3])
    order = Renderer._sorted_triangles(obj, model, eye)[:, 0] // 3
    room = corners.mean(axis=1) @ model[:3, :3].T + model[:3, 3]
    distance = np.linalg.norm(room - eye, axis=1)
    assert sorted(order) == list(range(400))
    assert np.all(np.diff(distance[order]) <= 1e-6)  # far to near

def test_help_overlay_and_an_eye_behind_the_wall(gl):
    from client.controls import HELP_LINES

    scene = scene_of(quad("q", -1, 1, 0.5, 2.5, -1.5, colour=(0, 0, 0, 1)))
    r = Renderer(gl, RenderOptions(background=BG, legend=False))
    off = Offscreen(gl, (400, 240), samples=0)
    try:
        r.sync(scene)
        compose_frame(r, scene, FRONT, "mono", off.fbo, off.size, None, HELP_LINES)
        img = off.read().astype(int)
        assert (img[10:60, 10:300].min(axis=2) > 200).sum() > 100, "help text at the top left"
        scene.head_position = np.array([0.0, 1.5, -2.0])  # walked behind the front wall
        compose_frame(r, scene, FRONT, "anaglyph", off.fbo, off.size, None)
        img = off.read().astype(int)
        # Drawn from just in front of the wall: the black quad fills the picture, and a note
        # at the bottom left says why.
        assert (img[60:180, 100:300].max(axis=2) < 30).all(), "the object is still drawn"
        assert (img[200:240, 0:200].min(axis=2) > 200).sum() > 50, "the note is shown"
        scene.head_position = np.array([0.0, 1.5, 1.0])
        scene.head_quaternion = np.zeros(4)  # a zero quaternion from a broken tracker
        compose_frame(r, scene, FRONT, "left", off.fbo, off.size, 0.064)
        img = off.read().astype(int)
        assert (img[100:140].min(axis=2) > 200).sum() > 50
    finally:
        off.release()
        r.release()


def test_an_empty_mesh_draws_nothing_and_its_neighbours_still_draw(gl):
    empty = DrawObject("slice", 1, np.zeros((0, 3), np.float32), np.zeros((0, 3), int),
                       np.zeros((0, 2)), np.zeros(0))
    img = render(gl, scene_of(empty, quad("q", -0.5, 0.3, 0.8, 1.9, -0.6)))
    assert (img.sum(axis=2) > 600).any(), "the quad beside the empty section must be drawn"
    assert not render(gl, scene_of(empty)).any(), "an empty section leaves the background"


# -- colour cues: fixed ranges, named maps, the two-sided 3D light ----------------------------

def updated_square(**update) -> ClientScene:
    """The display test server's square, fed through SceneUpdater as a slice of constant depth
    0.5, with one frame whose square update has these ObjectUpdate fields."""
    import dataclasses

    from client.messages import SceneUpdater
    from tests.client.displayserver import square_frame, square_mesh

    scene = ClientScene(connected=True)
    up = SceneUpdater(scene, legend=True)
    up.mesh(dataclasses.replace(square_mesh(), scalars={"slice_depth": np.full(4, 0.5)}))
    f = square_frame(1)
    up.frame(dataclasses.replace(f, objects=[dataclasses.replace(f.objects[0], **update)]))
    assert up.bad_updates == 0 and up.stale_updates == 0
    return scene


@pytest.mark.parametrize("cmap", ["hue", "blue-yellow"])
def test_a_fixed_range_hues_a_constant_scalar_by_its_place_in_the_range(gl, cmap):
    # A slice at depth 0.5 of a sweep over [0, 2]: a quarter of the way along the map, where
    # its own (empty) range would have put it mid-map.
    scene = updated_square(coloring="scalar", color_range=np.array([0.0, 2.0]), color_map=cmap)
    img = render(gl, scene, size=(64, 64))
    np.testing.assert_allclose(img[32, 32], 255 * hue_map(0.25, cmap), atol=2)
    own = render(gl, updated_square(coloring="scalar", color_map=cmap), size=(64, 64))
    np.testing.assert_allclose(own[32, 32], 255 * hue_map(0.5, cmap), atol=2)
    assert np.abs(img[32, 32] - own[32, 32]).max() > 100


def gradient_row(gl, cmap: str) -> tuple[np.ndarray, np.ndarray]:
    """A quad on the front wall hued by a scalar 0 (left) to 1 (right); its middle row of
    pixels inside the quad and the map's t at each pixel centre."""
    obj = quad("g", -1, 1, 0.5, 2.5, -1.5, scalars={"x": np.array([0, 1, 1, 0], np.float32)},
               colouring=Colouring("scalar", "x", 0.0, 1.0, color_map=cmap))
    size = (120, 120)
    img = render(gl, scene_of(obj, eye=(0, 1.5, 1.0)), size=size)
    c0, c1, _, _ = rect_pixels(FRONT, (0, 1.5, 1.0), obj.positions, size)
    cols = np.arange(int(np.ceil(c0)) + 1, int(c1) - 1)
    return img[60, cols], (cols + 0.5 - c0) / (c1 - c0)


def test_blue_yellow_runs_from_blue_to_yellow_and_never_shows_red(gl):
    row, t = gradient_row(gl, "blue-yellow")
    np.testing.assert_allclose(row, 255 * hue_map(t, "blue-yellow"), atol=4)
    assert t[0] < 0.03 and t[-1] > 0.97
    np.testing.assert_allclose(row[0], [0, 0, 255], atol=20)
    np.testing.assert_allclose(row[-1], [255, 255, 0], atol=20)
    assert (row[:, 1] >= row[:, 0] - 2).all(), "red never outweighs green: no orange, no red"
    hue_row, _ = gradient_row(gl, "hue")
    np.testing.assert_allclose(hue_row[-1], [255, 0, 0], atol=20)  # the hue wheel does reach red


def test_hue_maps_in_numpy():
    np.testing.assert_allclose(hue_map(0.0, "blue-yellow"), [0, 0, 1])
    np.testing.assert_allclose(hue_map(0.5, "blue-yellow"), [0, 1, 0.5])
    np.testing.assert_allclose(hue_map(1.0, "blue-yellow"), [1, 1, 0])
    t = np.linspace(0, 1, 101)
    rgb = hue_map(t, "blue-yellow")
    assert (rgb[:, 1] >= rgb[:, 0]).all() and np.all(np.diff(rgb[:, 2]) <= 0)
    np.testing.assert_allclose(hue_map(t, "no-such-map"), hue_map(t))


def test_the_legend_differs_per_map(gl):
    from client.colormap import legend_bar
    from client.text import legend_image

    hue, by = legend_image("slice_depth", 0, 2, "hue"), legend_image("slice_depth", 0, 2,
                                                                     "blue-yellow")
    assert hue.shape == by.shape and (hue != by).any()
    np.testing.assert_array_equal(legend_bar(10, 2, "blue-yellow")[0, 0], [255, 255, 0, 255])
    np.testing.assert_array_equal(legend_bar(10, 2, "hue")[0, 0], [255, 0, 0, 255])
    img = render(gl, updated_square(coloring="scalar", color_range=np.array([0.0, 2.0]),
                                    color_map="blue-yellow"), legend=True)
    corner = img[:, 110:].reshape(-1, 3)  # the top-right legend, as wide as its long name
    assert ((corner[:, 0] > 200) & (corner[:, 1] > 200) & (corner[:, 2] < 60)).any(), "yellow"
    assert ((corner[:, 2] > 200) & (corner[:, 0] < 60) & (corner[:, 1] < 60)).any(), "blue"
    assert not ((corner[:, 0] > 200) & (corner[:, 1] < 60) & (corner[:, 2] < 60)).any(), "red"


LIT_EYE = np.array([0.0, 1.5, 1.0])


def facing(oid: str, centre, normal, half: float = 0.25, **kw) -> DrawObject:
    """A square of side 2 * half about `centre` whose winding's normal is `normal`."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross([0.0, 1.0, 0.0], n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    c = np.asarray(centre, float)
    pos = np.array([c - half * (u + v), c + half * (u - v), c + half * (u + v),
                    c - half * (u - v)], np.float32)
    return DrawObject(oid, 1, pos, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((0, 2)),
                      np.zeros(0), colouring=Colouring("lit3d"), **kw)


def centre_pixel(img: np.ndarray, point, size) -> np.ndarray:
    col, row = to_pixel(FRONT, size, project_to_wall(FRONT, LIT_EYE, point))
    return img[int(row), int(col)]


def test_lit3d_is_two_sided(gl):
    from client.renderer import LIT3D_GREY

    size = (128, 128)
    centre = np.array([0.0, 1.5, -1.0])
    front = facing("q", centre, LIT_EYE - centre)
    img_front = render(gl, scene_of(front, eye=LIT_EYE), size=size)
    # The same square turned about its vertical axis by half a turn: the viewer sees its back.
    back = facing("q", (0, 0, 0), LIT_EYE - centre)
    m = np.diag([-1.0, 1.0, -1.0, 1.0])
    m[:3, 3] = centre
    back.set_transform(m)
    img_back = render(gl, scene_of(back, eye=LIT_EYE), size=size)
    lit = img_front.sum(axis=2) > 0
    assert lit.sum() > 200
    np.testing.assert_array_equal(lit, img_back.sum(axis=2) > 0)
    assert np.abs(img_front - img_back).max() <= 1, "as bright from behind as from the front"
    # Grey (no vertex colours), nearly facing the light: close to the full grey.
    px = centre_pixel(img_back, centre, size)
    assert (px > 0.9 * 255 * LIT3D_GREY[0]).all() and np.ptp(px) <= 1


def test_lit3d_darkens_a_face_turned_away_from_the_light(gl):
    from client.renderer import LIT3D_AMBIENT, headlight

    size = (128, 128)
    centre = np.array([0.0, 1.5, -1.0])
    light = headlight(LIT_EYE, np.array([1.0, 0, 0, 0]))
    to_light = (light - centre) / np.linalg.norm(light - centre)
    a = np.radians(60)  # turn the face about the vertical, away from the light on the left
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    away = rot @ to_light
    assert away @ (LIT_EYE - centre) > 0.3, "still seen from the eye"
    red = dict(colors=np.tile(np.float32([1, 0, 0, 1]), (4, 1)))
    toward = render(gl, scene_of(facing("q", centre, to_light, **red), eye=LIT_EYE), size=size)
    turned = render(gl, scene_of(facing("q", centre, away, **red), eye=LIT_EYE), size=size)
    p_toward, p_turned = centre_pixel(toward, centre, size), centre_pixel(turned, centre, size)

    def expected(normal: np.ndarray) -> float:
        return 255 * (LIT3D_AMBIENT + (1 - LIT3D_AMBIENT) * abs(normal @ to_light))

    np.testing.assert_allclose(p_toward, [expected(to_light), 0, 0], atol=3)
    np.testing.assert_allclose(p_turned, [expected(away), 0, 0], atol=4)
    assert p_toward[0] - p_turned[0] > 60
    # Wound to face away from the light (and the eye): a two-sided face is lit all the same.
    behind = render(gl, scene_of(facing("q", centre, -to_light, **red), eye=LIT_EYE), size=size)
    np.testing.assert_allclose(centre_pixel(behind, centre, size), p_toward, atol=1)
    # Edge-on to the light, the ambient term still shows the face.
    view = (LIT_EYE - centre) / np.linalg.norm(LIT_EYE - centre)
    edge = view - (view @ to_light) * to_light  # as much toward the eye as edge-on allows
    grazing = render(gl, scene_of(facing("q", centre, edge, half=0.4, **red), eye=LIT_EYE),
                     size=size)
    np.testing.assert_allclose(centre_pixel(grazing, centre, size), [255 * LIT3D_AMBIENT, 0, 0],
                               atol=6)


def test_lit3d_lines_and_points_keep_their_vertex_colour(gl):
    obj = quad("q", -1, 1, 0.5, 2.5, -1.5, colour=(0, 1, 0, 1), colouring=Colouring("lit3d"),
               draw_mode="wireframe")
    img = render(gl, scene_of(obj, eye=(0, 1.5, 1.0)), size=(120, 120))
    lit = img[img.sum(axis=2) > 0]
    assert len(lit) > 200
    np.testing.assert_allclose(lit.mean(axis=0), [0, 255, 0], atol=3)
    obj.draw_mode = "points"
    img = render(gl, scene_of(obj, eye=(0, 1.5, 1.0)), size=(120, 120), point_size=5.0)
    lit = img[img.sum(axis=2) > 0]
    assert len(lit) >= 4 * 16
    np.testing.assert_allclose(lit.mean(axis=0), [0, 255, 0], atol=3)


def test_a_clip_scalar_cuts_where_it_is_negative_inside_a_triangle(gl):
    # The cut runs through the middle of the quad, not along its edges: per fragment.
    clip = np.array([-1.0, 1.0, 1.0, -1.0], np.float32)  # left edge -1, right edge +1
    obj = quad("q", -1, 1, 0.5, 2.5, -1.5, scalars={"4D facing": clip})
    size = (120, 120)
    eye = (0, 1.5, 1.0)
    whole = render(gl, scene_of(obj, eye=eye), size=size)
    obj.clip = "4D facing"
    cut = render(gl, scene_of(obj, eye=eye), size=size)
    c0, c1, r0, r1 = rect_pixels(FRONT, eye, obj.positions, size)
    row, mid = int((r0 + r1) / 2), (c0 + c1) / 2
    left, right = int(c0) + 3, int(c1) - 3
    assert whole[row, left].min() > 200 and whole[row, right].min() > 200
    assert cut[row, left].max() == 0 and cut[row, right].min() > 200
    lit = np.nonzero(cut[row].max(axis=1) > 0)[0]
    assert abs(lit.min() - mid) <= 2  # the cut is where the scalar crosses 0
    obj.clip = "no such scalar"  # a name the object does not carry draws everything
    np.testing.assert_array_equal(render(gl, scene_of(obj, eye=eye), size=size), whole)
