"""4D shadows by Eq. 2: images lie on the wall, on the line from the light through the point."""

import numpy as np
import pytest

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.shadows import ShadowPlane, cast_points, shadow_mesh, shadows

from .surfaces import flat_torus

RNG = np.random.default_rng(11)


def test_point_light_shadow_lies_on_the_wall_and_on_the_light_ray():
    plane = ShadowPlane.through(point=(0, 0, 0, -2.0), normal=(0, 0, 0, 3.0))
    assert plane.normal == (0, 0, 0, 1.0) and plane.offset == -2.0
    light = np.array([0.5, 0.2, -0.3, 5.0])
    pts = RNG.uniform(-1, 1, size=(500, 4))
    img, cast = cast_points(pts, plane, light_pos=light)
    assert cast.all()
    assert np.allclose(img[:, 3], -2.0)
    # Collinear: I - X is a multiple t0 >= 1 of P - X, t0 = (c - n.X) / (n.(P - X)).
    t0 = (-2.0 - light[3]) / (pts[:, 3] - light[3])
    assert np.allclose(img, light + t0[:, None] * (pts - light), atol=1e-12)
    assert (t0 >= 1).all()


def test_directional_light_shadow_is_a_parallel_projection():
    plane = ShadowPlane((1.0, 0, 0, 1.0), 0.0)
    toward_light = np.array([1.0, 0.0, 0.0, 1.0])
    pts = RNG.uniform(0.5, 1.0, size=(100, 4))
    img, cast = cast_points(pts, plane, light_dir=toward_light)
    assert cast.all()
    assert np.allclose(img @ np.asarray(plane.normal), 0.0, atol=1e-12)
    shift = img - pts
    assert np.allclose(shift[:, [1, 2]], 0.0) and np.allclose(shift[:, 0], shift[:, 3])
    assert (shift[:, 0] < 0).all()  # cast away from the light


def test_points_beyond_the_wall_or_behind_the_light_cast_nothing():
    plane = ShadowPlane((0, 0, 0, 1.0), 0.0)
    light = (0, 0, 0, 2.0)
    pts = np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0], [0, 0, 0, 3.0], [1, 0, 0, 2.0]])
    _, cast = cast_points(pts, plane, light_pos=light)
    assert cast.tolist() == [True, False, False, False]


def test_shadow_mesh_keeps_cells_scalars_and_marks_itself():
    torus, _ = flat_torus(12)
    walls = [ShadowPlane((0, 0, 0, 1.0), -1.5), ShadowPlane((1.0, 0, 0, 0), -1.5)]
    out = shadows(torus, walls, light_pos=(2.0, 0.0, 0.0, 2.0))
    assert len(out) == 2
    for wall, sh in zip(walls, out, strict=True):
        assert isinstance(sh, Mesh4) and sh.kind == "triangles"
        assert np.allclose(sh.vertices @ np.asarray(wall.normal), wall.offset)
        assert np.all(sh.scalars["shadow"] == 1.0) and "u" in sh.scalars
        assert len(sh.cells) == len(torus.cells)
    # A wall the light sits behind receives only what lies between: here nothing.
    none = shadow_mesh(torus, ShadowPlane((0, 0, 0, 1.0), 3.0), light_pos=(0, 0, 0, 2.0))
    assert len(none.cells) == 0


def test_bad_walls_and_missing_light_are_refused():
    with pytest.raises(GeometryError, match="non-zero 4D normal"):
        ShadowPlane((0, 0, 0, 0), 1.0)
    with pytest.raises(GeometryError, match="light position or a light direction"):
        cast_points(np.zeros((1, 4)), ShadowPlane((0, 0, 0, 1), 0.0))


def test_a_finite_wall_receives_only_what_lands_on_it():
    wall = ShadowPlane((0, 0, 0, 1.0), -1.0, half_size=(0.5, 0.5, 0.5))
    pts = np.array([[0.2, 0.1, 0.0, 0.0], [0.9, 0.0, 0.0, 0.0], [0.0, 0.0, -0.45, 0.0]])
    img, cast = cast_points(pts, wall, light_dir=(0, 0, 0, 1.0))
    assert cast.tolist() == [True, False, True]
    assert np.allclose(np.abs(wall.wall_coordinates(img[cast])), np.abs(pts[cast, :3]))
    with pytest.raises(GeometryError, match="half sizes"):
        ShadowPlane((0, 0, 0, 1.0), 0.0, half_size=(1.0, 0.0, 1.0))
