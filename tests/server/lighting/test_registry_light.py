"""4D light on the shapes registry's own meshes (not hand-made ones): closed forms per vertex."""

import numpy as np
import pytest

from server.fourd.lighting import LightingParams, light_mesh4
from server.fourd.mesh import Mesh4
from server.fourd.normals import cross4, diffuse_eq5, vertex_normals
from server.fourd.shapes import build
from server.fourd.transforms import parse_rotations, transform_mesh
from server.fourd.view import View4

from .test_lighting import quaternion_tangents


@pytest.mark.parametrize("light", [(0, 0, 0, 1), (1.0, -2.0, 0.5, 3.0), (0, 0, 0, 7.5)])
@pytest.mark.parametrize("radius", [1.0, 2.5])
def test_registry_3sphere_diffuse_is_max_n_dot_l_at_every_vertex_and_eq5_agrees(light, radius):
    mesh = build("3-sphere", resolution=8, radius=radius).meshes["solid"]
    lit = light_mesh4(mesh, View4(), LightingParams(light_dir=light, specular=0))
    lhat = np.asarray(light, float) / np.linalg.norm(light)
    x = mesh.vertices / radius  # the closed-form outward unit normal of |x| = r
    assert np.abs(np.linalg.norm(x, axis=1) - 1).max() < 1e-14
    expected = np.maximum(0.0, x @ lhat)
    assert np.abs(lit.scalars["intensity"] - expected).max() < 1e-12
    assert (expected == 0).sum() > 100 and (expected > 0.9).sum() > 10
    # Eq. 5 from three tangents whose cross product is the outward normal: the same numbers.
    p, q, r = quaternion_tangents(x)
    assert np.abs(cross4(p, q, r) - x).max() < 1e-12
    eq5 = diffuse_eq5(np.broadcast_to(np.asarray(light, float), p.shape), p, q, r)
    assert np.abs(eq5 - lit.scalars["intensity"]).max() < 1e-12


def test_registry_3sphere_keeps_exact_normals_through_a_4d_rotation():
    mesh = build("3-sphere", resolution=6).meshes["solid"]
    turned = transform_mesh(mesh, parse_rotations("xw=30,yz=10,zw=-50"))
    lit = light_mesh4(turned, View4(), LightingParams(light_dir=(1, 1, 1, 1), specular=0))
    expected = np.maximum(0.0, turned.vertices @ (np.ones(4) / 2))
    assert np.abs(lit.scalars["intensity"] - expected).max() < 1e-12


def test_averaged_normals_are_what_misses_the_closed_form():
    # The registry's 3-sphere carries its exact normals; the same cells without them fall back
    # to volume-averaged cell normals, whose diffuse term is off by several percent at n = 8
    # (about 0.076 for L = w): the size of the discrepancy seen when normals get lost.
    mesh = build("3-sphere", resolution=8).meshes["solid"]
    bare = Mesh4(mesh.vertices, mesh.cells, mesh.scalars, None, mesh.name)
    lit = light_mesh4(bare, View4(), LightingParams(light_dir=(0, 0, 0, 1), specular=0))
    gap = np.abs(lit.scalars["intensity"] - np.maximum(0.0, mesh.vertices[:, 3])).max()
    assert 0.05 < gap < 0.1
    averaged = vertex_normals(mesh.vertices, mesh.cells)
    assert np.einsum("ij,ij->i", averaged, mesh.normals).min() > 0.99  # outward, close


def test_registry_3sphere_specular_peak_where_the_half_vector_is_the_normal():
    mesh = build("3-sphere", resolution=8).meshes["solid"]
    view = View4()
    params = LightingParams(light_dir=(1, 0, 0, 0), diffuse=0.0, specular=1.0, shininess=50)
    lit = light_mesh4(mesh, view, params)
    x = mesh.vertices
    c = view.eye_4d - x
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    b = c + np.array([1.0, 0, 0, 0])
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    expected = np.maximum(0.0, np.einsum("ij,ij->i", b, x)) ** 50
    assert np.abs(lit.scalars["intensity"] - expected).max() < 1e-12
    peak = np.argmax(lit.scalars["intensity"])
    assert np.einsum("j,j->", b[peak], x[peak]) > 0.99
