"""The objects of both papers against their closed forms."""

import math

import numpy as np
import pytest

from server.fourd import GeometryError
from server.fourd.shapes import build
from server.fourd.shapes.expressions import compile_expression
from server.fourd.slicing import slice_hyperplane
from tests.server.fourd.checks import assert_clean_closed_surface, enclosed_volume


def edge_counts(cells: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


def euler(mesh) -> int:
    return len(mesh.vertices) - len(edge_counts(mesh.cells)) + len(mesh.cells)


@pytest.mark.parametrize("c", [0.3, 0.5, 0.85])
def test_gaussian_slices_are_spheres_of_radius_sqrt_minus_log_c(c):
    shape = build("gaussian", 24)
    m = slice_hyperplane(shape.primary, [0, 0, 0, 1], c)
    assert_clean_closed_surface(m)
    assert enclosed_volume(m) > 0  # wound outward around f > c
    rho = np.linalg.norm(m.vertices, axis=1)
    err = shape.error
    # at a section vertex the mesh value is c, so the true value is within the error of c
    lo, hi = math.sqrt(-math.log(min(c + err, 1.0))), math.sqrt(-math.log(c - err))
    assert np.all(rho >= lo - 1e-12) and np.all(rho <= hi + 1e-12)
    assert abs(rho.mean() - math.sqrt(-math.log(c))) < 0.01
    assert np.allclose(m.scalars["value"], c)


def test_gaussian_error_estimate_shrinks_with_h_squared():
    e1, e2 = build("gaussian", 8).error, build("gaussian", 16).error
    assert 3 < e1 / e2 < 5


def test_complex_graph_of_1_over_z_is_cut_at_the_bound_and_finite():
    shape = build("complex", 40, cut=3.0)
    m = shape.primary
    v = m.vertices
    assert np.all(np.isfinite(v))
    f = 1 / (v[:, 0] + 1j * v[:, 1])
    assert np.allclose(v[:, 2], f.real) and np.allclose(v[:, 3], f.imag)
    mod = np.abs(f)
    assert mod.max() <= 3.0 * (1 + 1e-9)
    # the cut boundary is the circle |z| = 1/3: its boundary edges lie on it
    counts = {}
    for a, b in np.sort(np.concatenate([m.cells[:, [0, 1]], m.cells[:, [1, 2]],
                                        m.cells[:, [2, 0]]]), axis=1):
        counts[(a, b)] = counts.get((a, b), 0) + 1
    boundary = np.array([k for k, n in counts.items() if n == 1]).ravel()
    inner = np.hypot(v[boundary, 0], v[boundary, 1]) < 1.0
    assert inner.any() and np.allclose(mod[boundary][inner], 3.0, rtol=1e-9)


def test_complex_other_functions_and_bad_formulas():
    m = build("complex", 8, f="z^2").primary
    z = m.vertices[:, 0] + 1j * m.vertices[:, 1]
    assert np.allclose(m.vertices[:, 2] + 1j * m.vertices[:, 3], z**2)
    for bad in ("__import__('os')", "z.real", "foo(z)", "1/", "lambda: 1"):
        with pytest.raises(GeometryError):
            build("complex", 4, f=bad)
    assert compile_expression("exp(-(x^2))", ("x",))(np.array([0.0]))[0] == 1.0


def test_steiner_surface_is_a_closed_projective_plane_on_its_equations():
    m = build("steiner", 32, radius=0).primary
    assert np.all(edge_counts(m.cells) == 2) and euler(m) == 1
    x, y, z, w = m.vertices.T
    a = np.sqrt(x**2 + 4 * y**2)  # cos^2 v
    assert np.allclose(z**2 - w**2, x * (1 - a), atol=1e-12)
    assert np.allclose(z * w, y * (1 - a), atol=1e-12)
    assert np.allclose(z**2 + w**2, a * (1 - a), atol=1e-12)
    assert {"u", "v"} <= set(m.scalars)


def test_flat_torus_is_closed_and_its_slices_are_two_circles():
    shape = build("flat-torus", 64, r1=1.0, r2=1.0, radius=0)
    m = shape.primary
    assert np.all(edge_counts(m.cells) == 2) and euler(m) == 0
    assert np.allclose(np.hypot(m.vertices[:, 0], m.vertices[:, 1]), 1)
    assert np.allclose(np.hypot(m.vertices[:, 2], m.vertices[:, 3]), 1)
    s = slice_hyperplane(m, [0, 0, 0, 1], 0.5)
    assert s.cell_size == 2
    p = s.vertices
    assert np.allclose(np.abs(p[:, 2]), math.sqrt(0.75), atol=shape.error)
    seg = p[s.cells]
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum()
    assert length == pytest.approx(4 * math.pi, rel=2e-3)


def test_knotted_sphere_is_a_closed_sphere_and_its_section_one_loop():
    m = build("knotted-sphere", 24, radius=0).primary
    assert np.all(edge_counts(m.cells) == 2) and euler(m) == 2
    s = slice_hyperplane(m, [0, 0, 0, 1], 0.0)
    degree = np.bincount(s.cells.ravel(), minlength=len(s.vertices))
    assert np.all(degree == 2)
    # one connected loop: walking from vertex 0 visits every vertex
    nbrs = {i: [] for i in range(len(s.vertices))}
    for a, b in s.cells:
        nbrs[a].append(b)
        nbrs[b].append(a)
    seen, prev, cur = {0}, -1, 0
    while True:
        nxt = nbrs[cur][0] if nbrs[cur][0] != prev else nbrs[cur][1]
        if nxt == 0:
            break
        seen.add(nxt)
        prev, cur = cur, nxt
    assert len(seen) == len(s.vertices)


def ellipsoid_total() -> float:
    radii = [(0.25, 0.45, 0.18), (0.15, 0.15, 0.15), (0.07, 0.28, 0.07), (0.07, 0.28, 0.07),
             (0.08, 0.30, 0.08), (0.08, 0.30, 0.08)]
    return sum(4 / 3 * math.pi * a * b * c for a, b, c in radii)


def test_timeseries_slices_are_the_closed_figure_with_constant_volume():
    shape = build("timeseries", 6, frames=9)
    volumes = []
    for t in (-0.99, -0.4, 0.1, 0.77):
        m = slice_hyperplane(shape.primary, [0, 0, 0, 1], t)
        assert_clean_closed_surface(m)
        volumes.append(enclosed_volume(m))
    # rigid parts: about the same volume at every time (linear motion between frames shrinks
    # a turning limb a little), close to the six ellipsoids
    assert np.ptp(volumes) < 0.02 * np.mean(volumes)
    assert np.mean(volumes) == pytest.approx(ellipsoid_total(), rel=0.05)  # inscribed polyhedra


def test_timeseries_from_obj_files(tmp_path):
    tet = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    faces = "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    for i, dx in enumerate((0.0, 1.0, 3.0)):
        lines = "".join(f"v {x + dx} {y} {z}\n" for x, y, z in tet)
        (tmp_path / f"frame{i}.obj").write_text(lines + faces)
    shape = build("timeseries", files=str(tmp_path / "frame*.obj"), duration=2.0)
    m = slice_hyperplane(shape.primary, [0, 0, 0, 1], -0.5)  # halfway between frames 0 and 1
    assert_clean_closed_surface(m)
    assert enclosed_volume(m) == pytest.approx(1 / 6)
    assert m.vertices[:, 0].min() == pytest.approx(0.5)
    (tmp_path / "frame9.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(GeometryError, match="frame9.obj"):
        build("timeseries", files=str(tmp_path / "frame*.obj"))
