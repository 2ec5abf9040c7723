"""Projection of a 4D mesh to 3D (Hanson & Heng Eq. 1-2, Murata & Hashimoto section 4.1).

Perspective: the eye is X = R n (R = view.eye_distance, n = frame[3]) and the image hyperplane
is n . x = c (c = `image_offset`, default 0: through the origin, so the origin's neighbourhood
keeps its size). A point P maps by Eq. 2 to I = (X (n.P - c) + P (c - n.X)) / (n.P - n.X),
whose coordinates on e1, e2, e3 are (e_i . P) (R - c) / (R - n . P).

Clipping: only points at least `near` in front of the eye (R - n . P >= near > 0) are drawn.
Segments, triangles and tetrahedra crossing the near hyperplane are cut there (a tetrahedron
keeping one vertex stays a tetrahedron, keeping two or three becomes a prism of three), cells
wholly behind are dropped, so no division is by less than `near`.

Topology: when no vertex lies behind the near hyperplane, the result's cells are the input's
cells (the same array) and vertex i is input vertex i: `Projected.topology_preserved` is True,
and the server can send the indices once and then only `mesh.vertices`. When clipping happens,
kept input vertices keep their index, cut points are appended after them, and the flag is False.

Placement: `rotation` / `translation` project the mesh moved by x -> R x + t without building
the moved vertices (the frame is composed with R once, a 4x4 product).

Threads: the vertex products run in blocks of `products.BLOCK_ROWS` rows, on one thread (see
`server.fourd.products`), up to `_THREADED_ROWS` points (more than a frame can hold).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.products import matmul_columns
from server.fourd.transforms import check_orthonormal
from server.fourd.view import View4

LOCAL_EDGES = {k: list(itertools.combinations(range(k), 2)) for k in (2, 3, 4)}
# from this many points on, one threaded product: far beyond what a frame at 80 Hz can hold
# (the scene's cap, 400k cells, is ~70k vertices), where BLAS threads pay for their hand-off
# (there, threaded, the product is faster than in blocks on one core)
_THREADED_ROWS = 1 << 18


def _frame_rows(matrix: np.ndarray, points: np.ndarray, shift: np.ndarray | None) -> np.ndarray:
    """(4, N) = matrix @ points.T (+ shift per row), in blocks of columns (see BLOCK_ROWS) up
    to _THREADED_ROWS points."""
    rows = matrix @ points.T if len(points) >= _THREADED_ROWS else \
        matmul_columns(matrix, points.T)
    if shift is not None:
        rows += shift[:, None]
    return rows


@dataclass(frozen=True, eq=False)
class Projected:
    """A projection: the 3D mesh and whether it kept the input's topology.

    `topology_preserved`: mesh.cells is the input's cells and vertex i is input vertex i.
    `mesh.scalars["depth4"]` is each vertex's distance in front of the eye along the view axis
    (R - n . P; for orthographic, the same quantity), for w-buffering and colouring.
    """

    mesh: Mesh3
    topology_preserved: bool
    clipped_cells: int = 0


def _clip_tables() -> dict[int, dict[int, np.ndarray]]:
    """Per cell size and inside-pattern: output cells as point ids (i < k: vertex i, k + e: the
    cut point on local edge e), wound like the input cell."""
    tables: dict[int, dict[int, np.ndarray]] = {}
    for k in (2, 3, 4):
        edges = LOCAL_EDGES[k]

        def cut(a: int, b: int, k: int = k, edges: list = edges) -> int:
            return k + edges.index((min(a, b), max(a, b)))

        per_case = {}
        for case in range(1, (1 << k) - 1):
            ins = [i for i in range(k) if (case >> i) & 1]
            outs = [i for i in range(k) if not (case >> i) & 1]
            if k == 2:
                cells = [[ins[0], cut(ins[0], outs[0])]]
            elif k == 3 and len(ins) == 1:
                cells = [[ins[0]] + [cut(ins[0], o) for o in outs]]
            elif k == 3:
                i, j = ins
                (o,) = outs
                cells = [[i, j, cut(j, o)], [i, cut(j, o), cut(i, o)]]
            elif len(ins) == 1:
                cells = [[ins[0]] + [cut(ins[0], o) for o in outs]]
            else:
                if len(ins) == 2:
                    (i, j), (o1, o2) = ins, outs
                    a, b = [i, cut(i, o1), cut(i, o2)], [j, cut(j, o1), cut(j, o2)]
                else:
                    (o,) = outs
                    a, b = ins, [cut(v, o) for v in ins]
                cells = [[a[0], a[1], a[2], b[2]], [a[0], a[1], b[1], b[2]],
                         [a[0], b[0], b[1], b[2]]]
            fixed = []
            for cell in cells:
                bary = np.zeros((len(cell), k))
                for row, pid in enumerate(cell):
                    if pid < k:
                        bary[row, pid] = 1.0
                    else:
                        ea, eb = edges[pid - k]
                        bary[row, ea] = bary[row, eb] = 0.5
                # orientation relative to the parent cell, in its barycentric coordinates
                det = np.linalg.det(bary[1:, 1:] - bary[:1, 1:])
                if abs(det) < 1e-12:
                    raise AssertionError("clip table has a flat cell")
                if det < 0:
                    cell = [cell[1], cell[0]] + cell[2:]
                fixed.append(cell)
            per_case[case] = np.array(fixed, dtype=np.int64)
        tables[k] = per_case
    return tables


CLIP_TABLES = _clip_tables()


def _frame_and_distance(view: View4) -> tuple[np.ndarray, float]:
    frame = check_orthonormal(view.frame)
    eye = float(view.eye_distance)
    if not np.isfinite(eye) or eye <= 0:
        raise GeometryError(f"eye distance must be finite and > 0, got {view.eye_distance}")
    return frame, eye


def _placement(frame: np.ndarray, rotation: np.ndarray | None, translation: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray | None]:
    """The view frame composed with x -> R x + t: (frame @ R, frame @ t or None)."""
    matrix = frame
    if rotation is not None:
        r = np.asarray(rotation, dtype=np.float64)
        if r.shape != (4, 4) or not np.all(np.isfinite(r)):
            raise GeometryError(f"object rotation must be a finite 4x4 matrix, got {r.shape}")
        matrix = frame @ r
    shift = None
    if translation is not None:
        t = np.asarray(translation, dtype=np.float64).reshape(-1)
        if t.shape != (4,) or not np.all(np.isfinite(t)):
            raise GeometryError(f"object translation must be a finite 4-vector, got {t!r}")
        shift = frame @ t if np.any(t) else None
    return matrix, shift


def project_vertices(vertices: np.ndarray, view: View4, *, orthographic: bool = False,
                     image_offset: float = 0.0, near: float | None = None,
                     rotation: np.ndarray | None = None, translation: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) points (moved by x -> R x + t when given) -> ((N, 3) image coordinates, (N,)
    distance in front of the eye).

    No clipping: points closer than `near` (default 1 % of the eye distance) are divided by
    `near` instead, so the output is always finite; use `project` to clip them away. The image
    is a Fortran-ordered (N, 3) view (the transpose of a (3, N) buffer); np.ascontiguousarray
    (or astype(np.float32) for the wire) makes it C-ordered.
    """
    frame, eye = _frame_and_distance(view)
    return _project_placed(vertices, eye, _placement(frame, rotation, translation),
                           orthographic, float(image_offset), near)


def _project_placed(vertices: np.ndarray, eye: float,
                    placed: tuple[np.ndarray, np.ndarray | None], orthographic: bool, c: float,
                    near: float | None) -> tuple[np.ndarray, np.ndarray]:
    """`project_vertices` for a view frame already checked and composed with the motion."""
    if not orthographic and c >= eye:
        raise GeometryError(f"image hyperplane offset {c} must be below the eye distance {eye}")
    points = np.asarray(vertices, dtype=np.float64)
    matrix, shift = placed
    # (4, 4) @ (4, N): every later step runs along long contiguous rows, and the (N, 3) result
    # is the transpose of three of them (no copy)
    rows = _frame_rows(matrix, points, shift)
    depth = eye - rows[3]
    if orthographic:
        return rows[:3].T, depth
    nr = _near(near, eye)
    factor = np.maximum(depth, nr)
    np.divide(eye - c, factor, out=factor)
    image = rows[:3]
    image *= factor
    return image.T, depth


def _near(near: float | None, eye: float) -> float:
    nr = 0.01 * eye if near is None else float(near)
    if not np.isfinite(nr) or nr <= 0:
        raise GeometryError(f"near distance must be finite and > 0, got {near}")
    return nr


def project(mesh: Mesh4, view: View4, *, orthographic: bool = False,
            near: float | None = None, image_offset: float = 0.0,
            rotation: np.ndarray | None = None, translation: np.ndarray | None = None
            ) -> Projected:
    """Project a mesh (perspective by Eq. 2, or orthographic), clipping at the near hyperplane;
    with `rotation` / `translation`, the mesh moved by x -> R x + t (not built)."""
    frame, eye = _frame_and_distance(view)
    placed = _placement(frame, rotation, translation)
    image, depth = _project_placed(mesh.vertices, eye, placed, orthographic,
                                   float(image_offset), near)
    scalars = dict(mesh.scalars)
    scalars["depth4"] = depth
    name = f"{mesh.name} projection"
    if orthographic:
        return Projected(Mesh3.trusted(image, mesh.cells, scalars, name=name), True)
    nr = _near(near, eye)
    if not len(depth) or depth.min() >= nr:
        return Projected(Mesh3.trusted(image, mesh.cells, scalars, name=name), True)
    return _clipped(mesh, placed, eye, nr, float(image_offset), image, depth, scalars, name)


def _clipped(mesh: Mesh4, placed: tuple[np.ndarray, np.ndarray | None], eye: float,
             near: float, c: float, image: np.ndarray, depth: np.ndarray, scalars: dict,
             name: str) -> Projected:
    cells = mesh.cells
    k = cells.shape[1]
    inside = depth[cells] >= near
    n_in = inside.sum(axis=1)
    keep = cells[n_in == k]
    crossing = np.flatnonzero((n_in > 0) & (n_in < k))
    dropped = int((n_in == 0).sum())
    if k == 1 or not len(crossing):
        return Projected(Mesh3.trusted(image, keep, scalars, name=name), False,
                         dropped + len(crossing))
    cc = cells[crossing]
    code = np.zeros(len(cc), dtype=np.int64)
    for i in range(k):
        code |= inside[crossing, i].astype(np.int64) << i
    pairs = np.array(LOCAL_EDGES[k])
    # point ids of each crossing cell: its k vertices, then the cut points on its edges
    ends_a, ends_b = cc[:, pairs[:, 0]], cc[:, pairs[:, 1]]
    lo, hi = np.minimum(ends_a, ends_b), np.maximum(ends_a, ends_b)
    n = len(mesh.vertices)
    edge_key = lo * n + hi
    new_cells = []
    used_keys = []
    for case, table in CLIP_TABLES[k].items():
        rows = np.flatnonzero(code == case)
        if not len(rows):
            continue
        ids = np.concatenate([cc[rows], -1 - edge_key[rows]], axis=1)  # cut points < 0 for now
        out = ids[:, table].reshape(-1, k)
        new_cells.append(out)
        used_keys.append(-1 - out[out < 0])
    out_cells = np.concatenate(new_cells)
    keys, inverse = np.unique(np.concatenate(used_keys), return_inverse=True)
    cut_ids = n + np.arange(len(keys))
    neg = out_cells < 0
    out_cells[neg] = cut_ids[np.searchsorted(keys, -1 - out_cells[neg])]
    a, b = keys // n, keys % n
    ga, gb = depth[a] - near, depth[b] - near
    t = ga / (ga - gb)
    p4 = mesh.vertices[a] + t[:, None] * (mesh.vertices[b] - mesh.vertices[a])
    matrix, shift = placed
    y4 = p4 @ matrix.T if shift is None else p4 @ matrix.T + shift
    cut_depth = eye - y4[:, 3]
    cut_image = y4[:, :3] * ((eye - c) / np.maximum(cut_depth, near))[:, None]
    vertices = np.concatenate([image, cut_image])
    out_scalars = {key: np.concatenate([v, v[a] + t * (v[b] - v[a])]) for key, v in
                   scalars.items() if key != "depth4"}
    out_scalars["depth4"] = np.concatenate([depth, np.maximum(cut_depth, near)])
    mesh3 = Mesh3.trusted(vertices, np.concatenate([keep, out_cells]), out_scalars, name=name)
    return Projected(mesh3, False, dropped + len(crossing))
