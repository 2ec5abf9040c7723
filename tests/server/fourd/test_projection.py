"""Projection against Hanson & Heng Eq. 2 written out literally, and clipping at the near
hyperplane checked by sampling the clipped cells."""

import numpy as np
import pytest

from server.fourd import GeometryError, Mesh4, View4
from server.fourd.products import BLOCK_ROWS, matmul_columns, matmul_rows
from server.fourd.projection import project, project_vertices
from server.fourd.shapes import build
from server.fourd.transforms import frame_from_normal


def eq2(points: np.ndarray, eye: np.ndarray, n: np.ndarray, c: float) -> np.ndarray:
    """I = (X (n.P - c) + P (c - n.X)) / (n.P - n.X), Hanson & Heng Eq. 2."""
    npd = points @ n
    nx = n @ eye
    return (eye[None] * (npd - c)[:, None] + points * (c - nx)) / (npd - nx)[:, None]


@pytest.mark.parametrize("c", [0.0, 0.5, -1.0])
def test_perspective_matches_eq2(c):
    rng = np.random.default_rng(5)
    frame = frame_from_normal(rng.normal(size=4))
    view = View4(frame=frame, eye_distance=5.0)
    pts = rng.uniform(-1.5, 1.5, size=(200, 4))
    image, depth = project_vertices(pts, view, image_offset=c)
    i4 = eq2(pts, view.eye_4d, frame[3], c)
    assert np.allclose(i4 @ frame[3], c)  # on the image hyperplane n . x = c
    assert np.allclose(image, (i4 - c * frame[3]) @ frame[:3].T)
    assert np.allclose(depth, 5.0 - pts @ frame[3])


def test_known_points_and_orthographic():
    view = View4(eye_distance=4.0)  # eye at (0, 0, 0, 4), image hyperplane w = 0
    pts = np.array([[1.0, 2, 3, 0], [1, 1, 1, 2], [1, 0, 0, -4]])
    image, _ = project_vertices(pts, view)
    assert np.allclose(image, [[1, 2, 3], [2, 2, 2], [0.5, 0, 0]])
    ortho, _ = project_vertices(pts, view, orthographic=True)
    assert np.allclose(ortho, pts[:, :3])


def test_topology_is_preserved_when_nothing_is_clipped():
    mesh = build("tesseract").primary
    result = project(mesh, View4(eye_distance=3.0))
    assert result.topology_preserved and result.mesh.cells is mesh.cells
    assert len(result.mesh.vertices) == len(mesh.vertices)
    assert set(result.mesh.scalars) == {"w", "depth4"}


def _inside_tet(q, tet):
    m = np.column_stack([tet[1] - tet[0], tet[2] - tet[0], tet[3] - tet[0]])
    lam = np.linalg.solve(m, (q - tet[0]).T).T
    return np.all(lam >= -1e-9, axis=1) & (lam.sum(axis=1) <= 1 + 1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_clipped_tetrahedra_cover_exactly_the_part_in_front(seed):
    rng = np.random.default_rng(seed)
    view = View4(frame=frame_from_normal(rng.normal(size=4)), eye_distance=2.0)
    n = view.frame[3]
    near = 0.5
    # a tetrahedron straddling the near hyperplane n . x = 1.5
    base = rng.normal(size=(4, 4)) * 0.8
    base += (1.5 - base.mean(axis=0) @ n) * n
    mesh = Mesh4(base, [[0, 1, 2, 3]])
    result = project(mesh, view, near=near)
    assert not result.topology_preserved
    out = result.mesh
    used = np.unique(out.cells)
    assert out.scalars["depth4"][used].min() >= near - 1e-12
    assert np.all(np.isfinite(out.vertices))
    lam = rng.dirichlet(np.ones(4), size=3000)
    samples = lam @ base
    depth = 2.0 - samples @ n
    front = depth >= near + 1e-9
    back = (depth < near - 1e-9) & (depth > 0)
    img = eq2(samples, view.eye_4d, n, 0.0) @ view.frame[:3].T
    hits = sum(_inside_tet(img, out.vertices[c]) for c in out.cells)
    if front.any():
        assert np.all(hits[front] == 1)  # every kept point is in exactly one piece
    assert np.all(hits[back] == 0)  # nothing behind the near hyperplane is drawn
    # the pieces keep the parent's orientation: same sign of the 3D volume
    sign = [np.sign(np.linalg.det(out.vertices[c[1:]] - out.vertices[c[0]])) for c in out.cells]
    assert len(set(sign)) == 1


def test_clipping_segments_triangles_and_points():
    view = View4(eye_distance=1.0)  # the tesseract's w = 1 cell is at the eye
    shape = build("tesseract")
    for part, kept in (("edges", 20), ("faces", None), ("solid", None)):
        result = project(shape.meshes[part], view, near=0.2)
        out = result.mesh
        assert not result.topology_preserved
        used = np.unique(out.cells)
        assert np.all(out.scalars["depth4"][used] >= 0.2 - 1e-12)
        assert np.all(np.isfinite(out.vertices))
        if kept:
            assert len(out.cells) == kept
    seg = Mesh4(np.array([[0, 0, 0, -1.0], [1, 0, 0, 3.0]]), [[0, 1]])
    out = project(seg, View4(eye_distance=2.0), near=0.5).mesh
    # the cut is where depth = 2 - w = 0.5, w = 1.5: x = 0.625; image x = 0.625 * 2 / 0.5
    assert np.allclose(out.vertices[out.cells[0]], [[0, 0, 0], [2.5, 0, 0]])
    pts = Mesh4(np.array([[0, 0, 0, 0.0], [0, 0, 0, 5.0]]), [[0], [1]])
    assert len(project(pts, View4(eye_distance=2.0)).mesh.cells) == 1


def test_bad_views_are_refused():
    mesh = build("tesseract").primary
    with pytest.raises(GeometryError):
        project(mesh, View4(eye_distance=0.0))
    with pytest.raises(GeometryError):
        project(mesh, View4(frame=np.eye(4) * 2))
    with pytest.raises(GeometryError):
        project(mesh, View4(), near=-1)


def test_blocked_products_equal_the_plain_product():
    # Sizes around the block: one short block, exact blocks, a remainder.
    rng = np.random.default_rng(11)
    b = rng.normal(size=(4, 3))
    for n in (5, BLOCK_ROWS, 3 * BLOCK_ROWS + 17):
        a = rng.normal(size=(n, 4))
        np.testing.assert_allclose(matmul_rows(a, b), a @ b, rtol=0, atol=1e-12)
    with pytest.raises(GeometryError):
        matmul_rows(np.ones((10, 3)), np.ones((4, 4)))


def test_blocked_column_product_equals_the_plain_product():
    # Across block boundaries, for coordinate-major columns and for a transposed (N, k) array.
    rng = np.random.default_rng(13)
    a = rng.normal(size=(7, 9))
    for n in (5, BLOCK_ROWS, 3 * BLOCK_ROWS + 17):
        rows = rng.normal(size=(n, 9))
        for columns in (np.ascontiguousarray(rows.T), rows.T):
            np.testing.assert_allclose(matmul_columns(a, columns), a @ columns, rtol=0,
                                       atol=1e-12)
    with pytest.raises(GeometryError):
        matmul_columns(np.ones((3, 4)), np.ones((3, 10)))


def test_a_placed_projection_equals_projecting_the_moved_points():
    # More points than one block, so the blocked path is the one compared.
    rng = np.random.default_rng(12)
    view = View4(frame=frame_from_normal(rng.normal(size=4)), eye_distance=6.0)
    rot = frame_from_normal(rng.normal(size=4))  # any rotation (here orthonormal)
    trans = np.array([0.2, -0.1, 0.3, 0.4])
    pts = rng.uniform(-1.0, 1.0, size=(2 * BLOCK_ROWS + 5, 4))
    image, depth = project_vertices(pts, view, rotation=rot, translation=trans)
    moved = pts @ rot.T + trans
    i4 = eq2(moved, view.eye_4d, view.frame[3], 0.0)
    np.testing.assert_allclose(image, i4 @ view.frame[:3].T, atol=1e-10)
    np.testing.assert_allclose(depth, 6.0 - moved @ view.frame[3], atol=1e-12)
    ortho, _ = project_vertices(pts, view, orthographic=True, rotation=rot, translation=trans)
    np.testing.assert_allclose(ortho, moved @ view.frame[:3].T, atol=1e-12)
    with pytest.raises(GeometryError):
        project_vertices(pts, view, translation=np.array([0.0, np.nan, 0.0, 0.0]))


def test_a_placed_projection_clips_like_the_moved_mesh():
    # The tesseract moved toward the eye so that the near hyperplane cuts it.
    mesh = build("tesseract").primary
    view = View4(eye_distance=2.0)
    rot = frame_from_normal(np.array([0.3, -0.2, 0.5, 1.0]))
    trans = np.array([0.0, 0.1, 0.0, 0.9])
    placed = project(mesh, view, near=0.3, rotation=rot, translation=trans)
    direct = project(Mesh4(mesh.vertices @ rot.T + trans, mesh.cells), view, near=0.3)
    assert not placed.topology_preserved and placed.clipped_cells == direct.clipped_cells > 0
    np.testing.assert_array_equal(placed.mesh.cells, direct.mesh.cells)
    np.testing.assert_allclose(placed.mesh.vertices, direct.mesh.vertices, atol=1e-12)
    np.testing.assert_allclose(placed.mesh.scalars["depth4"], direct.mesh.scalars["depth4"],
                               atol=1e-12)
