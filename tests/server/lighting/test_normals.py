"""4D normals: Eq. 5's cross product, implicit gradients, averaged and oriented cell normals."""

import numpy as np
import pytest

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import (
    cell_normals,
    cross4,
    diffuse_eq5,
    double_cover,
    mesh_normals,
    orient_cells,
    sphere3_normals,
    superquadric_normals,
    vertex_normals,
)
from server.fourd.shapes.hypersphere import sphere3_mesh

from .surfaces import tesseract

RNG = np.random.default_rng(7)


def test_cross4_is_the_cofactor_vector_of_the_determinant():
    a, b, c, v = RNG.normal(size=(4, 50, 4))
    n = cross4(a, b, c)
    det = np.linalg.det(np.stack([a, b, c, v], axis=-2))
    assert np.allclose(np.einsum("ij,ij->i", v, n), det, atol=1e-12)
    for t in (a, b, c):
        assert np.allclose(np.einsum("ij,ij->i", t, n), 0.0, atol=1e-12)
    # The core's convention, X . y = det[a; b; c; y]: e1 x e2 x e3 = e4, e2 x e3 x e4 = -e1.
    e = np.eye(4)
    assert np.allclose(cross4(e[0], e[1], e[2]), [0, 0, 0, 1])
    assert np.allclose(cross4(e[1], e[2], e[3]), [-1, 0, 0, 0])


def test_one_cross_product_in_the_core():
    from server.fourd import transforms

    assert cross4 is transforms.cross4


@pytest.mark.parametrize("name, res", [("3-sphere", 3), ("tesseract", 2), ("superquadric", 3),
                                       ("timeseries", 2)])
def test_registry_winding_is_already_outward_for_the_normals(name, res):
    from server.fourd.shapes import build

    mesh = build(name, res).meshes["solid"]
    # orient_cells turns pieces so cross4(p1-p0, p2-p0, p3-p0) points out: the registry's
    # winding, so it changes nothing, and the averaged normals point away from the centre.
    assert np.array_equal(orient_cells(mesh.vertices, mesh.cells), mesh.cells)
    n = vertex_normals(mesh.vertices, mesh.cells, orient=False)
    if name != "timeseries":
        assert np.einsum("ij,ij->i", n, mesh.vertices).min() > 0


def test_eq5_equals_eq3_with_the_cross_product_normal():
    p, q, r, light = RNG.normal(size=(4, 200, 4))
    n = cross4(p, q, r)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    lhat = light / np.linalg.norm(light, axis=1, keepdims=True)
    expected = np.maximum(0.0, np.einsum("ij,ij->i", n, lhat))
    assert np.allclose(diffuse_eq5(light, p, q, r), expected, atol=1e-12)
    assert (expected == 0).any() and (expected > 0).any()


def test_cell_normal_length_is_six_times_the_volume():
    v = np.array([[0, 0, 0, 5], [2, 0, 0, 5], [0, 3, 0, 5], [0, 0, 4, 5]], float)
    n = cell_normals(v, np.array([[0, 1, 2, 3]]))
    assert np.allclose(np.abs(n[0]), [0, 0, 0, 6 * (2 * 3 * 4 / 6)])


@pytest.mark.parametrize("center", [(0, 0, 0, 0), (3.0, -1.0, 2.0, 0.5)])
def test_averaged_normals_of_a_scrambled_3sphere_point_outward(center):
    verts, tets = sphere3_mesh(4)
    verts = verts + np.asarray(center)
    scrambled = tets.copy()
    flip = RNG.random(len(tets)) < 0.5
    scrambled[flip] = scrambled[flip][:, [1, 0, 2, 3]]
    n = vertex_normals(verts, scrambled)
    exact = sphere3_normals(verts, center)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.einsum("ij,ij->i", n, exact).min() > 0.95  # coarse mesh: within 15 degrees


def test_averaged_normals_converge_to_the_gradient():
    errors = []
    for res in (2, 4, 8):
        verts, tets = sphere3_mesh(res)
        n = vertex_normals(verts, tets)
        errors.append(np.arccos(np.clip(np.einsum("ij,ij->i", n, verts), -1, 1)).max())
    assert errors[2] < errors[1] < errors[0]


def test_oriented_cells_agree_and_enclose_positive_volume():
    mesh = tesseract()
    tets = mesh.cells.copy()
    tets[::3] = tets[::3][:, [0, 2, 1, 3]]
    oriented = orient_cells(mesh.vertices, tets)
    n = cell_normals(mesh.vertices, oriented)
    centroid = mesh.vertices[oriented].mean(axis=1)
    # Divergence theorem: sum of x . n dV = 4 x (4-volume); |n| is 6 x the cell's 3-volume.
    volume = np.einsum("ij,ij->i", centroid, n).sum() / 6 / 4
    assert volume == pytest.approx(2.0**4)
    # On the tesseract every cell normal is its face's outward axis.
    unit = n / np.linalg.norm(n, axis=1, keepdims=True)
    axis = np.argmax(np.abs(unit), axis=1)
    assert np.allclose(np.abs(unit).max(axis=1), 1.0)
    assert np.all(np.sign(unit[np.arange(len(unit)), axis]) == np.sign(
        centroid[np.arange(len(unit)), axis]))


def test_superquadric_gradient_normals():
    x = RNG.normal(size=(100, 4))
    assert np.allclose(superquadric_normals(x, 2.0), x / np.linalg.norm(x, axis=1)[:, None])
    g = 4.0
    n = superquadric_normals(x, g)
    eps = 1e-6
    f = lambda p: (np.abs(p) ** g).sum(axis=1)  # noqa: E731
    numeric = np.stack([(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(4)], 1)
    numeric /= np.linalg.norm(numeric, axis=1, keepdims=True)
    assert np.allclose(n, numeric, atol=1e-6)
    with pytest.raises(GeometryError, match=">= 1"):
        superquadric_normals(x, 0.5)


def test_zero_gradient_gives_no_nan():
    n = sphere3_normals(np.zeros((3, 4)))
    assert np.all(np.isfinite(n)) and np.allclose(np.linalg.norm(n, axis=1), 1.0)


def test_mesh_normals_of_triangles_in_3d_and_refusals():
    # A closed octahedron: averaged normals are the outward vertex directions.
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
                  [0, 3, 5]])
    f[::2] = f[::2][:, [0, 2, 1]]
    assert np.allclose(mesh_normals(Mesh3(v, f)), v)
    with pytest.raises(GeometryError, match="thicken"):
        mesh_normals(Mesh4(np.eye(4), [[0, 1, 2]]))


def test_double_cover_has_both_sides():
    verts, tets = sphere3_mesh(1)
    m = double_cover(Mesh4(verts, tets, normals=verts))
    assert len(m.vertices) == 2 * len(verts) and len(m.cells) == 2 * len(tets)
    assert np.allclose(m.normals[: len(verts)], -m.normals[len(verts):])


def test_averaged_normals_are_computed_once_per_mesh():
    verts, tets = sphere3_mesh(2)
    mesh = Mesh4(verts, tets)
    first = mesh_normals(mesh)
    assert mesh_normals(mesh) is first
    assert mesh_normals(Mesh4(verts, tets)) is not first
    assert np.allclose(mesh_normals(Mesh4(verts, tets)), first)


def test_non_finite_normals_are_refused():
    bad = np.eye(4)
    bad[0, 0] = np.nan
    with pytest.raises(GeometryError, match="non-finite normals"):
        mesh_normals(Mesh4(np.eye(4), [[0, 1, 2, 3]], normals=bad))
