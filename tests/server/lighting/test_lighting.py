"""Eq. 3 + Eq. 6 per vertex in 4D, the two-sided option, the 3D comparison mode, parameters."""

import numpy as np
import pytest

from server.fourd.lighting import (
    INTENSITY,
    LightingError,
    LightingParams,
    ShadingPoints,
    light_3d,
    light_4d,
    light_mesh3,
    light_mesh4,
    shade,
    shade_points,
)
from server.fourd.mesh import Mesh3, Mesh4
from server.fourd.normals import diffuse_eq5
from server.fourd.shapes.hypersphere import sphere3_mesh
from server.fourd.view import View4

RNG = np.random.default_rng(3)


def unit_3sphere_mesh(res: int = 4) -> Mesh4:
    verts, tets = sphere3_mesh(res)
    # Exact normals from the implicit form |x|^2 = 1, computed here by hand: x itself.
    return Mesh4(verts, tets, normals=verts.copy(), name="3-sphere")


def quaternion_tangents(x: np.ndarray):
    """Three orthonormal tangents of S^3 at x (quaternion products), ordered so cross4 = +x."""
    a, b, c, d = x.T
    p = np.stack([-b, a, d, -c], 1)
    q = np.stack([-c, -d, a, b], 1)
    r = np.stack([-d, c, -b, a], 1)
    return q, p, r


def test_3sphere_directional_diffuse_is_max_n_dot_l_and_matches_eq5():
    mesh = unit_3sphere_mesh()
    light = np.array([1.0, -2.0, 0.5, 3.0])
    params = LightingParams(light_dir=tuple(light), specular=0.0)
    intensity = light_4d(mesh, np.array([0, 0, 0, 10.0]), params)
    lhat = light / np.linalg.norm(light)
    expected = np.maximum(0.0, mesh.vertices @ lhat)
    assert np.max(np.abs(intensity - expected)) < 1e-12
    assert (expected == 0).sum() > 10 and (expected > 0.5).sum() > 10
    # Eq. 5: the determinant of (L, P, Q, R) with tangents ordered so their cross product is
    # the outward normal gives the same intensities.
    p, q, r = quaternion_tangents(mesh.vertices)
    assert np.allclose(np.einsum("ij,ij->i", p, mesh.vertices), 0, atol=1e-15)
    lights = np.broadcast_to(light, p.shape)
    assert np.max(np.abs(diffuse_eq5(lights, p, q, r) - expected)) < 1e-12
    # Swapping two tangents turns the determinant's normal inward: the other hemisphere lights.
    inward = np.maximum(0.0, -mesh.vertices @ lhat)
    assert np.max(np.abs(diffuse_eq5(lights, q, p, r) - inward)) < 1e-12


def test_point_light_uses_the_direction_to_the_light():
    mesh = unit_3sphere_mesh(2)
    pos = np.array([0.3, 2.0, -1.0, 1.5])
    params = LightingParams(light_pos=tuple(pos), specular=0.0)
    got = light_4d(mesh, np.array([0, 0, 0, 5.0]), params)
    to_light = pos - mesh.vertices
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    assert np.allclose(got, np.maximum(0, np.einsum("ij,ij->i", mesh.vertices, to_light)),
                       atol=1e-12)


def test_specular_peak_where_the_half_vector_equals_the_normal():
    lhat = np.array([1.0, 1.0, 0.0, 1.0]) / np.sqrt(3.0)
    params = LightingParams(light_dir=tuple(lhat), diffuse=0.0, specular=1.0, shininess=50.0)
    # Many normals at one point; a camera in the mirror direction of L about n0: B = n0.
    n0 = np.array([0.0, 1.0, 0.0, 1.0]) / np.sqrt(2.0)
    mirror = 2 * (n0 @ lhat) * n0 - lhat
    eye = 3.0 * mirror
    normals = RNG.normal(size=(20000, 4))
    normals = np.concatenate([normals / np.linalg.norm(normals, axis=1)[:, None], n0[None]])
    points = np.zeros_like(normals)
    spec = shade(points, normals, eye, params)
    assert spec[-1] == pytest.approx(1.0, abs=1e-12)
    assert spec[:-1].max() < 1.0
    best = normals[np.argmax(spec[:-1])]
    assert best @ n0 > 0.97  # the sampled maximum sits next to the exact peak
    # On a 3-sphere mesh the brightest highlight is at the vertex whose normal is nearest B.
    mesh = unit_3sphere_mesh(6)
    eye4 = np.array([0.0, 0.0, 0.0, 50.0])
    terms = shade(mesh.vertices, mesh.normals, eye4, params, return_terms=True)
    b = lhat + (eye4 - mesh.vertices) / np.linalg.norm(eye4 - mesh.vertices, axis=1)[:, None]
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    cosine = np.einsum("ij,ij->i", b, mesh.vertices)
    assert np.argmax(terms[1]) == np.argmax(cosine)


def test_default_intensity_is_exactly_eq3_plus_eq6():
    mesh = unit_3sphere_mesh(3)
    view = View4(eye_distance=4.0)
    params = LightingParams()  # export defaults: I0 = I1 = 1, no ambient
    lit = light_mesh4(mesh, view, params)
    d, s = shade(mesh.vertices, mesh.normals, view.eye_4d, params, return_terms=True)
    assert np.array_equal(lit.scalars[INTENSITY], d + s)
    assert lit.normals is not None and np.allclose(lit.vertices, mesh.vertices)
    assert light_mesh4(mesh, view, LightingParams(mode="none")) is mesh


def test_intensity_from_averaged_normals_when_the_mesh_has_none():
    verts, tets = sphere3_mesh(8)
    lit = light_mesh4(Mesh4(verts, tets), View4(), LightingParams(specular=0.0))
    expected = np.maximum(0.0, verts @ (np.ones(4) / 2))
    assert np.abs(lit.scalars[INTENSITY] - expected).max() < 0.06  # mesh normals within 4 deg


def test_two_sided_flips_normals_facing_away_from_the_camera():
    points = np.zeros((2, 4))
    normals = np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0]])
    eye = np.array([0, 0, 0, 5.0])
    one = LightingParams(light_dir=(0, 0, 0, 1), specular=0.0)
    two = LightingParams(light_dir=(0, 0, 0, 1), specular=0.0, two_sided=True)
    assert np.allclose(shade(points, normals, eye, one), [1.0, 0.0])
    assert np.allclose(shade(points, normals, eye, two), [1.0, 1.0])


def test_3d_comparison_lights_the_projected_mesh_with_its_3d_normals():
    # A unit octahedron in 3D, lit from +z: each vertex's normal is its own direction.
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
                  [0, 3, 5]])
    mesh3 = Mesh3(v, f)
    p3 = LightingParams(mode="3d", light_dir=(0, 0, 1), specular=0.0)
    assert np.allclose(light_3d(mesh3, np.array([0, 0, 9.0]), p3), [0, 0, 0, 0, 1, 0])
    # A 4D light carried into the image axes: with the identity frame, drop w and renormalise.
    p4 = LightingParams(mode="3d", light_dir=(0, 0, 2, 7), specular=0.0)
    lit = light_mesh3(mesh3, View4(), p4)
    assert np.allclose(lit.scalars[INTENSITY], [0, 0, 0, 0, 1, 0])
    assert p4.in_view3(View4()).light_dir == pytest.approx((0, 0, 1))
    assert light_mesh3(mesh3, View4(), LightingParams()) is mesh3


def test_intensity_survives_projection_and_slicing():
    projection = pytest.importorskip("server.fourd.projection")
    slicing = pytest.importorskip("server.fourd.slicing")
    lit = light_mesh4(unit_3sphere_mesh(4), View4(eye_distance=4.0), LightingParams())
    projected = projection.project(lit, View4(eye_distance=4.0)).mesh
    assert np.allclose(projected.scalars[INTENSITY], lit.scalars[INTENSITY])
    section = slicing.slice_mesh(lit, View4(mode="slice", slice_depth=0.0))
    i = section.scalars[INTENSITY]
    assert len(i) > 0 and np.all(np.isfinite(i))
    # On the slice w = 0 the point light (1,1,1,1) direction gives at least max(0, n . L).
    lhat = np.ones(4) / 2
    n = np.concatenate([section.vertices, np.zeros((len(i), 1))], 1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.all(i >= np.maximum(0, n @ lhat) - 0.1)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"mode": "5d"}, "light mode"),
        ({"light_dir": (0, 0, 0, 0)}, "zero vector"),
        ({"light_dir": None}, "direction or a light position"),
        ({"light_dir": "1,2,x,4"}, "comma-separated"),
        ({"light_dir": (1, 2)}, "3 or 4"),
        ({"shininess": -1.0}, "shininess"),
        ({"specular": float("nan")}, "specular"),
    ],
)
def test_bad_parameters_are_refused_with_a_clear_message(kwargs, message):
    with pytest.raises(LightingError, match=message):
        LightingParams(**kwargs)


def test_cli_strings_and_dimension_mismatch():
    p = LightingParams.from_cli("4d", light_pos="1, 2, 3, 4", specular=0.5, shininess=8)
    assert p.light_pos == (1.0, 2.0, 3.0, 4.0) and p.specular == 0.5 and p.dim == 4
    assert LightingParams.from_cli("3d").dim == 3
    with pytest.raises(LightingError, match="in_view3"):
        shade(np.zeros((1, 3)), np.ones((1, 3)), np.ones(3), LightingParams())
    with pytest.raises(LightingError, match="triangles"):
        light_3d(Mesh3(np.eye(3), [[0, 1]]), np.ones(3), LightingParams(light_dir=(1, 0, 0)))


def test_point_light_is_carried_into_the_image_like_the_object():
    p = LightingParams(mode="3d", light_pos=(1.0, 2.0, 0.0, 2.0))
    # Eye at 4 n: the image of (x, y, z, w) is 4 (x, y, z) / (4 - w).
    assert p.in_view3(View4(eye_distance=4.0)).light_pos == pytest.approx((2.0, 4.0, 0.0))
    behind = LightingParams(mode="3d", light_pos=(1.0, 2.0, 0.0, 9.0))
    assert behind.in_view3(View4(eye_distance=4.0)).light_pos == pytest.approx((1.0, 2.0, 0.0))


def test_3d_light_on_a_projected_3manifold_shades_its_outline():
    projection = pytest.importorskip("server.fourd.projection")
    view = View4(eye_distance=4.0)
    projected = projection.project(unit_3sphere_mesh(6), view).mesh
    lit = light_mesh3(projected, view, LightingParams(mode="3d", light_dir=(0, 0, 1),
                                                      specular=0.0))
    assert lit.kind == "triangles" and len(lit.cells) > 100
    used = np.unique(lit.cells)
    # The outline is the rim sphere of radius d / sqrt(d^2 - 1); lit from +z: n . z = z / r.
    r = np.linalg.norm(lit.vertices[used], axis=1)
    assert np.abs(r - 4 / np.sqrt(15)).max() < 0.05
    expected = np.maximum(0, lit.vertices[used, 2] / r)
    assert np.abs(lit.scalars[INTENSITY][used] - expected).max() < 0.15


def textbook_terms(x, n, eye, light_pos=None, light_dir=None, shininess=32.0):
    """Eq. 3 and Eq. 6 from the unit vectors themselves, one point at a time (the reference
    for the expanded dot products the shader uses)."""
    diffuse, specular = [], []
    for p, m in zip(x, n, strict=True):
        c = (eye - p) / np.linalg.norm(eye - p)
        v = light_dir if light_pos is None else light_pos - p
        lv = v / np.linalg.norm(v)
        b = (c + lv) / np.linalg.norm(c + lv)
        diffuse.append(max(0.0, m @ lv))
        specular.append(max(0.0, m @ b) ** shininess)
    return np.array(diffuse), np.array(specular)


@pytest.mark.parametrize("point_light", [False, True])
def test_prepared_points_shaded_from_a_moving_eye_match_the_textbook_formula(point_light):
    x = RNG.uniform(-1.0, 1.0, size=(300, 4))
    n = RNG.normal(size=(300, 4))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    prepared = ShadingPoints.of(x, n)
    for k in range(6):  # one preparation, many eyes and lights (a walking visitor)
        eye = np.array([0.3 * k, -0.2, 0.1 * k, 4.0 + k])
        light = np.array([2.0, 1.0 + k, -1.5, 3.0])
        if point_light:
            params = LightingParams(light_pos=tuple(light))
            ref = textbook_terms(x, n, eye, light_pos=light)
        else:
            params = LightingParams(light_dir=tuple(light))
            ref = textbook_terms(x, n, eye, light_dir=light / np.linalg.norm(light))
        got = shade_points(prepared, eye, params, return_terms=True)
        np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-10)


def test_a_point_at_the_eye_or_at_the_light_stays_finite():
    eye = np.array([0.5, -1.0, 2.0, 3.0])
    light = np.array([-1.0, 0.25, 0.5, 2.0])
    x = np.stack([eye, light, [0.0, 0.0, 0.0, 0.0]])
    n = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    params = LightingParams(light_pos=tuple(light))
    diffuse, specular = shade(x, n, eye, params, return_terms=True)
    assert np.all(np.isfinite(diffuse)) and np.all(np.isfinite(specular))
    assert diffuse[1] == 0.0  # at the light: no light direction, no diffuse term
    # the expansion's rounding must not turn "at the eye" into a huge 1 / |E - x|
    assert 0.0 <= specular[0] <= 1.0 and 0.0 <= specular[1] <= 1.0
    ref = textbook_terms(x[2:], n[2:], eye, light_pos=light)
    np.testing.assert_allclose([diffuse[2], specular[2]], [ref[0][0], ref[1][0]], atol=1e-12)
