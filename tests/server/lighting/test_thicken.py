"""Thickening (Table 1, Eq. 7): circles on surfaces, spheres on curves, 3-spheres on points."""

import numpy as np
import pytest

from server.fourd.lighting import LightingParams, light_4d
from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.normals import cell_adjacency, cell_normals
from server.fourd.shapes.hypersphere import sphere3_mesh
from server.fourd.thicken import (
    normal_frames,
    split_prisms,
    thicken,
    thicken_curve,
    thicken_points,
    thicken_surface,
)

from .surfaces import flat_torus, steiner, steiner_tangents

K = 10  # circle samples


def base_points(base: Mesh4, per: int) -> np.ndarray:
    return np.repeat(base.vertices, per, axis=0)


def closed_manifold(cells: np.ndarray) -> bool:
    """Every face of every cell is shared by exactly two cells."""
    a, _, _ = cell_adjacency(cells)
    return 2 * len(a) == cells.shape[0] * cells.shape[1]


@pytest.mark.parametrize("analytic", [True, False])
def test_thickened_flat_torus_normals_are_orthogonal_to_both_tangents(analytic):
    mesh, tangents = flat_torus(16)
    thick = thicken_surface(mesh, 0.1, K, tangents=tangents if analytic else None)
    n = thick.normals.reshape(-1, K, 4)
    for t in (tangents[:, 0], tangents[:, 1]):
        assert np.abs(np.einsum("nsk,nk->ns", n, t)).max() < 1e-12
    assert np.allclose(np.linalg.norm(thick.normals, axis=1), 1.0, atol=1e-12)
    # Eq. 7: X = x + r n exactly.
    assert np.allclose(thick.vertices - base_points(mesh, K), 0.1 * thick.normals,
                       atol=1e-12)
    # The torus's normal bundle is flat: frames carry over without a seam and the tube is closed.
    assert closed_manifold(thick.cells)
    assert thick.kind == "tetrahedra" and set(thick.scalars) == {"u", "v", "theta"}


def test_thickened_tube_encloses_the_expected_volume():
    # Tube of radius r around the flat torus (area 2 pi^2): 3-volume = area x 2 pi r (to O(r^2)).
    mesh, tangents = flat_torus(24)
    r = 0.02
    thick = thicken_surface(mesh, r, 16, tangents=tangents)
    volume3 = np.linalg.norm(cell_normals(thick.vertices, thick.cells), axis=1).sum() / 6
    assert volume3 == pytest.approx(2 * np.pi**2 * 2 * np.pi * r, rel=0.03)


@pytest.mark.parametrize("analytic", [True, False])
def test_thickening_at_the_steiner_surface_singular_points_gives_finite_unit_normals(analytic):
    mesh, tangents = steiner(24)
    u, v = mesh.scalars["u"], mesh.scalars["v"]
    singular = np.isclose(v, np.pi / 2)  # the whole row collapses to the origin, P = 0 there
    assert np.abs(mesh.vertices[singular]).max() < 1e-15
    assert np.linalg.norm(tangents[singular, 0], axis=1).max() < 1e-15
    thick = thicken_surface(mesh, 0.05, K, tangents=tangents if analytic else None)
    # ring vertices first (vertex i, sample s at i K + s), then any closing the tube's twists
    n = thick.normals[: K * len(mesh.vertices)].reshape(-1, K, 4)
    assert np.all(np.isfinite(thick.vertices)) and np.all(np.isfinite(thick.normals))
    assert np.allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-12)
    # At the origin the surface's tangent plane is (z, w): the circles lie in the (x, y) plane.
    assert np.abs(n[singular][..., 2:]).max() < 0.15
    regular = ~singular & (np.abs(np.cos(v)) > 0.2)
    if analytic:
        for t in (tangents[regular, 0], tangents[regular, 1]):
            t = t / np.linalg.norm(t, axis=1, keepdims=True)
            assert np.abs(np.einsum("nsk,nk->ns", n[regular], t)).max() < 1e-12
    lit = light_4d(thick, np.array([0, 0, 0, 4.0]), LightingParams(light_pos=(1, 1, 1, 2)))
    assert np.all(np.isfinite(lit)) and lit.max() > 0.5
    assert u.size * K <= len(thick.vertices)
    assert np.allclose(np.linalg.norm(thick.normals, axis=1), 1.0, atol=1e-12)


def test_vertex_without_usable_triangles_takes_the_normal_plane_of_its_neighbours():
    mesh, tangents = flat_torus(12)
    n = len(mesh.vertices)
    # An extra vertex on top of vertex 0, in no triangle but a zero-area one (0, extra, 1).
    verts = np.concatenate([mesh.vertices, mesh.vertices[:1]])
    cells = np.concatenate([mesh.cells, [[0, n, 1]]])
    frames = normal_frames(verts, cells)
    assert np.all(np.isfinite(frames))
    gram = np.einsum("nik,njk->nij", frames, frames)
    assert np.allclose(gram, np.eye(2), atol=1e-12)
    # Its plane is the mean of those of vertices 0 and 1: nearly orthogonal to 0's tangents.
    assert np.abs(frames[n] @ tangents[0].T).max() < 0.2


def test_thickened_curve_and_points():
    t = 2 * np.pi * np.arange(40) / 40
    circle = np.stack([np.cos(t), np.sin(t), 0 * t, 0 * t], 1)
    curve = Mesh4(circle, np.stack([np.arange(40), (np.arange(40) + 1) % 40], 1))
    tube = thicken_curve(curve, 0.1, subdivisions=1)
    n = tube.normals.reshape(40, -1, 4)
    tangent = np.stack([-np.sin(t), np.cos(t), 0 * t, 0 * t], 1)
    assert np.abs(np.einsum("nsk,nk->ns", n, tangent)).max() < 0.05
    assert np.allclose(np.linalg.norm(tube.normals, axis=1), 1.0)
    assert np.allclose(tube.vertices - np.repeat(circle, n.shape[1], 0), 0.1 * tube.normals)
    assert tube.kind == "tetrahedra"

    pts = Mesh4(np.array([[0, 0, 0, 0], [3, 0, 0, 0.0]]), [[0], [1]], {"id": np.array([0, 1.0])})
    balls = thicken_points(pts, 0.5, resolution=2)
    offsets = balls.vertices - np.repeat(pts.vertices, len(balls.vertices) // 2, 0)
    assert np.allclose(offsets, 0.5 * balls.normals)
    assert closed_manifold(balls.cells)
    assert thicken(pts, 0.5).kind == "tetrahedra" and thicken(balls, 1.0) is balls


def test_3sphere_mesh_is_closed_and_on_the_sphere():
    verts, tets = sphere3_mesh(3)
    assert np.allclose(np.linalg.norm(verts, axis=1), 1.0)
    assert closed_manifold(tets) and len(tets) == 48 * 27


def test_prism_split_agrees_across_shared_quads():
    # Two prisms sharing the quad (1, 2, 5, 4), listed in different orders.
    tets = split_prisms(np.array([[0, 1, 2, 3, 4, 5], [2, 1, 6, 5, 4, 7]]))
    assert tets.shape == (6, 4)
    quad = {1, 2, 4, 5}

    def quad_triangles(prism_tets):
        return {tuple(sorted(f)) for t in prism_tets for f in
                (t[[0, 1, 2]], t[[0, 1, 3]], t[[0, 2, 3]], t[[1, 2, 3]]) if set(f) <= quad}

    first, second = quad_triangles(tets[:3]), quad_triangles(tets[3:])
    assert first == second and len(first) == 2
    # The cut goes through the smallest id of the quad.
    assert all(1 in tri for tri in first)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda m: thicken_surface(m, 0.0), "radius"),
        (lambda m: thicken_surface(m, float("nan")), "radius"),
        (lambda m: thicken_surface(m, 0.1, segments=2), "segments"),
        (lambda m: thicken_curve(m, 0.1), "segments"),
        (lambda m: thicken_surface(m, 0.1, tangents=np.zeros((3, 2, 4))), "tangents"),
    ],
)
def test_bad_thickening_input_is_refused(call, message):
    mesh, _ = flat_torus(6)
    with pytest.raises(GeometryError, match=message):
        call(mesh)


def test_default_radius_scales_with_the_object():
    mesh, _ = flat_torus(8)
    big = Mesh4(mesh.vertices * 10.0, mesh.cells)
    from server.fourd.thicken import default_radius

    assert default_radius(big) == pytest.approx(10 * default_radius(mesh))
    thick = thicken(big)
    offsets = np.linalg.norm(thick.vertices - np.repeat(big.vertices, 12, 0), axis=1)
    assert np.allclose(offsets, default_radius(big))


@pytest.mark.parametrize("name", ["steiner", "flat-torus", "knotted-sphere"])
def test_registry_surfaces_thicken_into_closed_lightable_tubes(name):
    registry = pytest.importorskip("server.fourd.shapes.registry")
    if name not in registry.names():
        pytest.skip(f"{name} is not registered yet")
    surface = registry.build(name, 24, radius=0).primary
    thick = thicken(surface, 0.05, segments=8)
    assert np.all(np.isfinite(thick.normals))
    assert np.allclose(np.linalg.norm(thick.normals, axis=1), 1.0, atol=1e-12)
    a, _, _ = cell_adjacency(thick.cells)
    open_faces = thick.cells.shape[0] * 4 - 2 * len(a)
    # Twists of the rounded circle maps (the Steiner surface's seam) are filled: no crack.
    assert open_faces == 0


def test_closed_knotted_curve_tube_has_no_seam_twist():
    # A trefoil with a w wobble: parallel transport around it does not close up (holonomy),
    # which must be spread over the loop rather than twist one segment of the tube.
    n = 160
    t = 2 * np.pi * np.arange(n) / n
    pts = np.stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t),
                    -np.sin(3 * t), 0.3 * np.cos(t)], 1)
    curve = Mesh4(pts, np.stack([np.arange(n), (np.arange(n) + 1) % n], 1))
    tube = thicken_curve(curve, 0.1, subdivisions=1)
    normals = tube.normals.reshape(n, -1, 4)
    step = np.einsum("isk,isk->is", normals, np.roll(normals, -1, axis=0))
    assert np.degrees(np.arccos(np.clip(step.min(), -1, 1))) < 10.0
    assert closed_manifold(tube.cells)


def test_registry_steiner_with_analytic_tangents_at_its_welded_pole():
    registry = pytest.importorskip("server.fourd.shapes.registry")
    if "steiner" not in registry.names():
        pytest.skip("steiner is not registered yet")
    surface = registry.build("steiner", 24, radius=0).primary
    u, v = surface.scalars["u"], surface.scalars["v"]
    tangents = steiner_tangents(u, v)
    thick = thicken_surface(surface, 0.05, K, tangents=tangents)
    n = thick.normals[: K * len(surface.vertices)].reshape(-1, K, 4)
    pole = np.linalg.norm(surface.vertices, axis=1) < 1e-12
    assert pole.sum() == 1 and np.linalg.norm(tangents[pole, 0]) < 1e-12
    assert np.all(np.isfinite(n)) and np.allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-12)
    # Welded, the pole sees the whole disk around it: its circle lies in the (x, y) plane.
    assert np.abs(n[pole][..., 2:]).max() < 0.05
    regular = ~pole
    for t in (tangents[regular, 0], tangents[regular, 1]):
        t = t / np.linalg.norm(t, axis=1, keepdims=True)
        assert np.abs(np.einsum("nsk,nk->ns", n[regular], t)).max() < 1e-12


def test_fully_degenerate_surface_still_thickens_without_nan():
    # Every triangle has zero area: no tangent plane anywhere, a default normal plane is used.
    mesh = Mesh4(np.zeros((4, 4)), [[0, 1, 2], [1, 2, 3]])
    thick = thicken_surface(mesh, 0.1, 6)
    assert np.all(np.isfinite(thick.vertices)) and np.all(np.isfinite(thick.normals))
    assert np.allclose(np.linalg.norm(thick.normals, axis=1), 1.0)
