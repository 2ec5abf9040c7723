"""The graph w = f(x, y, z) of a 3D scalar field (Murata & Hashimoto Fig. 8), by default the
Gaussian exp(-(x^2 + y^2 + z^2)): a 3-manifold of body-centred cubic (BCC) tetrahedra over a
cube grid.

Why BCC and not the Kuhn split of each cube: a slice cuts edges and places each cut point by
linear interpolation along its edge, with an error that grows as the edge length squared. Kuhn
tetrahedra have face and body diagonals (up to sqrt(3) h long); the BCC lattice (grid corners
plus cube centres) has edges of h and sqrt(3)/2 h only and near-regular cells, so at the same
grid its sections have about a third of the vertex error of Kuhn's (that of marching cubes on
the same grid) and many more, better-shaped triangles, for twice the samples.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.refine import gaussian_graph_implicit, graph_implicit
from server.fourd.shapes._lattice import enclosing_radius
from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.expressions import compile_expression, parse_expression
from server.fourd.shapes.intervals import hessian_norm_bound
from server.fourd.transforms import cross4

DEFAULT_FIELD = "exp(-(x^2 + y^2 + z^2))"
_CHUNK = 1 << 20
_BOX_CHUNK = 1 << 15  # boxes per interval evaluation: its jets hold ~40 arrays of 9 per box
FIELD_VARIABLES = ("x", "y", "z")


def kuhn_graph_tets(n: int) -> np.ndarray:
    """(6 n^3, 4) vertex indices of the Kuhn tetrahedra of an n^3 grid of (n + 1)^3 vertices
    (x-major), each wound so that the graph's 4D normal cross4(p1-p0, p2-p0, p3-p0) has w > 0.

    The w component is the 3D determinant of the tetrahedron's xyz edges, the sign of its axis
    permutation, so odd permutations swap their last two vertices: no geometry needed.
    """
    stride = ((n + 1) ** 2, n + 1, 1)
    i, j, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    base = (i * stride[0] + j * stride[1] + k * stride[2]).ravel()
    out = np.empty((6, len(base), 4), dtype=np.int64)
    for t, perm in enumerate(itertools.permutations(range(3))):
        offsets = np.cumsum([0] + [stride[a] for a in perm])
        inversions = sum(perm[a] > perm[b] for a in range(3) for b in range(a + 1, 3))
        if inversions % 2:
            offsets[[2, 3]] = offsets[[3, 2]]
        out[t] = base[:, None] + offsets[None, :]
    return out.reshape(-1, 4)


def _w_sign() -> int:
    """Sign relating the 3D determinant of a graph cell's xyz edges to its normal's w."""
    e = np.eye(4)
    return 1 if cross4(e[0], e[1], e[2])[3] > 0 else -1


def bcc_graph_tets(n: int) -> np.ndarray:
    """(12 n^3 + 12 n^2, 4) tetrahedra of the BCC lattice of an n^3 cube grid: vertices are the
    (n + 1)^3 corners (x-major) and then the n^3 cube centres (x-major), each cell wound so that
    the graph's 4D normal cross4(p1-p0, p2-p0, p3-p0) has w > 0.

    Every grid edge PQ and every two cubes adjacent around it give a cell (P, Q, C1, C2); where
    the box's faces cut that ring open, each boundary square abcd and its cube's centre C close
    the mesh with (C, a, b, c) and (C, a, c, d). Orientation is decided exactly on the doubled
    integer lattice (corners at even, centres at odd coordinates).
    """
    side = n + 1
    n_corner = side**3

    def corner(ijk: list[np.ndarray]) -> np.ndarray:
        return (ijk[0] * side + ijk[1]) * side + ijk[2]

    def centre(ijk: list[np.ndarray]) -> np.ndarray:
        return n_corner + (ijk[0] * n + ijk[1]) * n + ijk[2]

    pieces = []
    ring = ((-1, -1), (0, -1), (0, 0), (-1, 0))  # the four cubes around an edge, in order
    for a in range(3):
        b, c = (d for d in range(3) if d != a)
        s, pb, pc = (x.ravel() for x in np.meshgrid(np.arange(n), np.arange(side),
                                                    np.arange(side), indexing="ij"))

        def at(sa: np.ndarray, sb: np.ndarray, sc: np.ndarray, a=a, b=b, c=c) -> list:
            out = [sa, sa, sa]
            out[a], out[b], out[c] = sa, sb, sc
            return out

        p, q = corner(at(s, pb, pc)), corner(at(s + 1, pb, pc))
        for r in range(4):
            (db1, dc1), (db2, dc2) = ring[r], ring[(r + 1) % 4]
            b1, c1, b2, c2 = pb + db1, pc + dc1, pb + db2, pc + dc2
            ok = np.flatnonzero((b1 >= 0) & (b1 < n) & (c1 >= 0) & (c1 < n)
                                & (b2 >= 0) & (b2 < n) & (c2 >= 0) & (c2 < n))
            pieces.append(np.stack([p[ok], q[ok], centre(at(s[ok], b1[ok], c1[ok])),
                                    centre(at(s[ok], b2[ok], c2[ok]))], axis=1))
    i, j = (x.ravel() for x in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    for a in range(3):
        b, c = (d for d in range(3) if d != a)
        for face, cube in ((0, 0), (n, n - 1)):
            def at3(va, vb, vc, a=a, b=b, c=c) -> list:
                out = [va, va, va]
                out[a], out[b], out[c] = va, vb, vc
                return out

            fixed = np.full_like(i, face)
            sq = [corner(at3(fixed, i + di, j + dj)) for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1))]
            ctr = centre(at3(np.full_like(i, cube), i, j))
            pieces.append(np.stack([ctr, sq[0], sq[1], sq[2]], axis=1))
            pieces.append(np.stack([ctr, sq[0], sq[2], sq[3]], axis=1))
    tets = np.concatenate(pieces)
    # doubled integer lattice coordinates of every vertex: an exact orientation test
    g = np.arange(side) * 2
    lat_corner = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    h = np.arange(n) * 2 + 1
    lat_centre = np.stack(np.meshgrid(h, h, h, indexing="ij"), axis=-1).reshape(-1, 3)
    lat = np.concatenate([lat_corner, lat_centre])
    for start in range(0, len(tets), _CHUNK):
        part = tets[start:start + _CHUNK]
        p = lat[part]
        e1, e2, e3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
        det = np.einsum("ij,ij->i", e1, np.cross(e2, e3)) * _w_sign()
        flip = det < 0
        part[flip] = part[flip][:, [0, 1, 3, 2]]
    return tets


def is_default_field(f: str) -> bool:
    """Whether the formula is the Gaussian exp(-(x^2 + y^2 + z^2)) (spacing and ** ignored)."""
    text = f.replace(" ", "").replace("**", "^")
    return text in ("exp(-(x^2+y^2+z^2))", "exp(-x^2-y^2-z^2)")


def _hessian_norm_sq(rho2: np.ndarray) -> np.ndarray:
    """Spectral norm of the Hessian of exp(-|x|^2) at |x|^2 = rho2.

    The Hessian is exp(-rho^2) (4 x x^T - 2 I): eigenvalue (4 rho^2 - 2) exp(-rho^2) along x
    and -2 exp(-rho^2) twice across it.
    """
    # as a function of rho^2: decreasing on [0, 1], rising on [1, 3/2] to 4 exp(-3/2), then
    # decreasing, so its largest value on an interval is at an end or at 3/2
    return np.exp(-rho2) * np.maximum(2.0, np.abs(4.0 * rho2 - 2.0))


def _cell_shape_radius(xyz: np.ndarray, step: float) -> np.ndarray:
    """Smallest enclosing radius of each lattice cell (T, 4, 3), computed once per shape.

    Every cell of the grid is a translate of one of a few dozen shapes: key them by their
    corner offsets in half steps, exact integers on the grid.
    """
    offsets = np.rint((xyz[:, 1:] - xyz[:, :1]) * (2.0 / step)).astype(np.int64) + 2
    key = (offsets.reshape(len(xyz), -1) * (5 ** np.arange(9))).sum(axis=1)
    keys, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return enclosing_radius(xyz[first])[inverse.reshape(-1)]


def gaussian_bound(vertices: np.ndarray, tets: np.ndarray, step: float) -> float:
    """Rigorous bound on |f - linear interpolant| over the graph of exp(-|x|^2), which bounds the
    4D distance between mesh and graph (the vertical gap is at least that distance).

    For f in C^2 on a simplex T with corners v_i, the linear interpolant L satisfies
    |f(p) - L(p)| <= (1/2) M sum_i l_i(p) |v_i - p|^2 <= (1/2) M r^2 (Taylor's theorem with the
    integral remainder at p toward each corner, summed with the barycentric weights l_i, which
    cancel the first-order terms), with M the largest |Hessian| spectral norm on T and r the
    radius of T's smallest enclosing ball (Waldron, "The error in linear interpolation at the
    vertices of a simplex", SIAM J. Numer. Anal. 35, 1998). Per cell, M is the largest Hessian
    norm over |x| in [distance from 0 to the cell's box, its farthest corner].
    """
    error = 0.0
    for start in range(0, len(tets), _CHUNK):  # in chunks: the corners of 10^7 cells are GBs
        xyz = vertices[tets[start:start + _CHUNK]][:, :, :3]
        lo, hi = xyz.min(axis=1), xyz.max(axis=1)
        near = np.maximum(lo, np.minimum(hi, 0.0))  # the box's point nearest the origin
        rho2_min = np.einsum("ij,ij->i", near, near)
        rho2_max = np.einsum("ijk,ijk->ij", xyz, xyz).max(axis=1)
        m = np.maximum(_hessian_norm_sq(rho2_min), _hessian_norm_sq(rho2_max))
        m = np.maximum(m, _hessian_norm_sq(np.clip(1.5, rho2_min, rho2_max)))
        r = _cell_shape_radius(xyz, step)
        error = max(error, float((0.5 * m * r * r).max()))
    return error


def lattice_points(axis: np.ndarray, lattice: str) -> np.ndarray:
    """The (x, y, z) vertices of the lattice on the grid `axis` (the tets' numbering): the
    grid's corners, then for BCC its cube centres."""
    grids = [np.meshgrid(axis, axis, axis, indexing="ij")]
    if lattice == "bcc":
        mid = (axis[:-1] + axis[1:]) / 2
        grids.append(np.meshgrid(mid, mid, mid, indexing="ij"))
    return np.concatenate([np.stack([g.ravel() for g in grid], axis=1) for grid in grids])


def lattice_tets(n: int, lattice: str) -> np.ndarray:
    """The lattice's tetrahedra on an n^3 grid."""
    return bcc_graph_tets(n) if lattice == "bcc" else kuhn_graph_tets(n)


def cell_cubes(xyz: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell (T, 4, 3) of a lattice on the grid `axis`, the first and the last grid cube it
    meets along each axis (T, 3); every cell of either lattice meets at most two along one."""
    n = len(axis) - 1
    # vertices are grid points or cube centres: exact comparisons
    first = np.clip(np.searchsorted(axis, xyz.min(axis=1), side="right") - 1, 0, n - 1)
    last = np.clip(np.searchsorted(axis, xyz.max(axis=1), side="left") - 1, 0, n - 1)
    if np.any(last - first > 1):
        raise GeometryError("a graph cell spans more than two cubes of its grid")
    return first, last


@lru_cache(maxsize=16)
def _cube_radii_on(n: int, lattice: str) -> np.ndarray:
    """(n, n, n): per cube of an n^3 grid of unit step, the largest smallest-enclosing radius
    of the lattice cells that meet it."""
    axis = np.arange(n + 1, dtype=np.float64)
    xyz = lattice_points(axis, lattice)[lattice_tets(n, lattice)]
    radius = enclosing_radius(xyz)
    first, last = cell_cubes(xyz, axis)
    out = np.zeros((n, n, n))
    for i, j, k in itertools.product(*zip(first.T, last.T, strict=True)):
        np.maximum.at(out, (i, j, k), radius)
    return out


def cube_radii(n: int, lattice: str, step: float) -> np.ndarray:
    """`_cube_radii_on` for an n^3 grid of `step`. The lattices repeat from cube to cube, so the
    cells meeting a cube depend only on whether it lies first, inside or last along each axis:
    from n = 3 on, those 27 classes are read off the 3^3 grid."""
    if n <= 3:
        return _cube_radii_on(n, lattice) * step
    cls = np.ones(n, dtype=np.int64)
    cls[0], cls[-1] = 0, 2
    return _cube_radii_on(3, lattice)[np.ix_(cls, cls, cls)] * step


def formula_bound(tree, axis: np.ndarray, lattice: str) -> float | None:
    """Rigorous bound on |f - linear interpolant| for a user's field on the lattice over the
    grid `axis` (its coordinates along x, y and z), as `gaussian_bound` but with M from
    interval enclosures of f's Hessian (`intervals.hessian_norm_bound`); None where f is not
    known to be twice differentiable everywhere (abs or a pole inside a cube, or what the
    interval arithmetic does not cover).

    The enclosures are taken per cube of the grid: every cell lies in the one or two cubes it
    meets, so its M is at most the larger of theirs, and the largest (1/2) M r^2 over the cells
    is the largest over the cubes of (1/2) M times the square of the largest r of a cell
    meeting the cube (`cube_radii`). No cell is visited: a twelfth of the interval work of one
    box per cell, and the registry states the error of a resolution without building it.
    """
    n = len(axis) - 1
    lo, hi = axis[:-1], axis[1:]
    grid = [np.broadcast_to(a.reshape(shape), (n, n, n)).reshape(-1)
            for a in (lo, hi) for shape in ((-1, 1, 1), (1, -1, 1), (1, 1, -1))]
    radii = cube_radii(n, lattice, float(axis[1] - axis[0])).reshape(-1)
    error = 0.0
    for start in range(0, n ** 3, _BOX_CHUNK):
        part = slice(start, start + _BOX_CHUNK)
        m = hessian_norm_bound(tree, FIELD_VARIABLES, np.stack([g[part] for g in grid[:3]]),
                               np.stack([g[part] for g in grid[3:]]))
        if m is None or not np.all(np.isfinite(m)):
            return None
        error = max(error, float((0.5 * m * radii[part] ** 2).max()))
    return error


def field_error(n: int, f: str, extent: float, lattice: str = "bcc") -> tuple[float, str] | None:
    """(stated error, kind) of a user's field f on the n^3 grid without building the mesh, or
    None where only the mesh can tell (the default Gaussian's closed form, a sampled
    estimate)."""
    if is_default_field(f):
        return None
    axis = np.linspace(-extent, extent, n + 1)
    error = formula_bound(parse_expression(f, FIELD_VARIABLES), axis, lattice)
    return None if error is None else (error, "bound")


def gaussian_error_of(resolution: int, f: str = DEFAULT_FIELD, extent: float = 2.0) -> float:
    """The registry's stated error of `build_gaussian(resolution, f, extent)`."""
    known = field_error(parse_resolution(resolution, default=32, minimum=1, maximum=128), f,
                        positive("extent", extent))
    return known[0] if known is not None else build_gaussian(resolution, f, extent).error


def _sampled_error(field, vertices: np.ndarray, tets: np.ndarray) -> float:
    """Estimate: the largest |f - linear interpolation| at each cell's edge midpoints and
    centroid (it can miss the worst point of a cell, so it can under-state the error)."""
    error = 0.0
    for start in range(0, len(tets), _CHUNK):
        corners = vertices[tets[start:start + _CHUNK]]
        samples = [corners.mean(axis=1)] + [(corners[:, a] + corners[:, b]) / 2
                                            for a in range(4) for b in range(a + 1, 4)]
        for p in samples:
            exact = np.asarray(field(p[:, 0], p[:, 1], p[:, 2])).real
            error = max(error, float(np.abs(exact - p[:, 3]).max()))
    return error


def build_gaussian(resolution: int | None = None, f: str = DEFAULT_FIELD, extent: float = 2.0,
                   lattice: str = "bcc") -> Shape:
    """The graph of f over [-extent, extent]^3 on an n^3 cube grid: BCC tetrahedra (12 n^3 +
    12 n^2 cells on the corners and cube centres) or, with lattice='kuhn', Kuhn tetrahedra
    (6 n^3 on the corners), oriented so that each cell's 4D normal has w > 0 (a slice w = c is
    then wound outward around the region where f > c). Scalars: 'value' (= w).

    The error is a rigorous bound: in closed form for the default Gaussian
    (`gaussian_bound`), from interval enclosures of the Hessian for a user's field
    (`formula_bound`); where a field is not known to be twice differentiable on every cell, a
    sampled estimate (`_sampled_error`)."""
    n = parse_resolution(resolution, default=32, minimum=1, maximum=128)
    half = positive("extent", extent)
    if lattice not in ("bcc", "kuhn"):
        raise GeometryError(f"lattice must be 'bcc' or 'kuhn', got {lattice!r}")
    field = compile_expression(f, FIELD_VARIABLES)
    axis = np.linspace(-half, half, n + 1)
    xyz = lattice_points(axis, lattice)
    w = np.asarray(field(xyz[:, 0], xyz[:, 1], xyz[:, 2]), dtype=np.complex128)
    if w.shape != (len(xyz),):
        w = np.broadcast_to(w, (len(xyz),))
    if np.abs(w.imag).max() > 0 or not np.all(np.isfinite(w.real)):
        raise GeometryError(f"field {f!r} must be real and finite on [-{half}, {half}]^3")
    vertices = np.column_stack([xyz, w.real])
    tets = lattice_tets(n, lattice)
    if is_default_field(f):
        error, kind = gaussian_bound(vertices, tets, 2 * half / n), "bound"
        implicit = gaussian_graph_implicit()
    else:
        error, kind = field_error(n, f, half, lattice) or \
            (_sampled_error(field, vertices, tets), "estimate")
        implicit = graph_implicit(field)
    mesh = Mesh4(vertices, tets, {"value": vertices[:, 3].copy()}, name="gaussian")
    return Shape("gaussian", {"solid": mesh}, error, n, {"f": f, "extent": half},
                 error_kind=kind, implicit=implicit)
