"""The registry's surfaces come thickened (Hanson & Heng Eq. 7): tubes of a given radius."""

import math

import numpy as np
import pytest

from server.fourd.lighting import LightingParams, light_mesh4
from server.fourd.normals import cell_adjacency
from server.fourd.projection import project
from server.fourd.shapes import build, build_for_error, error_at
from server.fourd.slicing import slice_hyperplane
from server.fourd.transforms import cross4
from server.fourd.view import View4

TUBES = ["steiner", "flat-torus", "knotted-sphere"]


def open_faces(cells: np.ndarray) -> int:
    a, _, _ = cell_adjacency(cells)
    return cells.size - 2 * len(a)


@pytest.mark.parametrize("name", TUBES)
def test_tubes_by_default_with_exact_normals_at_the_radius(name):
    shape = build(name, 12, radius=0.07, segments=10)
    solid = shape.meshes["solid"]
    surface = shape.surface
    assert list(shape.meshes) == ["solid"] and solid.kind == "tetrahedra"
    assert surface is not None and surface.kind == "triangles"
    ring = 10 * len(surface.vertices)  # vertex i, sample s at 10 i + s; then twist closers
    assert len(solid.vertices) >= ring
    base = np.repeat(surface.vertices, 10, axis=0)
    # Eq. 7: X = x + r n, n a unit normal of the surface
    assert np.allclose(np.linalg.norm(solid.normals, axis=1), 1.0, atol=1e-12)
    assert np.allclose(solid.vertices[:ring] - base, 0.07 * solid.normals[:ring], atol=1e-12)
    # every tetrahedron is wound the core's way: cross4(p1-p0, p2-p0, p3-p0) points outward
    p = solid.vertices[solid.cells]
    x = cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    outward = np.einsum("ij,ij->i", x, solid.normals[solid.cells].sum(axis=1)) > 0
    if name == "flat-torus":  # its circle maps close up everywhere: plain prisms only
        assert outward.all() and len(solid.vertices) == ring
    else:  # coherent with the prisms; a few slivers closing a twist may lean over
        assert outward.mean() > 0.95
    assert shape.params["radius"] == 0.07


@pytest.mark.parametrize("name", TUBES)
def test_radius_zero_is_the_bare_surface(name):
    shape = build(name, 10, radius=0)
    assert list(shape.meshes) == ["surface"] and shape.primary.kind == "triangles"
    assert shape.surface is shape.primary
    assert build(name, 10, radius="0").primary.kind == "triangles"  # from --param radius=0
    assert build(name, 10).surface.kind == "triangles"
    with pytest.raises(ValueError, match="radius"):
        build(name, 10, radius=-1)


def test_registry_flat_torus_tube_normals_are_orthogonal_to_both_tangents():
    shape = build("flat-torus", 24, r1=1.0, r2=0.5, radius=0.1, segments=8)
    u = np.repeat(shape.surface.scalars["u"], 8)
    v = np.repeat(shape.surface.scalars["v"], 8)
    tu = np.stack([-np.sin(u), np.cos(u), 0 * u, 0 * u], 1)
    tv = np.stack([0 * v, 0 * v, -np.sin(v), np.cos(v)], 1)
    n = shape.primary.normals
    assert np.abs(np.einsum("ij,ij->i", n, tu)).max() < 1e-12
    assert np.abs(np.einsum("ij,ij->i", n, tv)).max() < 1e-12
    assert open_faces(shape.primary.cells) == 0


@pytest.mark.parametrize("name", TUBES)
@pytest.mark.parametrize("res, segments", [(8, 0), (16, 0), (24, 9), (32, 0), (20, 16)])
def test_tubes_are_closed_coherent_3_manifolds(name, res, segments):
    # The Steiner surface's normal bundle is twisted: its rounded circle maps do not close
    # up around some triangles; those are filled by cone slabs instead of prisms.
    solid = build(name, res, segments=segments).primary
    a, b, flip = cell_adjacency(solid.cells)
    assert open_faces(solid.cells) == 0 and not flip.any()
    # outward as a whole: the enclosed 4-volume (flux of x through the tube) is positive
    p = solid.vertices[solid.cells]
    x = cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    assert np.einsum("ij,ij->i", x, p.mean(axis=1)).sum() > 0


@pytest.mark.parametrize("name", TUBES)
def test_level_of_detail_works_on_tubes(name):
    # error_at is the tube's stated error without building it, and build_for_error meets it
    for n in (8, 16):
        assert error_at(name, n) == pytest.approx(build(name, n).error, rel=1e-12)
    assert error_at(name, 8) > error_at(name, 16)
    shape = build_for_error(name, 0.03)
    assert shape.error <= 0.03 and shape.primary.kind == "tetrahedra"
    assert error_at(name, shape.resolution - 2) > 0.03  # (the Steiner grid is even)
    # the tube's error counts the circle's chords (the flat torus's bound: at least them), and
    # the estimates the normal plane's turn along an edge too
    r, k = 0.3, 6
    bare = build(name, 8, radius=0)
    chords = bare.error + r * (1 - math.cos(math.pi / k))
    tube = build(name, 8, radius=r, segments=k).error
    if name == "flat-torus":
        assert chords <= tube <= 2 * chords
    else:
        assert 0 < bare.normal_turn < math.pi / 2
        assert tube == pytest.approx(
            bare.error + r * (1 - math.cos(math.pi / k + bare.normal_turn / 2)))
        assert tube > chords


@pytest.mark.parametrize("n", [4, 6, 16, 40])  # 4: planes a right angle apart
def test_normal_turn_of_the_flat_torus_is_its_grid_step(n):
    from server.fourd.shapes.tube import normal_turn

    # its tangent planes at (u, v) and (u + du, v + dv) meet at principal angles du and dv
    surface = build("flat-torus", n, r1=1.0, r2=0.5, radius=0).surface
    u, v = surface.scalars["u"], surface.scalars["v"]
    zero = np.zeros_like(u)
    tangents = np.stack([np.stack([-np.sin(u), np.cos(u), zero, zero], axis=1),
                         np.stack([zero, zero, -np.sin(v), np.cos(v)], axis=1)], axis=1)
    assert normal_turn(surface, tangents) == pytest.approx(2 * math.pi / n, rel=1e-6)
    # a degenerate end (a pole's vanishing tangent) is skipped, not read as a turn
    tangents[0, 0] = 0.0
    assert normal_turn(surface, tangents) == pytest.approx(2 * math.pi / n, rel=1e-6)


@pytest.mark.parametrize("name", TUBES)
def test_tubes_light_project_and_slice(name):
    solid = build(name, 10).primary
    lit = light_mesh4(solid, View4(), LightingParams(light_dir=(1, 2, 3, 4)))
    i = lit.scalars["intensity"]
    assert np.all(np.isfinite(i)) and i.max() > 0.9 and i.min() == 0.0
    projected = project(lit, View4())
    assert projected.topology_preserved
    assert np.array_equal(projected.mesh.scalars["intensity"], i)
    section = slice_hyperplane(solid, [0.2, 0.1, 0.3, 1.0], 0.05)
    assert section.kind == "triangles" and len(section.cells) > 0
