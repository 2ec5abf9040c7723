"""Lattice meshing shared by the builders: Kuhn tetrahedra of cube grids, the boundary of the
4-cube subdivided n times per edge (its faces and edges), and periodic parameter grids.

The Kuhn (Freudenthal) triangulation splits every cube along the main diagonal using global
axis directions, so neighbouring cubes, and neighbouring cubic cells of the tesseract, agree
on the diagonals of their shared squares: the result is conforming, with no gaps.
"""

from __future__ import annotations

import itertools

import numpy as np

_PERMUTATIONS = list(itertools.permutations(range(3)))


def kuhn_offsets() -> np.ndarray:
    """(6, 4, 3) integer corner offsets of the six Kuhn tetrahedra of the unit cube."""
    out = np.zeros((6, 4, 3), dtype=np.int64)
    for t, perm in enumerate(_PERMUTATIONS):
        corner = np.zeros(3, dtype=np.int64)
        for step, axis in enumerate(perm, start=1):
            corner = corner.copy()
            corner[axis] = 1
            out[t, step] = corner
    return out


def grid_tets(nx: int, ny: int, nz: int) -> np.ndarray:
    """(6 nx ny nz, 4, 3) lattice coordinates of the Kuhn tetrahedra of an nx x ny x nz grid."""
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    base = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)
    return (base[:, None, None, :] + kuhn_offsets()[None]).reshape(-1, 4, 3)


def grid_index(coords: np.ndarray, dims: tuple[int, int, int]) -> np.ndarray:
    """Flat vertex index of lattice coordinates (..., 3) on a grid of `dims` vertices."""
    return (coords[..., 0] * dims[1] + coords[..., 1]) * dims[2] + coords[..., 2]


def tesseract_boundary(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The boundary of the 4-cube, n cubes per edge: lattice points (V, 4) in 0..n, tetrahedra,
    the 24 squares as triangles and the 32 edges as segments, all indexing the same points."""
    side = n + 1
    local = grid_tets(n, n, n)  # (T, 4, 3)
    pieces = []
    for axis in range(4):
        others = [a for a in range(4) if a != axis]
        for value in (0, n):
            lat = np.empty(local.shape[:2] + (4,), dtype=np.int64)
            lat[..., others] = local
            lat[..., axis] = value
            pieces.append(lat)
    tet_lat = np.concatenate(pieces)  # (8T, 4, 4)

    tri_pieces = []
    for a, b in itertools.combinations(range(4), 2):
        free = [c for c in range(4) if c not in (a, b)]
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        i, j = i.ravel(), j.ravel()
        for va in (0, n):
            for vb in (0, n):
                quad = np.zeros((len(i), 4, 4), dtype=np.int64)
                quad[..., a], quad[..., b] = va, vb
                for q, (di, dj) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
                    quad[:, q, free[0]] = i + di
                    quad[:, q, free[1]] = j + dj
                # split along the (0,0)-(1,1) diagonal, as the Kuhn tetrahedra do
                tri_pieces.append(quad[:, [0, 1, 2]])
                tri_pieces.append(quad[:, [0, 2, 3]])
    tri_lat = np.concatenate(tri_pieces)

    seg_pieces = []
    steps = np.arange(n)
    for free in range(4):
        fixed = [c for c in range(4) if c != free]
        for values in itertools.product((0, n), repeat=3):
            seg = np.zeros((n, 2, 4), dtype=np.int64)
            seg[..., fixed] = values
            seg[:, 0, free], seg[:, 1, free] = steps, steps + 1
            seg_pieces.append(seg)
    seg_lat = np.concatenate(seg_pieces)

    def flat(lat: np.ndarray) -> np.ndarray:
        return ((lat[..., 0] * side + lat[..., 1]) * side + lat[..., 2]) * side + lat[..., 3]

    ids, inverse = np.unique(flat(tet_lat).ravel(), return_inverse=True)
    tets = inverse.reshape(-1, 4)
    tris = np.searchsorted(ids, flat(tri_lat))
    segs = np.searchsorted(ids, flat(seg_lat))
    points = np.stack(np.unravel_index(ids, (side,) * 4), axis=1)
    return points, tets, tris, segs


def periodic_grid(nu: int, nv: int, wrap_u: bool, wrap_v: bool) -> np.ndarray:
    """Triangles (2 nu nv, 3) of an nu x nv quad grid on vertices (nu + 1 - wrap_u) x
    (nv + 1 - wrap_v), indexed u-major; wrapped directions reuse the first row."""
    cu = nu if wrap_u else nu + 1
    cv = nv if wrap_v else nv + 1
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    i, j = i.ravel(), j.ravel()
    i1 = (i + 1) % cu
    j1 = (j + 1) % cv
    a, b, c, d = i * cv + j, i1 * cv + j, i1 * cv + j1, i * cv + j1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def weld_index(vertices: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(the first vertex of each group, every vertex's group) for vertices merged by rounding
    to a tol grid (two in one group are at most 2 tol apart)."""
    key = np.round(vertices / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def welded_cells(cells: np.ndarray, group: np.ndarray) -> np.ndarray:
    """`cells` on the welded vertices (`weld_index`'s groups), those that collapsed dropped."""
    out_cells = group[cells]
    srt = np.sort(out_cells, axis=1)
    return out_cells[np.all(srt[:, 1:] != srt[:, :-1], axis=1)]


def weld(vertices: np.ndarray, cells: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than `tol` (by rounding to a tol grid) and drop collapsed cells."""
    first, group = weld_index(vertices, tol)
    return vertices[first], welded_cells(cells, group)


def enclosing_radius(corners: np.ndarray) -> np.ndarray:
    """Radius of the smallest ball holding each simplex (T, k, d) (k = 2..4 corners).

    That ball is the circumball, within their affine hull, of some subset of the corners (the
    ones on its sphere), so it is the smallest such ball that holds every corner. Degenerate
    subsets are skipped; Jung's bound (diameter * sqrt(m / (2 (m + 1))), m = k - 1) is the
    fallback and a cap, so the result never under-states the radius.
    """
    corners = np.asarray(corners, dtype=np.float64)
    t, k, _ = corners.shape
    if k == 3:
        return _triangle_enclosing_radius(corners)  # exact, so no cap needed
    diff = corners[:, :, None, :] - corners[:, None, :, :]
    diameter = np.sqrt(np.einsum("tijd,tijd->tij", diff, diff).max(axis=(1, 2)))
    best = diameter * np.sqrt((k - 1) / (2.0 * k))
    for size in range(2, k + 1):
        for subset in itertools.combinations(range(k), size):
            base = corners[:, subset[0]]
            edges = corners[:, list(subset[1:])] - base[:, None, :]  # (T, m, d)
            gram = np.einsum("tid,tjd->tij", edges, edges)
            rhs = 0.5 * np.einsum("tii->ti", gram)
            det = np.linalg.det(gram)
            scale = np.einsum("tii->t", gram) ** (size - 1)
            ok = det > 1e-12 * np.maximum(scale, 1e-300)
            safe = np.where(ok[:, None, None], gram, np.eye(size - 1)[None])
            alpha = np.linalg.solve(safe, rhs[..., None])[..., 0]
            centre = base + np.einsum("ti,tid->td", alpha, edges)
            radius = np.linalg.norm(centre - base, axis=1)
            reach = np.linalg.norm(corners - centre[:, None, :], axis=2).max(axis=1)
            holds = ok & (reach <= radius * (1 + 1e-9) + 1e-300)
            best = np.where(holds, np.minimum(best, reach), best)
    return best


def _triangle_enclosing_radius(tri: np.ndarray) -> np.ndarray:
    """Closed form for triangles: half the longest side if the triangle is right or obtuse
    (that side's ball holds the third corner), else the circumradius abc / (4 area)."""
    a, b, c = (np.einsum("td,td->t", e, e) for e in
               (tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]))
    longest = np.maximum(np.maximum(a, b), c)
    obtuse = 2 * longest >= a + b + c
    # 16 area^2 by Heron in squared sides
    area16 = 2 * (a * b + b * c + c * a) - (a * a + b * b + c * c)
    with np.errstate(divide="ignore", invalid="ignore"):
        circum = np.sqrt(a * b * c / area16)
    return np.where(obtuse | ~(area16 > 0), np.sqrt(longest) / 2, circum)
