"""Stated geometric errors against measurement: mesh points (vertices, edge midpoints, cell
centroids, random barycentric points) are never farther from the exact object than the stated
bound, and the bound is not absurdly loose (within 10x of the worst measured point)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.fourd.shapes import build
from server.fourd.shapes._lattice import enclosing_radius
from server.fourd.shapes.expressions import compile_expression, parse_expression
from server.fourd.shapes.gaussian import FIELD_VARIABLES, build_gaussian, cell_cubes
from server.fourd.shapes.intervals import hessian_norm_bound
from server.fourd.shapes.registry import error_at
from server.fourd.shapes.steiner import second_derivative_bound

RNG_SEED = 7
LOOSE = 10.0


def mesh_points(mesh, per_cell: int = 6) -> np.ndarray:
    """Vertices, edge midpoints, centroids and random barycentric points of every cell."""
    c = mesh.vertices[mesh.cells]
    k = c.shape[1]
    rng = np.random.default_rng(RNG_SEED)
    w = rng.dirichlet(np.ones(k), size=(len(c), per_cell))
    random = np.einsum("tsk,tkd->tsd", w, c).reshape(-1, c.shape[2])
    mids = [(c[:, a] + c[:, b]) / 2 for a in range(k) for b in range(a + 1, k)]
    return np.concatenate([mesh.vertices, c.mean(axis=1), *mids, random])


def check(stated: float, measured: float) -> float:
    """Measured within the bound (rounding aside) and the bound within LOOSE of it."""
    assert measured <= stated * (1 + 1e-9) + 1e-12, (measured, stated)
    assert stated <= LOOSE * measured, (stated, measured)
    return stated / measured


# -- the simplex interpolation inequality the bounds rest on ---------------------------------

def test_enclosing_radius_closed_forms():
    tets = np.array([[[0, 0, 0], [1, 0, 0], [.5, -.5, -.5], [.5, .5, -.5]],  # BCC: sqrt(5)/4
                     [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]],  # Kuhn: sqrt(3)/2
                     [[0, 0, 0], [4, 0, 0], [2, .1, 0], [2, 0, .1]]])  # flat: half the long edge
    assert np.allclose(enclosing_radius(tets), [math.sqrt(5) / 4, math.sqrt(3) / 2, 2.0])
    tris = np.array([[[0, 0], [1, 0], [.5, .1]], [[0, 0], [1, 0], [0, 1]],
                     [[0, 0], [1, 0], [.5, math.sqrt(3) / 2]]])
    assert np.allclose(enclosing_radius(tris), [0.5, math.sqrt(0.5), 1 / math.sqrt(3)])


def test_enclosing_radius_holds_every_corner_and_is_smallest():
    rng = np.random.default_rng(3)
    for k in (3, 4):
        pts = rng.normal(size=(400, k, 4))
        r = enclosing_radius(pts)
        # no ball centred anywhere else is smaller: the farthest corner from random centres
        centres = pts.mean(axis=1)[:, None, :] + 0.3 * rng.normal(size=(400, 64, 4))
        reach = np.linalg.norm(pts[:, None, :, :] - centres[:, :, None, :], axis=3).max(axis=2)
        assert np.all(r <= reach.min(axis=1) + 1e-12)
        # and it is at least half the diameter (any enclosing ball is)
        diam = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=3).max(axis=(1, 2))
        assert np.all(r >= diam / 2 - 1e-12)


# -- graphs --------------------------------------------------------------------------------

@pytest.mark.parametrize("lattice", ["bcc", "kuhn"])
@pytest.mark.parametrize("n", [3, 8, 16])
def test_gaussian_bound_holds(n, lattice):
    shape = build_gaussian(n, lattice=lattice)
    assert shape.error_kind == "bound"
    p = mesh_points(shape.primary, per_cell=3)
    # the vertical gap |w - f(x, y, z)| is at least the 4D distance to the graph
    gap = np.abs(p[:, 3] - np.exp(-np.sum(p[:, :3] ** 2, axis=1))).max()
    check(shape.error, gap)


def test_gaussian_bound_on_another_extent_and_written_another_way():
    shape = build("gaussian", 10, extent=1.0)
    p = mesh_points(shape.primary, per_cell=3)
    check(shape.error, np.abs(p[:, 3] - np.exp(-np.sum(p[:, :3] ** 2, axis=1))).max())
    # the same field written another way is still recognised, and bound the same
    assert build("gaussian", 6, f="exp(-x**2 - y**2 - z**2)").error == build("gaussian", 6).error


USER_FIELDS = ["x*y + z^2", "sin(2*x)*cos(y)*exp(-z^2)", "1/(1 + x^2 + y^2 + z^2)",
               "sqrt(5 + x + y)", "tanh(x*y*z)", "exp(-(x*x + y*y + z*z))", "log(x^2 + 0.1)"]


@pytest.mark.parametrize("f", USER_FIELDS)
@pytest.mark.parametrize("n", [12, 24])
def test_a_user_field_is_bound_by_its_interval_hessian(f, n):
    shape = build("gaussian", n, f=f)
    assert shape.error_kind == "bound"
    p = mesh_points(shape.primary, per_cell=3)
    field = compile_expression(f, ("x", "y", "z"))
    check(shape.error, np.abs(p[:, 3] - field(p[:, 0], p[:, 1], p[:, 2])).max())


def test_a_user_field_on_kuhn_cells_is_bound_too():
    # Kuhn cells lie in one cube, BCC cells in two: the per-cube enclosures serve both
    f = "sin(2*x)*cos(y)*exp(-z^2)"
    shape = build_gaussian(12, f=f, lattice="kuhn")
    assert shape.error_kind == "bound"
    p = mesh_points(shape.primary, per_cell=3)
    field = compile_expression(f, ("x", "y", "z"))
    check(shape.error, np.abs(p[:, 3] - field(p[:, 0], p[:, 1], p[:, 2])).max())


@pytest.mark.parametrize("lattice", ["bcc", "kuhn"])
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_the_per_cube_bound_is_the_per_cell_bound(n, lattice):
    # cell by cell: M the larger of its cubes' enclosures, r its own enclosing radius
    f = "sin(2*x)*cos(y)*exp(-z^2) + x^3"
    shape = build_gaussian(n, f=f, lattice=lattice)
    axis = np.linspace(-2.0, 2.0, n + 1)
    xyz = shape.primary.vertices[shape.primary.cells][:, :, :3]
    first, last = cell_cubes(xyz, axis)
    lo, hi = np.meshgrid(axis[:-1], axis[:-1], axis[:-1], indexing="ij"), \
        np.meshgrid(axis[1:], axis[1:], axis[1:], indexing="ij")
    cube = hessian_norm_bound(parse_expression(f, FIELD_VARIABLES), FIELD_VARIABLES,
                              np.stack([g.ravel() for g in lo]),
                              np.stack([g.ravel() for g in hi])).reshape(n, n, n)
    ends = (first, last)
    m = np.max([cube[ends[i][:, 0], ends[j][:, 1], ends[k][:, 2]]
                for i in (0, 1) for j in (0, 1) for k in (0, 1)], axis=0)
    per_cell = float((0.5 * m * enclosing_radius(xyz) ** 2).max())
    assert shape.error == pytest.approx(per_cell, rel=1e-12)
    if lattice == "bcc":  # the registry's lattice: it states the error without the mesh
        assert error_at("gaussian", n, f=f) == shape.error


def test_a_user_field_bound_falls_as_the_square_of_the_step_and_tracks_the_closed_form():
    errors = [build("gaussian", n, f="sin(2*x)*cos(y)*exp(-z^2)").error for n in (8, 16, 32)]
    assert 3.0 < errors[0] / errors[1] and 3.0 < errors[1] / errors[2] < 5.0
    # the Gaussian written so that the closed form is not used: within 1.5x of it at n = 32
    ratio = build("gaussian", 32, f="exp(-(x*x + y*y + z*z))").error / \
        build("gaussian", 32).error
    assert 0.9 < ratio < 1.5


def test_a_field_with_a_kink_or_a_complex_value_stays_an_estimate():
    for f in ("abs(x) + y", "real(exp(i*x))"):
        shape = build("gaussian", 6, f=f)
        assert shape.error_kind == "estimate"
        assert math.isfinite(shape.error)


@pytest.mark.parametrize("n", [32, 65, 128])
def test_reciprocal_bound_holds(n):
    shape = build("complex", n)
    assert shape.error_kind == "bound"
    p = mesh_points(shape.primary, per_cell=8)
    z = p[:, 0] + 1j * p[:, 1]
    gap = np.abs(1 / z - (p[:, 2] + 1j * p[:, 3])).max()
    check(shape.error, gap)
    # and it respects the pole: the kept part never reaches inside |z| < 1/cut by much
    assert np.abs(z).min() > 0.2


def test_reciprocal_bound_falls_with_resolution():
    errors = [build("complex", n).error for n in (64, 128, 256)]
    assert errors[0] > errors[1] > errors[2]


def complex_gap(shape, f: str) -> float:
    """The largest gap |f(z) - w| over many points of the mesh."""
    p = mesh_points(shape.primary, per_cell=8)
    z = p[:, 0] + 1j * p[:, 1]
    return float(np.abs(compile_expression(f, ("z",))(z) - (p[:, 2] + 1j * p[:, 3])).max())


@pytest.mark.parametrize(("f", "n"), [("sin(z)", 64), ("z^3 - z", 64), ("log(z + 3)", 64),
                                      ("2/z", 256), ("tan(z)", 256), ("1.0/z", 256)])
def test_a_user_function_is_bound_by_its_interval_derivatives(f, n):
    # poles inside the domain (2/z, tan z, 1.0/z: the closed form not used), cut at |f| = 4
    shape = build("complex", n, f=f)
    assert shape.error_kind == "bound"
    check(shape.error, complex_gap(shape, f))


def test_a_user_function_near_its_poles_is_bound_at_a_fine_enough_grid():
    shape = build("complex", 384, f="1/(z^2 + 1)")  # poles at +-i, the cut circles around them
    assert shape.error_kind == "bound"
    assert complex_gap(shape, "1/(z^2 + 1)") <= shape.error
    # where a grid is too coarse for the enclosures near a pole, the estimate says so
    assert build("complex", 32, f="1/(z^2 + 1)").error_kind == "estimate"


def test_a_function_not_holomorphic_or_cut_at_the_domain_edge_stays_an_estimate():
    for f in ("conj(z)", "abs(z) + z", "z^2"):  # |z^2| = 4 meets the edge of [-2, 2]^2
        shape = build("complex", 32, f=f)
        assert shape.error_kind == "estimate"
        assert math.isfinite(shape.error)


# -- the superquadric ----------------------------------------------------------------------

def superquadric_distance(q: np.ndarray, g: float, r: float, steps: int = 40) -> np.ndarray:
    """Distance from points inside the superquadric to it, from above: the nearest of the
    boundary points visited by s <- ray projection of (q + |q - s| n(s)), n the unit normal.
    Every visited s lies on the surface, so the result is never below the true distance."""
    def onto(p):
        f = np.sum(np.abs(p) ** g, axis=1, keepdims=True)
        return p * (r / f) ** (1.0 / g)

    s = onto(q)
    best = np.linalg.norm(s - q, axis=1)
    for _ in range(steps):
        grad = np.sign(s) * np.abs(s) ** (g - 1)
        n = grad / np.linalg.norm(grad, axis=1, keepdims=True)
        s = onto(q + best[:, None] * n)
        best = np.minimum(best, np.linalg.norm(s - q, axis=1))
    return best


@pytest.mark.parametrize(("g", "n"), [(1.5, 4), (2.0, 6), (4.0, 3), (4.0, 8), (10.0, 6)])
def test_superquadric_bound_holds(g, n):
    shape = build("superquadric", n, g=g)
    assert shape.error_kind == "bound"
    p = mesh_points(shape.primary, per_cell=2)
    # mesh points are inside the convex body, so the distance is to its boundary
    assert np.all(np.sum(np.abs(p) ** g, axis=1) <= 1 + 1e-9)
    check(shape.error, superquadric_distance(p, g, 1.0).max())


def test_superquadric_cross_polytope_is_exact():
    shape = build("superquadric", 4, g=1.0)
    assert shape.error < 1e-12
    assert np.all(np.abs(np.abs(mesh_points(shape.primary)).sum(axis=1) - 1) < 1e-12)


def test_superquadric_level_r():
    shape = build("superquadric", 5, g=3.0, r=2.0)
    p = mesh_points(shape.primary, per_cell=2)
    check(shape.error, superquadric_distance(p, 3.0, 2.0).max())


# -- tubes ---------------------------------------------------------------------------------

def test_steiner_second_derivative_bound_against_finite_differences():
    from server.fourd.shapes.steiner import steiner_point

    rng = np.random.default_rng(5)
    u, v, th = (rng.uniform(0, b, 20000) for b in (math.pi, math.pi, 2 * math.pi))
    h, e = np.stack([np.cos(th), np.sin(th)], axis=1), 1e-4

    def at(t):
        return steiner_point(u + t * h[:, 0], v + t * h[:, 1], 2.0)

    second = np.linalg.norm((at(e) - 2 * at(0) + at(-e)) / e**2, axis=1)
    assert np.all(second <= second_derivative_bound(u, u, v, v, 2.0) * (1 + 1e-5))


def parametric_gap(shape, point) -> float:
    """Largest |X(sum l_i p_i) - sum l_i X(p_i)| over the bare surface's triangles whose corner
    parameters are one grid cell (seam and pole triangles of the welded mesh are skipped: their
    corners' stored parameters are another copy's)."""
    mesh = shape.surface
    uv = np.stack([mesh.scalars["u"], mesh.scalars["v"]], axis=1)[mesh.cells]
    span = np.ptp(uv, axis=1).max(axis=1)
    ok = span < 1.5 * np.min(np.where(span > 0, span, np.inf))
    cells = mesh.cells[ok]
    rng = np.random.default_rng(RNG_SEED)
    w = np.concatenate([rng.dirichlet(np.ones(3), size=8), np.eye(3)[[0, 1, 2]] * 0.5
                        + np.eye(3)[[1, 2, 0]] * 0.5, np.full((1, 3), 1 / 3)])
    lin = np.einsum("sk,tkd->tsd", w, mesh.vertices[cells]).reshape(-1, 4)
    par = np.einsum("sk,tkd->tsd", w, uv[ok]).reshape(-1, 2)
    return float(np.linalg.norm(point(par[:, 0], par[:, 1]) - lin, axis=1).max())


@pytest.mark.parametrize("n", [6, 16, 40])
def test_flat_torus_surface_bound(n):
    shape = build("flat-torus", n, r1=1.0, r2=0.5, radius=0)
    assert shape.error_kind == "bound"
    # every surface point's distance: the two circles' radial gaps, in closed form
    p = mesh_points(shape.surface)
    gap = np.hypot(np.hypot(p[:, 0], p[:, 1]) - 1.0, np.hypot(p[:, 2], p[:, 3]) - 0.5).max()
    check(shape.error, gap)


@pytest.mark.parametrize("n", [8, 24, 48])
def test_steiner_surface_bound(n):
    from server.fourd.shapes.steiner import steiner_point

    shape = build("steiner", n, radius=0)
    assert shape.error_kind == "bound"
    check(shape.error, parametric_gap(shape, steiner_point))


@pytest.mark.parametrize(("n", "params"), [(12, {"radius": 0.1}), (32, {"radius": 0.05}),
                                           (8, {"radius": 0.3, "segments": 6}),
                                           (24, {"r1": 1.0, "r2": 0.5, "radius": 0.1}),
                                           (10, {"r1": 2.0, "r2": 0.3, "radius": 0.05,
                                                 "segments": 3})])
def test_flat_torus_tube_bound(n, params):
    shape = build("flat-torus", n, **params)
    assert shape.error_kind == "bound"
    a, b, r = shape.params["r1"], shape.params["r2"], shape.params["radius"]
    p = mesh_points(shape.primary, per_cell=2)
    # distance to the tube = |distance to the torus - radius| (radius below the reach)
    d = np.hypot(np.hypot(p[:, 0], p[:, 1]) - a, np.hypot(p[:, 2], p[:, 3]) - b)
    assert check(shape.error, np.abs(d - r).max()) < 2.0
    assert error_at("flat-torus", n, **params) == shape.error


@pytest.mark.parametrize(("a", "b", "radius", "segments"), [(1.0, 1.0, 0.1, 8),
                                                        (0.4, 1.0, 0.35, 8),
                                                        (1.0, 0.3, 0.25, 6)])
def test_flat_torus_bound_covers_every_circle_phase(a, b, radius, segments):
    from server.fourd.shapes.flat_torus import _box_bound, flat_torus_error

    # a cell's circle phases can start anywhere (the transported frame's angle): the stated
    # bound is at least the bound of the box at each of many starting phases, one at a time
    n, dt = 16, 2 * math.pi / segments
    box = np.array([2 * math.pi / n, 2 * math.pi / n, dt])
    per_phase = [float(_box_bound(a, b, radius, box, np.array([t]), np.array([t + dt]))[0])
                 for t in np.random.default_rng(2).uniform(0, 2 * math.pi, 300)]
    stated = flat_torus_error(n, a, b, radius, segments)
    assert max(per_phase) <= stated <= 1.2 * max(per_phase)


def test_flat_torus_tube_bound_checks_the_built_tube():
    from server.fourd.shapes.flat_torus import flat_torus_error, tube_parameter_extents

    shape = build("flat-torus", 12, radius=0.2, segments=8)
    solid = shape.primary
    extents, off = tube_parameter_extents(solid, 1.0, 1.0, 0.2)
    assert np.allclose(extents, [math.pi / 6, math.pi / 6, math.pi / 4]) and off < 1e-14
    assert shape.error == flat_torus_error(12, 1.0, 1.0, 0.2, 8)
    # one circle turned by half a step (as a frame that drifted would): its cells span more
    # phase and the check sees it
    u, v = solid.scalars["u"][:8], solid.scalars["v"][:8]
    n8 = solid.normals[:8]  # cos t n1 + sin t n2 (n1, n2: the circles' radial directions)
    t = np.arctan2(n8[:, 2] * np.cos(v) + n8[:, 3] * np.sin(v),
                   n8[:, 0] * np.cos(u) + n8[:, 1] * np.sin(u)) + math.pi / 8
    normal = np.stack([np.cos(t) * np.cos(u), np.cos(t) * np.sin(u), np.sin(t) * np.cos(v),
                       np.sin(t) * np.sin(v)], axis=1)
    vertices, normals = solid.vertices.copy(), solid.normals.copy()
    vertices[:8] += 0.2 * (normal - normals[:8])
    normals[:8] = normal
    turned = type(solid)(vertices, solid.cells, solid.scalars, normals=normals)
    extents, off = tube_parameter_extents(turned, 1.0, 1.0, 0.2)
    assert extents[2] == pytest.approx(math.pi / 4 + math.pi / 8) and off < 1e-14
    # a vertex off the tube is measured too
    vertices[0, 0] += 1e-3
    moved = type(solid)(vertices, solid.cells, solid.scalars, normals=normals)
    assert tube_parameter_extents(moved, 1.0, 1.0, 0.2)[1] == pytest.approx(1e-3)


@pytest.mark.parametrize("n", [4, 8, 32])
def test_knotted_sphere_surface_bound(n):
    from server.fourd.shapes.knotted_sphere import knot_arc

    def point(s, t):
        a, b, h = np.moveaxis(knot_arc(s), -1, 0)
        return 0.25 * np.stack([a, b, h * np.cos(t), h * np.sin(t)], axis=-1)

    shape = build("knotted-sphere", n, radius=0)
    assert shape.error_kind == "bound"
    check(shape.error, parametric_gap(shape, point))


def test_the_knotted_arc_grid_has_nodes_on_its_joints():
    from server.fourd.mesh import GeometryError
    from server.fourd.shapes.knotted_sphere import (
        _S_KNOT,
        _S_LEG,
        arc_nodes,
        knot_arc,
        knotted_surface_bound,
    )

    for count in (16, 17, 33, 128):
        nodes = arc_nodes(count)
        assert len(nodes) == count + 1 and np.all(np.diff(nodes) > 0)
        assert nodes[0] == 0.0 and nodes[-1] == 1.0
        for joint in (_S_LEG, _S_KNOT, 1 - _S_KNOT, 1 - _S_LEG):
            assert joint in nodes
    # a grid that crosses a joint has no bound
    with pytest.raises(GeometryError, match="joints"):
        knotted_surface_bound(np.linspace(0.0, 1.0, 33), 8, 0.25)
    # steps along the arc about even once each piece has a few (by the pieces' lengths)
    points = knot_arc(arc_nodes(256))
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps.max() < 1.6 * steps.min()


def test_the_knotted_arc_is_continuous_with_one_tangent_at_its_joints():
    from server.fourd.shapes.knotted_sphere import _S_KNOT, _S_LEG, knot_arc, knot_arc_tangent

    s = np.linspace(0.0, 1.0, 200001)
    p = knot_arc(s)
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() < 1e-3
    assert np.allclose(p[[0, -1], 2], 0.0) and p[:, 2].min() >= 0.0
    # the legs stand straight up on the plane (the spun surface is flat at its poles)
    for end in (0.0, 1.0):
        t = knot_arc_tangent(np.array([end]))[0]
        assert np.allclose(t[:2], 0.0) and abs(t[2]) > 0
    for joint in (_S_LEG, _S_KNOT, 1 - _S_KNOT, 1 - _S_LEG):
        before, after = knot_arc_tangent(np.array([joint - 1e-9, joint + 1e-9]))
        cos = before @ after / np.linalg.norm(before) / np.linalg.norm(after)
        assert cos > 1 - 1e-12
        assert np.linalg.norm(knot_arc(np.array([joint + 1e-9])) -
                              knot_arc(np.array([joint - 1e-9]))) < 1e-7
    # the analytic tangent against central differences inside the pieces
    inside = np.linspace(0.2, 0.8, 1001)
    h = 1e-6
    fd = (knot_arc(inside + h) - knot_arc(inside - h)) / (2 * h)
    assert np.allclose(knot_arc_tangent(inside), fd, rtol=1e-6, atol=1e-6)


def test_the_knotted_sphere_tube_sits_on_the_exact_tube():
    from scipy.spatial import cKDTree

    from server.fourd.shapes.knotted_sphere import knot_arc

    # the distance of a point to the spun surface is that of (a, b, |(z, w)|) to the arc
    arc = cKDTree(knot_arc(np.linspace(0.0, 1.0, 400001)))
    shape = build("knotted-sphere", 16, radius=0.04, segments=8)
    v = shape.primary.vertices[:8 * len(shape.surface.vertices)]  # the circles' samples
    d = arc.query(np.stack([v[:, 0], v[:, 1], np.hypot(v[:, 2], v[:, 3])], axis=1) / 0.25)[0]
    assert np.abs(0.25 * d - 0.04).max() < 1e-5  # within the arc's sampling


def test_the_steiner_and_knotted_sphere_tubes_stay_estimates():
    assert build("steiner", 8).error_kind == "estimate"  # the tube's total
    assert build("knotted-sphere", 8).error_kind == "estimate"
