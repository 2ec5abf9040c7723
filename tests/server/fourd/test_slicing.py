"""Slices against closed forms: the tesseract's cross-section polytopes, cubes along w, the
3-sphere's 2-spheres, lower-dimensional cells, and exact behaviour on degenerate hyperplanes."""

import itertools
from math import comb, pi, sqrt

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from server.fourd import GeometryError, Mesh4, View4
from server.fourd.shapes import build
from server.fourd.slicing import (
    SliceIndex,
    hyperplane_from_equation,
    slice_hyperplane,
    slice_index,
    slice_mesh,
)
from server.fourd.transforms import frame_from_normal
from tests.server.fourd.checks import (
    assert_clean_closed_surface,
    enclosed_volume,
    surface_area,
)

N1111 = np.array([1.0, 1, 1, 1]) / 2


def irwin_hall_section_volume(d: float) -> float:
    """3-volume of [-1, 1]^4 cut by x + y + z + w = 2 d (unit normal depth d)."""
    t = (2 * d + 4) / 2  # sum of four U(0, 1) variables
    density = sum((-1) ** k * comb(4, k) * (t - k) ** 3 for k in range(5) if t > k) / 6
    return 16 * density  # 2^3 for the side-2 scale, times 2 = |(1,1,1,1)| for the density


def expected_corners(normal: np.ndarray, depth: float) -> np.ndarray:
    """Where the hyperplane meets the 32 edges (and 16 vertices) of [-1, 1]^4."""
    pts = []
    for corner in itertools.product((-1.0, 1.0), repeat=4):
        c = np.array(corner)
        for axis in range(4):
            if c[axis] < 0:
                d = c.copy()
                d[axis] = 1.0
                sa, sb = c @ normal - depth, d @ normal - depth
                if sa == 0:
                    pts.append(c)
                elif sb == 0:
                    pts.append(d)
                elif sa * sb < 0:
                    pts.append(c + sa / (sa - sb) * (d - c))
    return np.unique(np.round(pts, 12), axis=0)


def to4d(mesh, normal, depth):
    return mesh.vertices @ frame_from_normal(normal)[:3] + depth * np.asarray(normal)


@pytest.fixture(scope="module")
def tesseract():
    return build("tesseract")


@pytest.mark.parametrize("depth", [0.0, 0.5, -0.5, 1.0, -1.0, 1.5, -1.5, 1.9, -1.9])
def test_tesseract_sections_along_1111(tesseract, depth):
    m = slice_hyperplane(tesseract.primary, [1, 1, 1, 1], depth)
    assert_clean_closed_surface(m)
    assert enclosed_volume(m) == pytest.approx(irwin_hall_section_volume(depth), rel=1e-9)
    hull = ConvexHull(m.vertices)
    expected = {0.0: 6, 0.5: 12, 1.0: 4, 1.5: 4, 1.9: 4}[abs(depth)]
    assert len(hull.vertices) == expected
    assert hull.volume == pytest.approx(enclosed_volume(m), rel=1e-9)
    corners = to4d(m, N1111, depth)[hull.vertices]
    assert np.allclose(np.unique(np.round(corners, 9), axis=0),
                       np.unique(np.round(expected_corners(N1111, depth), 9), axis=0))


@pytest.mark.parametrize("depth", [-1.0, -0.6, 0.0, 0.3, 1.0])
def test_tesseract_sections_along_w_are_cubes_of_side_2(tesseract, depth):
    m = slice_hyperplane(tesseract.primary, [0, 0, 0, 1], depth)
    assert_clean_closed_surface(m)
    assert enclosed_volume(m) == pytest.approx(8.0)
    assert np.allclose(m.vertices.min(axis=0), -1) and np.allclose(m.vertices.max(axis=0), 1)
    assert len(ConvexHull(m.vertices).vertices) == 8
    assert np.allclose(m.scalars["w"], depth)


def test_hyperplane_equation_is_normalised(tesseract):
    n, e = hyperplane_from_equation(2, 2, 2, 2, 2)
    assert np.allclose(n, N1111) and e == pytest.approx(0.5)
    with pytest.raises(GeometryError):
        hyperplane_from_equation(0, 0, 0, 0, 1)
    view = View4(frame=frame_from_normal(n), mode="slice", slice_depth=e)
    m = slice_mesh(tesseract.primary, view)
    assert enclosed_volume(m) == pytest.approx(irwin_hall_section_volume(0.5))


@pytest.mark.parametrize("radius, depth", [(1.0, 0.0), (1.5, 0.6), (1.5, -1.05), (0.7, 0.2)])
def test_3sphere_sections_are_2spheres_within_the_stated_error(radius, depth):
    shape = build("3-sphere", 10, radius=radius)
    normal = np.array([0.3, -0.2, 0.5, 1.0])
    normal /= np.linalg.norm(normal)
    m = slice_hyperplane(shape.primary, normal, depth)
    assert_clean_closed_surface(m)
    assert enclosed_volume(m) > 0
    rho = np.linalg.norm(m.vertices, axis=1)
    rho0 = sqrt(radius**2 - depth**2)
    # the 4D radius of every section point is within the mesh's error bound of r
    r4 = np.sqrt(rho**2 + depth**2)
    assert np.all(r4 <= radius + 1e-12) and np.all(r4 >= radius - shape.error)
    # hence the 3D radial error is within r^2 - (r - err)^2 over rho0
    assert np.all(rho0 - rho <= (2 * radius * shape.error) / rho0 + 1e-12)
    assert np.all(rho <= rho0 + 1e-12)


def test_3sphere_section_area_converges():
    errors = []
    for n in (3, 6, 12):
        m = slice_hyperplane(build("3-sphere", n).primary, [0, 0, 1, 1], 0.3)
        errors.append(abs(surface_area(m) - 4 * pi * (1 - 0.09)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.01 * 4 * pi * 0.91
    assert errors[1] / errors[2] > 3  # second order: about 4 per halving


def test_triangles_slice_to_segments_and_segments_to_points(tesseract):
    faces = slice_hyperplane(tesseract.meshes["faces"], [0, 0, 0, 1], 0.25)
    assert faces.cell_size == 2
    p = faces.vertices[faces.cells]
    assert np.linalg.norm(p[:, 1] - p[:, 0], axis=1).sum() == pytest.approx(24.0)  # 12 edges
    assert len(faces.vertices) == len(np.unique(np.round(faces.vertices, 12), axis=0))
    edges = slice_hyperplane(tesseract.meshes["edges"], [0, 0, 0, 1], -0.5)
    assert edges.cell_size == 1 and len(edges.vertices) == 8
    assert np.allclose(np.abs(edges.vertices), 1)


def test_degenerate_hyperplane_containing_a_whole_cell(tesseract):
    for depth in (1.0, -1.0):
        m = slice_hyperplane(tesseract.primary, [1, 0, 0, 0], depth)
        assert_clean_closed_surface(m)
        assert enclosed_volume(m) == pytest.approx(8.0)


def test_degenerate_hyperplane_touching_a_square_or_a_vertex_gives_nothing(tesseract):
    for normal, depth in (([1, 1, 0, 0], sqrt(2)), ([1, 1, 1, 1], 2.0), ([1, 1, 1, 1], -2.0)):
        m = slice_hyperplane(tesseract.primary, normal, depth)
        assert len(m.cells) == 0 and np.all(np.isfinite(m.vertices))


def test_degenerate_hyperplanes_through_vertices_edges_and_faces_of_the_3sphere():
    shape = build("3-sphere", 5)
    mesh = shape.primary
    v, c = mesh.vertices, mesh.cells
    rng = np.random.default_rng(3)
    cases = [(np.array([0, 0, 0, 1.0]), float(v[7, 3]))]  # many lattice vertices share this w
    for tet in c[rng.choice(len(c), 4, replace=False)]:
        p = v[tet]
        for k in (2, 3):  # through an edge (k = 2) or a face (k = 3) of a tetrahedron
            basis = (p[1:k] - p[0]).T
            q, _ = np.linalg.qr(np.column_stack([basis, rng.normal(size=(4, 4 - k + 1))]))
            normal = q[:, k - 1]
            cases.append((normal, float(normal @ p[0])))
    for normal, depth in cases:
        m = slice_hyperplane(mesh, normal, depth)
        assert_clean_closed_surface(m)
        assert enclosed_volume(m) > 0


def test_points_and_empty_slices():
    pts = Mesh4(np.array([[0, 0, 0, 1.0], [1, 2, 3, 0], [4, 5, 6, 0]]), [[0], [1], [2]])
    m = slice_hyperplane(pts, [0, 0, 0, 1], 0.0)
    assert np.allclose(m.vertices, [[1, 2, 3], [4, 5, 6]])
    far = slice_hyperplane(build("3-sphere", 2).primary, [1, 0, 0, 0], 5.0)
    assert len(far.cells) == 0 and far.cells.shape == (0, 3)


@pytest.mark.parametrize("name, res, part", [
    ("3-sphere", 6, "solid"), ("gaussian", 6, "solid"), ("tesseract", 3, "solid"),
    ("flat-torus", 12, "solid"), ("tesseract", 6, "faces"), ("tesseract", 6, "edges")])
def test_the_vertex_band_changes_nothing(name, res, part):
    """Slices through the band's candidate cells (tetrahedra of solids and a thickened
    surface, triangles, segments) are the plain pass's, cell for cell; a hyperplane far away
    examines none."""
    mesh = build(name, res).meshes[part]
    rng = np.random.default_rng(4)
    plain = SliceIndex(mesh, find_candidates=False)
    for _ in range(6):
        normal = rng.normal(size=4)
        normal /= np.linalg.norm(normal)
        s = mesh.vertices @ normal
        depth = float(np.quantile(s, rng.uniform(0.02, 0.98)))
        banded = slice_hyperplane(mesh, normal, depth)
        every = slice_hyperplane(mesh, normal, depth, index=plain)
        assert len(banded.cells) == len(every.cells) > 0
        assert np.allclose(np.sort(banded.vertices, axis=0), np.sort(every.vertices, axis=0),
                           atol=1e-12)
        if mesh.cell_size == 4:
            assert enclosed_volume(banded) == pytest.approx(enclosed_volume(every), rel=1e-12)
    index = slice_index(mesh)
    far = slice_hyperplane(mesh, [1, 0, 0, 0], 50.0, index=index)
    assert len(far.cells) == 0 and index.last_candidates == 0
    assert far.cells.shape == (0, mesh.cell_size - 1)


def test_the_band_holds_few_cells_for_a_thin_cut():
    """A cap cut of the 3-sphere (about 1 % of its cells) examines under 3 % of them."""
    mesh = build("3-sphere", 10).primary
    index = SliceIndex(mesh)
    normal = np.array([0.1, 0.7, -0.2, 0.4])
    normal /= np.linalg.norm(normal)
    sc = (mesh.vertices @ normal)[mesh.cells]
    depth = 0.96
    cut = np.mean((sc.min(axis=1) < depth) & (sc.max(axis=1) > depth))
    assert 0.002 < cut < 0.02
    slice_hyperplane(mesh, normal, depth, index=index)
    assert cut * len(mesh.cells) <= index.last_candidates < 3 * cut * len(mesh.cells)


def test_signed_distance_is_bit_identical_in_any_gather():
    from server.fourd.slicing import _signed_distance

    rng = np.random.default_rng(9)
    n = rng.normal(size=4)
    n /= np.linalg.norm(n)
    v = rng.normal(size=(3000, 4))
    snap = 64 * np.finfo(float).eps * 4
    # many points within a few snap distances of the hyperplane n . x = 0.3, on both sides
    v[:1000] += (0.3 - v[:1000] @ n + rng.uniform(-8, 8, size=1000) * snap)[:, None] * n
    full = _signed_distance(v, n, 0.3, snap)
    assert (full == 0).sum() > 100 and (np.abs(full) < 4 * snap).sum() > (full == 0).sum()
    for size in (1, 7, 333, 2048):
        ids = rng.integers(0, 3000, size=(size, 4))
        assert np.array_equal(_signed_distance(v[ids], n, 0.3, snap), full[ids])


def test_refined_sections_lie_on_the_exact_object():
    from server.fourd.refine import refine_section

    for name, params, normal, depth in (("3-sphere", {"radius": 1.2}, N1111, 0.4),
                                        ("superquadric", {"g": 4.0}, N1111, 0.2),
                                        ("gaussian", {}, np.array([0, 0, 0, 1.0]), 0.5)):
        shape = build(name, 6, **params)
        frame = frame_from_normal(normal)
        section = slice_hyperplane(shape.primary, normal, depth)
        refined = refine_section(section, shape.implicit, frame, depth)
        assert refined.cells is section.cells
        p4 = refined.vertices @ frame[:3] + depth * normal
        if name == "3-sphere":
            assert np.allclose(np.linalg.norm(p4, axis=1), 1.2, atol=1e-9)
        elif name == "superquadric":
            assert np.allclose(np.sum(p4**4, axis=1), 1.0, atol=1e-9)
        else:
            assert np.allclose(np.linalg.norm(refined.vertices, axis=1), np.sqrt(np.log(2)),
                               atol=1e-8)
        assert enclosed_volume(refined) > 0
        # exact normals point outward: along the position for the sphere-like sections
        assert np.all(np.einsum("ij,ij->i", refined.normals, refined.vertices) > 0)
