"""Stella 4OFF cells oriented by propagation: non-star-shaped polychora (a prism over a cube
ring, prisms and duoprisms of an L-shaped polygon, a hollow tesseract) checked against closed
forms: normals point out of the solid, 4-volume, and watertight sections of known 3-volume."""

from __future__ import annotations

import itertools
import logging

import numpy as np
import pytest

from server.fourd.readers import MeshFileError, orient_tetrahedra, parse_off
from server.fourd.slicing import slice_hyperplane
from tests.server.fourd.checks import assert_clean_closed_surface, enclosed_volume

# an L-shaped hexagon (area 3), listed from a vertex whose fan does not tile it
L_SHAPE = [(2, 1), (1, 1), (1, 2), (0, 2), (0, 0), (2, 0)]
# a U-shaped octagon: no point inside sees all its edges
U_SHAPE = [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)]
SEGMENT = [(0,), (1,)]


def in_polygon(poly, x, y) -> np.ndarray:
    """Even-odd point-in-polygon test (closed form for the solids' inside tests)."""
    inside = np.zeros(np.shape(x), dtype=bool)
    for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True):
        crosses = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < xc)
    return inside


def stella_text(points: np.ndarray, cells: list[list[list[int]]], rng=None) -> str:
    """A Stella 4OFF file of cells given as lists of polygons (cyclic vertex lists); each face
    written once, its winding and the cells' face order scrambled (orientation must not come
    from the listing)."""
    rng = rng or np.random.default_rng(0)
    index: dict[frozenset, int] = {}
    faces: list[list[int]] = []
    cell_rows = []
    for cell in cells:
        row = []
        for poly in cell:
            key = frozenset(poly)
            if key not in index:
                index[key] = len(faces)
                faces.append(list(poly)[::-1] if rng.random() < 0.5 else list(poly))
            row.append(index[key])
        cell_rows.append([row[i] for i in rng.permutation(len(row))])
    lines = ["4OFF", f"{len(points)} {len(faces)} 0 {len(cells)}"]
    lines += [" ".join(f"{c:.17g}" for c in p) for p in points]
    lines += [f"{len(f)} " + " ".join(map(str, f)) for f in faces]
    lines += [f"{len(c)} " + " ".join(map(str, c)) for c in cell_rows]
    return "\n".join(lines) + "\n"


def product_polytope(factors: list[list[tuple]]) -> tuple[np.ndarray, list[list[list[int]]]]:
    """The product of polygons and segments (each a cyclic list of points) as 4D vertices and
    cells (3-faces), each cell a list of its 2-faces as cyclic vertex lists."""
    def faces_of(poly):
        n = len(poly)
        if n == 2:  # a segment: its ends and itself
            return {0: [(0,), (1,)], 1: [(0, 1)]}
        return {0: [(i,) for i in range(n)], 1: [(i, (i + 1) % n) for i in range(n)],
                2: [tuple(range(n))]}

    lattices = [faces_of(f) for f in factors]
    combos = list(itertools.product(*[range(len(f)) for f in factors]))
    vid = {c: i for i, c in enumerate(combos)}
    points = np.array([sum((factors[k][c[k]] for k in range(len(factors))), ()) for c in combos],
                      dtype=float)

    def faces_of_dim(dim):
        out = []
        for dims in itertools.product(*[sorted(lat) for lat in lattices]):
            if sum(dims) == dim:
                out += itertools.product(*[lat[d] for lat, d in zip(lattices, dims, strict=True)])
        return out

    def cyclic(face):
        big = [k for k, f in enumerate(face) if len(f) > 1]
        fixed = [f[0] for f in face]
        if len(big) == 1:  # a polygon factor times vertices
            k = big[0]
            return [vid[tuple(fixed[:k] + [i] + fixed[k + 1:])] for i in face[k]]
        i, j = big  # a segment times a segment: a rectangle
        (a, b), (c, d) = face[i], face[j]
        out = []
        for u, v in ((a, c), (b, c), (b, d), (a, d)):
            corner = list(fixed)
            corner[i], corner[j] = u, v
            out.append(vid[tuple(corner)])
        return out

    two = faces_of_dim(2)
    cells = []
    for cell in faces_of_dim(3):
        inside = [f for f in two if all(set(a) <= set(b) for a, b in zip(f, cell, strict=True))]
        cells.append([cyclic(f) for f in inside])
    return points, cells


def polycube_prism(voxels: set[tuple[int, int, int]]) -> tuple[np.ndarray, list]:
    """A x [0, 1] for a 3D polycube A (unit voxels): its boundary as unit cube cells."""
    vid: dict[tuple, int] = {}
    cells = []

    def cube(corner, axes):
        faces = []
        for k in axes:
            i, j = (a for a in axes if a != k)
            for side in (0, 1):
                base = np.array(corner)
                base[k] += side
                quad = []
                for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = base.copy()
                    p[i] += du
                    p[j] += dv
                    quad.append(vid.setdefault(tuple(p), len(vid)))
                faces.append(quad)
        cells.append(faces)

    for v in voxels:
        for w in (0, 1):
            cube((*v, w), (0, 1, 2))
        for k in range(3):
            for side in (0, 1):
                nb = list(v)
                nb[k] += 2 * side - 1
                if tuple(nb) not in voxels:
                    corner = list(v) + [0]
                    corner[k] += side
                    cube(corner, tuple(a for a in range(3) if a != k) + (3,))
    points = np.array(sorted(vid, key=vid.get), dtype=float)
    return points, cells


def check_outward(solid, inside, eps=1e-4) -> None:
    """Every tetrahedron has volume and its cross4 normal leaves the solid: just outside along
    it is outside, just inside against it is inside (closed-form inside test)."""
    p = solid.vertices[solid.cells]
    e = p[:, 1:] - p[:, :1]
    # cross4 by cofactors: X_i = det[e1; e2; e3; unit_i]
    x = np.stack([np.linalg.det(np.concatenate(
        [e, np.broadcast_to(np.eye(4)[i], (len(p), 1, 4))], axis=1)) for i in range(4)], axis=1)
    size = np.linalg.norm(x, axis=1)
    assert size.min() > 1e-9, "a tetrahedron with no 3-volume"
    n = x / size[:, None]
    centre = p.mean(axis=1)
    assert not inside(centre + eps * n).any(), "a normal points into the solid"
    assert inside(centre - eps * n).all(), "a normal has no solid behind it"


def four_volume(solid) -> float:
    """Divergence theorem, 4 V = sum |T| N . p0, as det[e1; e2; e3; p0] / 24."""
    p = solid.vertices[solid.cells]
    return float(np.linalg.det(np.concatenate([p[:, 1:] - p[:, :1], p[:, :1]], axis=1)).sum()
                 / 24)


def tilted_section(shape, slope, depth) -> tuple:
    """The section by w + slope . (x, y, z) = depth, and its volume factor |n| / n_w."""
    n = np.array([*slope, 1.0])
    length = np.linalg.norm(n)
    return slice_hyperplane(shape.meshes["solid"], n / length, depth / length), length


RING = {(i, j, 0) for i in range(3) for j in range(3)} - {(1, 1, 0)}


def in_ring_prism(q):
    cube = np.floor(q[:, :3]).astype(int)
    in_a = np.array([tuple(c) in RING for c in cube])
    return in_a & (q[:, :3] > 0).all(axis=1) & (q[:, 3] > 0) & (q[:, 3] < 1)


def test_prism_over_a_cube_ring_whose_centroid_is_in_the_hole():
    points, cells = polycube_prism(RING)
    shape = parse_off(stella_text(points, cells), "ring.off")
    solid = shape.meshes["solid"]
    assert not in_ring_prism(solid.vertices.mean(axis=0)[None])[0]  # not star-shaped about it
    check_outward(solid, in_ring_prism)
    assert four_volume(solid) == pytest.approx(len(RING), rel=1e-12)
    section, factor = tilted_section(shape, (0.0513, -0.0377, 0.0891), 0.5)
    assert_clean_closed_surface(section)
    assert enclosed_volume(section) == pytest.approx(len(RING) * factor, rel=1e-9)


def in_l_prism(q):
    return (in_polygon(L_SHAPE, q[:, 0], q[:, 1]) & (q[:, 2] > 0) & (q[:, 2] < 1)
            & (q[:, 3] > 0) & (q[:, 3] < 1))


def test_double_prism_over_an_l_shape_with_non_convex_cells_and_faces():
    points, cells = product_polytope([L_SHAPE, SEGMENT, SEGMENT])
    assert len(cells) == 10
    shape = parse_off(stella_text(points, cells, np.random.default_rng(3)), "l.off")
    solid = shape.meshes["solid"]
    check_outward(solid, in_l_prism)
    assert four_volume(solid) == pytest.approx(3.0, rel=1e-12)
    # the non-convex L faces are tiled, not over-covered, by their triangles
    p = shape.meshes["faces"].vertices[shape.meshes["faces"].cells]
    u, v = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    areas = 0.5 * np.sqrt(np.maximum(np.einsum("ij,ij->i", u, u) * np.einsum("ij,ij->i", v, v)
                                     - np.einsum("ij,ij->i", u, v) ** 2, 0))
    # 4 L faces, edge x segment rectangles (perimeter 8, twice, in two ways), 6 unit squares
    assert areas.sum() == pytest.approx(4 * 3 + 4 * 8 + 6, rel=1e-12)
    section, factor = tilted_section(shape, (0.0413, -0.0337, 0.0791), 0.5)
    assert_clean_closed_surface(section)
    assert enclosed_volume(section) == pytest.approx(3.0 * factor, rel=1e-9)


@pytest.mark.parametrize("depth, volume", [(0.37, 3 * 2), (1.41, 3 * 1)])
def test_duoprism_of_two_l_shapes(depth, volume):
    points, cells = product_polytope([L_SHAPE, L_SHAPE])
    shape = parse_off(stella_text(points, cells, np.random.default_rng(5)), "ll.off")
    solid = shape.meshes["solid"]

    def inside(q):
        return in_polygon(L_SHAPE, q[:, 0], q[:, 1]) & in_polygon(L_SHAPE, q[:, 2], q[:, 3])

    check_outward(solid, inside)
    assert four_volume(solid) == pytest.approx(9.0, rel=1e-12)
    # w = depth: L x (the L's chord at height depth: length 2 below 1, 1 above)
    section = slice_hyperplane(solid, [0, 0, 0, 1], depth)
    assert_clean_closed_surface(section)
    assert enclosed_volume(section) == pytest.approx(volume, rel=1e-9)


def box_cells(lo: float, hi: float) -> tuple[np.ndarray, list]:
    corners = np.array(list(itertools.product((lo, hi), repeat=4)))
    vid = {tuple(c): i for i, c in enumerate(corners)}
    cells = []
    for k, side in itertools.product(range(4), (lo, hi)):
        axes = [a for a in range(4) if a != k]
        faces = []
        for fixed, value in itertools.product(axes, (lo, hi)):
            i, j = (a for a in axes if a != fixed)
            quad = []
            for u, v in ((lo, lo), (hi, lo), (hi, hi), (lo, hi)):
                p = np.empty(4)
                p[k], p[fixed], p[i], p[j] = side, value, u, v
                quad.append(vid[tuple(p)])
            faces.append(quad)
        cells.append(faces)
    return corners, cells


def test_hollow_tesseract_inner_wall_faces_the_cavity(caplog):
    outer_pts, outer = box_cells(-2.0, 2.0)
    inner_pts, inner = box_cells(-1.0, 1.0)
    shift = len(outer_pts)
    cells = outer + [[[i + shift for i in f] for f in c] for c in inner]
    shape = parse_off(stella_text(np.vstack([outer_pts, inner_pts]), cells), "hollow.off")
    solid = shape.meshes["solid"]

    def inside(q):
        return (np.abs(q) < 2).all(axis=1) & ~(np.abs(q) <= 1).all(axis=1)

    check_outward(solid, inside)
    assert four_volume(solid) == pytest.approx(4.0**4 - 2.0**4, rel=1e-12)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    # the same tetrahedra, half of them turned over, through the public orienter
    scrambled = solid.cells.copy()
    turn = np.random.default_rng(2).random(len(scrambled)) < 0.5
    scrambled[turn, 1], scrambled[turn, 2] = solid.cells[turn, 2], solid.cells[turn, 1]
    oriented, report = orient_tetrahedra(solid.vertices, scrambled)
    assert (report.components, report.inner_components, report.problems) == (2, 1, [])
    check_outward(type(solid)(solid.vertices, oriented), inside)
    section, factor = tilted_section(shape, (0.031, 0.022, -0.017), 0.013)
    assert_clean_closed_surface(section)
    assert enclosed_volume(section) == pytest.approx((4.0**3 - 2.0**3) * factor, rel=1e-9)


def test_an_open_complex_is_oriented_and_warned_about(caplog):
    simplex = np.vstack([np.zeros(4), np.eye(4)])
    cells = [[list(t) for t in itertools.combinations([v for v in range(5) if v != omit], 3)]
             for omit in range(4)]  # the cell opposite vertex 4 is missing
    with caplog.at_level(logging.WARNING, logger="server.fourd.readers"):
        shape = parse_off(stella_text(simplex, cells), "open.off")
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert "open.off" in warnings[0].getMessage()
    assert "4 triangles bound only one tetrahedron" in warnings[0].getMessage()
    # what is there still faces away from the simplex
    check_outward(shape.meshes["solid"],
                  lambda q: (q > 0).all(axis=1) & (q.sum(axis=1) < 1))


def moebius_cone(n: int, twist: bool) -> np.ndarray:
    """Tetrahedra coning a strip of n quads (a Moebius band when twisted) to one apex."""
    tris = []
    for i in range(n):
        a, b = i, (i + 1) % n
        top, bottom = (a, b), (n + a, n + b)
        if twist and i == n - 1:
            bottom = (n + a, b)
            top = (a, n + b)
        tris += [(top[0], top[1], bottom[1]), (top[0], bottom[1], bottom[0])]
    apex = 2 * n
    return np.array([t + (apex,) for t in tris])


@pytest.mark.parametrize("twist", [False, True])
def test_a_non_orientable_complex_is_reported(twist):
    tets = moebius_cone(6, twist)
    verts = np.random.default_rng(1).normal(size=(13, 4))
    oriented, report = orient_tetrahedra(verts, tets)
    assert report.components == 1
    assert report.nonorientable_components == int(twist)
    assert report.open_triangles > 0
    assert np.array_equal(np.sort(oriented, axis=1), np.sort(tets, axis=1))
    # a shared facet is read oppositely by its two tetrahedra when its rotations to the smallest
    # vertex differ; a Moebius band cannot have that everywhere
    facets = oriented[:, [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]].reshape(-1, 3)
    readings: dict[frozenset, list[tuple]] = {}
    for f in facets.tolist():
        k = f.index(min(f))
        readings.setdefault(frozenset(f), []).append(tuple(f[k:] + f[:k]))
    shared = [r for r in readings.values() if len(r) == 2]
    same = sum(r[0] == r[1] for r in shared)
    assert (same > 0) == twist


def test_a_facet_of_three_tetrahedra_is_reported_and_the_rest_still_agrees():
    # three tetrahedra on facet (0 1 2): not a manifold there; the first also shares facet
    # (0 1 3) with a fourth, given the same reading of it, which orientation must undo
    tets = np.array([[0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 2, 5], [1, 0, 3, 6]])
    verts = np.random.default_rng(2).normal(size=(7, 4))
    oriented, report = orient_tetrahedra(verts, tets)
    assert report.nonmanifold_triangles == 1
    assert report.components == 3  # (A, D) by their manifold facet; B and C alone
    readings = []
    for t in oriented[[0, 3]].tolist():
        for f in ([t[1], t[2], t[3]], [t[0], t[3], t[2]], [t[0], t[1], t[3]], [t[0], t[2], t[1]]):
            if set(f) == {0, 1, 3}:
                k = f.index(0)
                readings.append(tuple(f[k:] + f[:k]))
    assert len(readings) == 2 and readings[0] != readings[1]


def test_a_cell_no_point_of_which_sees_all_its_faces_is_refused():
    points, cells = product_polytope([U_SHAPE, SEGMENT, SEGMENT])
    text = stella_text(points, cells)
    with pytest.raises(MeshFileError, match=r"u.off:\d+: cell \d+ is not star-shaped"):
        parse_off(text, "u.off")


def test_a_self_crossing_face_is_refused():
    bowtie = "4OFF\n4 1 0\n0 0 0 0\n1 1 0 0\n1 0 0 0\n0 1 0 0\n4 0 1 2 3\n"
    with pytest.raises(MeshFileError, match=r"b.off:7: face 0 is not a simple planar polygon"):
        parse_off(bowtie, "b.off")
