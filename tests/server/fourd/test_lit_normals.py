"""The normals 4D light uses (`normals.lit_part`, shared by the scene and the export): closed
forms where the shape has one, flat facets for the tesseract, the average only otherwise."""

import itertools

import numpy as np
import pytest

from server.fourd.export import export_object
from server.fourd.lighting import INTENSITY, LightingParams, shade
from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import lit_part, mesh_normals, vertex_normals
from server.fourd.shapes import build
from server.fourd.slicing import slice_hyperplane
from server.parts import build_level
from tests.server.fourd.checks import assert_clean_closed_surface, enclosed_volume

RNG = np.random.default_rng(18)


def unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def cube_normals(lit: Mesh4, half: float = 1.0) -> np.ndarray:
    """Per tetrahedron of a lit tesseract, its cube's outward axis +-e_i, read off its corners:
    the one coordinate all four corners share at +-half."""
    p = lit.vertices[lit.cells]  # (M, 4 corners, 4)
    on = np.all(np.abs(np.abs(p) - half) < 1e-12, axis=1) & np.all(p == p[:, :1], axis=1)
    assert np.all(on.sum(axis=1) == 1), "each tetrahedron lies in exactly one cube"
    axis = np.argmax(on, axis=1)
    out = np.zeros((len(p), 4))
    out[np.arange(len(p)), axis] = np.sign(p[np.arange(len(p)), 0, axis])
    return out


@pytest.mark.parametrize("g", [2.0, 3.0, 10.0])
def test_superquadric_normals_are_its_normalised_gradient(g):
    shape = build("superquadric", 6, g=g)
    lit, normals = lit_part(shape, "solid")
    x = shape.primary.vertices
    gradient = g * np.sign(x) * np.abs(x) ** (g - 1)  # of sum |x_i|^g, written out
    assert np.abs(normals - unit_rows(gradient)).max() < 1e-9
    # the same mesh, carrying them (so a 4D rotation of the export takes them along)
    assert lit.vertices is shape.primary.vertices and lit.cells is shape.primary.cells
    assert lit.normals is normals and mesh_normals(lit) is normals
    # the average it replaces was degrees off at g = 10 (the gradient turns fast at the rims)
    if g == 10.0:
        cos = np.einsum("ij,ij->i", mesh_normals(shape.primary), normals)
        assert np.degrees(np.arccos(cos.min())) > 5


def test_gaussian_graph_normals_are_its_gradient():
    shape = build("gaussian", 8)
    _, normals = lit_part(shape, "solid")
    x, y, z, _ = shape.primary.vertices.T
    e = np.exp(-(x * x + y * y + z * z))
    gradient = np.stack([2 * x * e, 2 * y * e, 2 * z * e, np.ones_like(x)], axis=1)
    assert np.abs(normals - unit_rows(gradient)).max() < 1e-12


@pytest.mark.parametrize("n", [1, 2, 3])
def test_tesseract_lit_normals_are_exactly_their_cubes_axes(n):
    shape = build("tesseract", n)
    lit, normals = lit_part(shape, "solid")
    assert lit.normals is normals
    # every vertex is in one cube only: all corners of its tetrahedra carry exactly that axis
    expected = cube_normals(lit)
    assert np.array_equal(normals[lit.cells], np.repeat(expected[:, None], 4, axis=1))
    assert np.array_equal(np.abs(normals).sum(axis=1), np.ones(len(normals)))
    # one copy of each lattice point per cube it lies in: (n + 1)^3 points per cube
    assert len(lit.vertices) == 8 * (n + 1) ** 3
    assert len(np.unique(np.hstack([lit.vertices, normals]), axis=0)) == len(lit.vertices)
    # the tetrahedra and their winding are the solid's, on the copies
    assert np.array_equal(lit.vertices[lit.cells], shape.primary.vertices[shape.primary.cells])
    assert np.array_equal(lit.scalars["w"], lit.vertices[:, 3])


def signed_permutations():
    """96 signed permutation matrices: the 24 permutations, each with four sign patterns."""
    for perm in itertools.permutations(range(4)):
        for signs in ((1, 1, 1, 1), (-1, 1, 1, 1), (1, -1, 1, -1), (-1, -1, -1, 1)):
            yield np.eye(4)[list(perm)] * np.array(signs, float)[:, None]


def test_tesseract_normals_do_not_depend_on_the_triangulation():
    """A signed permutation S of the axes maps the tesseract onto itself, but not its Kuhn
    triangulation (whose diagonals run along +(1, 1, 1)): the lit normals at S p are S times
    those at p, for each S tried (every permutation, four sign patterns), where the averaged
    ones follow the diagonals (corners such as (-.866, .289, .289, .289) next to
    (-.5, -.5, -.5, -.5)) and fail for 72 of those 96."""
    shape = build("tesseract", 2)
    lit, normals = lit_part(shape, "solid")
    solid = shape.primary

    def rows(p, nrm):
        return np.unique(np.hstack([p, nrm]), axis=0)

    averaged_fail = 0
    for s in signed_permutations():
        assert np.array_equal(rows(lit.vertices @ s.T, normals @ s.T), rows(lit.vertices, normals))
        old = mesh_normals(solid)
        averaged_fail += not np.allclose(rows(solid.vertices @ s.T, np.round(old @ s.T, 12)),
                                         rows(solid.vertices, np.round(old, 12)))
    assert averaged_fail > 0
    # a corner of the tesseract: one copy per cube through it, each +-e_i pointing outward
    corner = np.all(np.abs(lit.vertices) == 1, axis=1)
    assert corner.sum() == 16 * 4
    assert np.array_equal(np.abs(normals[corner]).sum(axis=1), np.ones(64))
    assert np.all(np.sum(normals[corner] * lit.vertices[corner], axis=1) == 1)


def test_tesseract_intensity_is_constant_over_each_cube():
    shape = build("tesseract", 3)
    lit, normals = lit_part(shape, "solid")
    axes = cube_normals(lit)
    for _ in range(5):
        light = unit_rows(RNG.normal(size=(1, 4)))[0]
        params = LightingParams(light_dir=tuple(light), specular=0.0)  # Eq. 3 alone
        intensity = shade(lit.vertices, normals, np.array([0.3, -0.2, 0.1, 4.0]), params)
        per_corner = intensity[lit.cells]
        assert np.array_equal(per_corner, np.repeat(per_corner[:, :1], 4, axis=1))
        assert np.allclose(per_corner[:, 0], np.maximum(0.0, axes @ light), atol=1e-15)
        assert len(np.unique(per_corner)) <= 8


@pytest.mark.parametrize("seed", range(4))
def test_lit_tesseract_section_is_flat_and_the_welded_section(seed):
    """The exported 4D-lit section: each triangle lit by its cube alone, its pieces meeting at
    the cubes' squares bit for bit, so that merged by position it is the welded polytope
    section of the solid, closed, of the same volume."""
    rng = np.random.default_rng(seed)
    normal = unit_rows(rng.normal(size=(1, 4)))[0]
    depth = float(rng.uniform(-0.8, 0.8))
    light = (0.4, -0.5, 0.2, 0.7)
    out = export_object("tesseract", {}, "slice", normal=normal, depth=depth,
                        light=LightingParams(light_dir=light, specular=0.0))
    lit = next(m for m in out if m.cell_size == 3)
    corner = lit.scalars[INTENSITY][lit.cells]
    assert np.all(np.ptp(corner, axis=1) < 1e-15)
    # each cube's axis +-e_i, mirrored across the hyperplane when it points to the side away
    # from the light (a section is lit from the light's side of its hyperplane)
    axes = np.concatenate([np.eye(4), -np.eye(4)])
    lhat = np.array(light) / np.linalg.norm(light)
    away = (axes @ normal) * (lhat @ normal) < 0
    axes[away] -= 2.0 * (axes[away] @ normal)[:, None] * normal
    allowed = np.maximum(0.0, axes @ lhat)
    assert np.all(np.min(np.abs(corner[:, :1] - allowed[None]), axis=1) < 1e-12)
    welded = slice_hyperplane(build("tesseract").primary, normal, depth)
    assert_clean_closed_surface(welded)
    same, inverse = np.unique(lit.vertices, axis=0, return_inverse=True)
    assert np.array_equal(same, np.unique(welded.vertices, axis=0))
    merged = Mesh3(same, inverse.reshape(-1)[lit.cells])
    assert_clean_closed_surface(merged)
    assert enclosed_volume(merged) == pytest.approx(enclosed_volume(welded), rel=1e-12)


def test_shapes_without_a_closed_form_get_averaged_normals():
    for shape in (build("timeseries", frames=4), build("gaussian", 4, f="x*y + sin(z)")):
        mesh = shape.primary
        assert mesh.normals is None and shape.facets is None
        lit, normals = lit_part(shape, "solid")
        assert np.array_equal(normals, vertex_normals(mesh.vertices, mesh.cells))
        assert lit.vertices is mesh.vertices and lit.normals is normals
    # the normals a mesh carries (built exact: the 3-sphere's, a tube's) are kept as they are
    sphere = build("3-sphere", 3)
    assert lit_part(sphere, "solid")[1] is sphere.primary.normals
    with pytest.raises(GeometryError, match="tetrahedra"):
        lit_part(build("tesseract"), "faces")


def test_the_scene_lights_with_the_same_normals():
    for shape in (build("superquadric", 4, g=10.0), build("tesseract", 2)):
        part = build_level(shape.name, shape, "projection").parts["solid"]
        lit, normals = lit_part(shape, "solid")
        assert np.array_equal(part.base.vertices, lit.vertices)
        assert np.array_equal(part.normals, normals)
