"""The w-buffer: tetrahedra scan-converted into view-volume voxels, nearest along the 4D ray."""

import numpy as np
import pytest

from server.fourd.lighting import LightingParams, shade
from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.shapes.hypersphere import sphere3_mesh
from server.fourd.view import View4
from server.fourd.wbuffer import (
    isosurface,
    project_to_view_volume,
    wbuffer_isosurface,
    wbuffer_points,
    wbuffer_render,
)

from .surfaces import flat_torus, tesseract

VIEW = View4(eye_distance=6.0)
LIGHT = LightingParams(light_pos=(2.0, 3.0, 1.0, 4.0), shininess=8.0)


def merged(a: Mesh4, b: Mesh4) -> Mesh4:
    return Mesh4(np.concatenate([a.vertices, b.vertices]),
                 np.concatenate([a.cells, b.cells + len(a.vertices)]))


def test_two_tesseracts_at_different_w_nearer_wins_on_every_overlapping_voxel():
    near = tesseract(center=(0.0, 0.0, 0.0, 1.0), half=0.5)
    far = tesseract(center=(0.7, 0.0, 0.0, -1.0), half=0.5)
    both = merged(near, far)
    lo, voxel = np.array([-1.2, -1.2, -1.2]), 2.4 / 40
    render = [wbuffer_render(m, VIEW, LIGHT, 40, bounds=(lo, voxel)) for m in (near, far, both)]
    a, b, ab = render
    overlap = a.occupied & b.occupied
    only_b = b.occupied & ~a.occupied
    assert overlap.sum() > 1000 and only_b.sum() > 100
    assert np.all(ab.depth[overlap] == a.depth[overlap])
    assert np.all(a.depth[overlap] < b.depth[overlap])
    assert np.allclose(ab.intensity[overlap], a.intensity[overlap], atol=1e-6)
    assert np.allclose(ab.intensity[only_b], b.intensity[only_b], atol=1e-6)
    assert np.array_equal(ab.occupied, a.occupied | b.occupied)
    # The near tesseract's face toward the eye is the hyperplane w = 1.5: depth 6 - 1.5.
    centre = tuple(np.floor((np.zeros(3) - lo) / voxel).astype(int))
    assert a.depth[centre] == pytest.approx(4.5, abs=1e-9)


def test_voxels_covered_are_exactly_those_inside_the_projected_tetrahedron():
    tet = np.array([[-1, -1, -1, 0.5], [1.2, -0.8, -0.5, 0.0], [0.1, 1.1, -0.9, -0.4],
                    [0.0, 0.2, 1.0, 0.3]])
    mesh = Mesh4(tet, [[0, 1, 2, 3]], normals=np.tile([0, 0, 0, 1.0], (4, 1)))
    lo, voxel = np.array([-1.5, -1.5, -1.5]), 3.0 / 32
    img = wbuffer_render(mesh, VIEW, LIGHT, 32, bounds=(lo, voxel))
    p3, w = project_to_view_volume(tet, VIEW)
    idx = np.stack(np.meshgrid(*[np.arange(32)] * 3, indexing="ij"), -1).reshape(-1, 3)
    q = img.centers(idx)
    lam = np.linalg.solve((p3[1:] - p3[0]).T, (q - p3[0]).T).T
    bary = np.concatenate([1 - lam.sum(1, keepdims=True), lam], 1)
    inside = (bary > 1e-9).all(1).reshape(32, 32, 32)
    outside = (bary < -1e-9).any(1).reshape(32, 32, 32)
    assert inside.sum() > 500
    assert img.occupied[inside].all() and not img.occupied[outside].any()
    # Perspective-correct depth: 1/w is affine in the projected point.
    expected_w = 1.0 / (bary @ (1.0 / w)).reshape(32, 32, 32)
    assert np.allclose(img.depth[inside], expected_w[inside], atol=1e-12)


def test_3sphere_front_voxel_sees_the_near_pole_lit_by_eqs_3_and_6():
    verts, tets = sphere3_mesh(8)
    mesh = Mesh4(verts, tets, normals=verts)
    img = wbuffer_render(mesh, VIEW, LIGHT, 33)
    c = (16, 16, 16)
    centre = img.centers(np.array(c))
    assert np.linalg.norm(centre) < img.voxel
    # Nearest along the line of sight through the image centre: the pole (0, 0, 0, 1).
    assert img.depth[c] == pytest.approx(5.0, abs=2e-3)
    pole = np.array([[0, 0, 0, 1.0]])
    expected = shade(pole, pole, VIEW.eye_4d, LIGHT)[0]
    assert img.intensity[c] == pytest.approx(expected, abs=5e-3)
    # The projected ball has radius d / sqrt(d^2 - 1) (the rim rays graze the 3-sphere).
    pts = wbuffer_points(img)
    rim = 6.0 / np.sqrt(35.0)
    assert np.linalg.norm(pts.vertices, axis=1).max() < rim + img.voxel
    assert len(pts.vertices) == img.occupied.sum()


def test_gouraud_shading_interpolates_vertex_intensities():
    verts, tets = sphere3_mesh(4)
    mesh = Mesh4(verts, tets, {"intensity": np.ones(len(verts))}, normals=verts)
    img = wbuffer_render(mesh, VIEW, LIGHT, 16, shading="gouraud")
    assert np.allclose(img.intensity[img.occupied], 1.0)


def test_isosurface_of_a_linear_field_lies_on_the_plane_and_a_ball_is_watertight():
    x = np.arange(10.0)
    field = np.broadcast_to(x[:, None, None], (10, 10, 10))
    mesh = isosurface(field, 4.3, np.zeros(3), 1.0)
    assert np.allclose(mesh.vertices[:, 0], 4.3 + 0.5)
    idx = np.stack(np.meshgrid(*[np.arange(20)] * 3, indexing="ij"), -1)
    ball = (np.linalg.norm(idx - 9.5, axis=-1) < 7).astype(float)
    surf = isosurface(ball, 0.5, np.zeros(3), 1.0)
    e = np.sort(np.concatenate([surf.cells[:, [0, 1]], surf.cells[:, [1, 2]],
                                surf.cells[:, [2, 0]]]), 1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts == 2)
    p = surf.vertices[surf.cells]
    volume = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6
    assert volume == pytest.approx(4 / 3 * np.pi * 7**3, rel=0.05)  # positive: faces outward


def test_wbuffer_isosurface_encloses_the_occupied_voxels():
    verts, tets = sphere3_mesh(4)
    img = wbuffer_render(Mesh4(verts, tets, normals=verts), VIEW, LIGHT, 20)
    surf = wbuffer_isosurface(img)
    assert len(surf.cells) > 100 and "intensity" in surf.scalars
    assert surf.scalars["intensity"].max() <= img.intensity.max()
    r = np.linalg.norm(surf.vertices, axis=1)
    assert r.max() < 6.0 / np.sqrt(35.0) + img.voxel


def test_the_wbuffer_refuses_what_it_cannot_render():
    torus, _ = flat_torus(6)
    with pytest.raises(GeometryError, match="thicken"):
        wbuffer_render(torus, VIEW, LIGHT)
    verts, tets = sphere3_mesh(1)
    with pytest.raises(GeometryError, match="resolution"):
        wbuffer_render(Mesh4(verts, tets), VIEW, LIGHT, 0)
    behind = Mesh4(verts + [0, 0, 0, 10.0], tets)
    assert not wbuffer_render(behind, VIEW, LIGHT, 8).occupied.any()


def test_projected_contour_of_a_3sphere_is_where_the_line_of_sight_grazes_it():
    from server.fourd.wbuffer import projected_contour

    verts, tets = sphere3_mesh(6)
    mesh = Mesh4(verts, tets)
    contour = projected_contour(mesh, VIEW)
    used = np.unique(contour.cells)
    assert len(contour.cells) > 100
    # Tangency x . (x - d n) = 0 on the unit 3-sphere: w = 1 / d; the rim radius d / sqrt(d^2-1).
    assert np.abs(verts[used, 3] - 1 / 6.0).max() < 0.2
    r = np.linalg.norm(contour.vertices[used], axis=1)
    assert np.abs(r - 6.0 / np.sqrt(35.0)).max() < 0.05
    e = np.sort(np.concatenate([contour.cells[:, [0, 1]], contour.cells[:, [1, 2]],
                                contour.cells[:, [2, 0]]]), 1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts % 2 == 0)  # a closed surface (edges where folds meet count twice more)


def test_volume_texture_keeps_empty_apart_from_dark():
    verts, tets = sphere3_mesh(3)
    img = wbuffer_render(Mesh4(verts, tets, normals=verts), VIEW, LIGHT, 16)
    tex = img.volume_uint8()
    assert tex.dtype == np.uint8 and tex.shape == img.shape
    assert np.array_equal(tex > 0, img.occupied)
    assert tex.max() == 255
