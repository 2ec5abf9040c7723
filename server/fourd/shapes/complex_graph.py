"""The graph (z, w) = f(x + i y) of a complex function (Murata & Hashimoto Fig. 9), by default
1/z: a surface in 4D, cut where |f| exceeds a bound so that a pole never yields inf or NaN."""

from __future__ import annotations

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.projection import CLIP_TABLES, LOCAL_EDGES
from server.fourd.shapes._lattice import enclosing_radius, periodic_grid
from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.expressions import compile_expression, parse_expression
from server.fourd.shapes.intervals import complex_derivative_bounds

_BOX_CHUNK = 1 << 16  # triangles per interval evaluation


def _modulus(fn, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    value = np.asarray(fn(x + 1j * y), dtype=np.complex128)
    mod = np.abs(value)
    mod = np.where(np.isfinite(mod), mod, np.inf)
    return value, mod


def is_reciprocal(f: str) -> bool:
    """Whether the formula is 1/z (spacing ignored)."""
    return f.replace(" ", "").replace("**", "^") in ("1/z", "z^-1", "z^(-1)")


def _origin_distance(tri: np.ndarray) -> np.ndarray:
    """Distance from 0 to each triangle (T, 3, 2) of the plane (0 where it holds 0)."""
    dist2 = np.full(len(tri), np.inf)
    sides = []
    for i in range(3):
        ax, ay = tri[:, i, 0], tri[:, i, 1]
        ex, ey = tri[:, (i + 1) % 3, 0] - ax, tri[:, (i + 1) % 3, 1] - ay
        t = np.clip(-(ax * ex + ay * ey) / np.maximum(ex * ex + ey * ey, 1e-300), 0.0, 1.0)
        nx, ny = ax + t * ex, ay + t * ey
        dist2 = np.minimum(dist2, nx * nx + ny * ny)
        sides.append(ax * ey - ay * ex)  # which side of this edge 0 lies on
    s0, s1, s2 = sides
    area = s0 + s1 + s2  # twice the signed area: a flat triangle holds 0 only on an edge
    inside = (area != 0) & (((s0 >= 0) & (s1 >= 0) & (s2 >= 0))
                            | ((s0 <= 0) & (s1 <= 0) & (s2 <= 0)))
    return np.where(inside, 0.0, np.sqrt(dist2))


def reciprocal_bound(vertices: np.ndarray, cells: np.ndarray, cut: float) -> float:
    """Rigorous bound on the distance from the mesh of (z, 1/z) to that graph kept where
    |1/z| <= cut.

    Per triangle T (corners on the graph, at distance d from the pole): the linear interpolant
    of a C^2 map misses it by at most (1/2) M r^2, M the largest |second derivative| on T and
    r the radius of T's smallest enclosing ball (Taylor at p toward each corner, weighted by
    the barycentric coordinates; Waldron, SIAM J. Numer. Anal. 35, 1998). For a holomorphic f
    the second derivative along h is f'' h^2, so M = max |f''| = 2 / d^3. That is the gap in
    the value (z fixed), which bounds the 4D distance. A triangle that dips inside |z| < 1/cut
    (a chord across the cut circle) adds the walk from there to the kept part: radially out
    by delta = 1/cut - d, along which the graph moves by at most delta sqrt(1 + 1/d^4). A
    triangle over the pole has no bound (inf).
    """
    tri = vertices[cells][:, :, :2]
    d = _origin_distance(tri)
    r = enclosing_radius(tri)
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.where(d > 0, r * r / np.maximum(d, 1e-300) ** 3, np.inf)
        delta = np.maximum(1.0 / cut - d, 0.0)
        walk = np.where(delta > 0, delta * np.sqrt(1.0 + 1.0 / np.maximum(d, 1e-300) ** 4), 0.0)
    return float((gap + walk).max())


def formula_bound(tree, vertices: np.ndarray, cells: np.ndarray, cut: float, extent: float
                  ) -> float | None:
    """Rigorous bound on the distance from the mesh of (z, f(z)) to that graph kept where
    |f| <= cut, for a holomorphic formula f; None where unknown (f not holomorphic, a pole or
    a branch point too close, or a cut triangle at the domain's edge).

    Per triangle, as `reciprocal_bound`: the gap in the value is at most (1/2) M r^2 with M >=
    |f''| on its box (interval enclosures, `intervals.complex_derivative_bounds`). Where the
    box may reach |f| > cut, a point of the triangle can lie beyond the kept part: there |f| <=
    cut + gap (the interpolant of values within the cut is, and f is within the gap of it), and
    |f| falls at the rate |f'| >= m along its steepest descent, so |f| = cut is reached within
    gap / m, on a graph path no steeper than max |f'| (both on the box widened by r and a
    hair, which the path stays in while gap / m is within that, and which must stay inside the
    domain; the vertices' own rounding past the cut is added to the gap there).
    """
    # the vertices' values lie within the cut up to the rounding of |f| (the walk starts there)
    over = max(float(np.hypot(vertices[:, 2], vertices[:, 3]).max()) - cut, 0.0) + 1e-12 * cut
    error = 0.0
    for start in range(0, len(cells), _BOX_CHUNK):  # bounded temporaries: jets of 12 arrays
        tri = vertices[cells[start:start + _BOX_CHUNK]][:, :, :2]
        part = _triangle_bound(tree, tri, cut, extent, over)
        if part is None:
            return None
        error = max(error, part)
    return error


def _triangle_bound(tree, tri: np.ndarray, cut: float, extent: float, over: float
                    ) -> float | None:
    """`formula_bound` over the triangles (T, 3, 2), their vertices' |f| <= cut + over. The
    triangles whose bound is missing, and the worst few (near a pole, where the enclosures are
    loosest: those above half the largest, at most 1 in 50), are bounded again on their boxes
    cut into 4 x 4 pieces."""
    lo, hi = tri.min(axis=1).T, tri.max(axis=1).T
    r = enclosing_radius(tri)
    gaps = _cell_gaps(tree, lo, hi, r, cut, extent, over, 1)
    if gaps is None:
        return None
    known = np.where(np.isfinite(gaps), gaps, 0.0)
    worst = np.argsort(known)[-max(1, len(known) // 50):]
    worst = worst[known[worst] >= 0.5 * known.max(initial=0.0)]
    again = np.union1d(np.flatnonzero(~np.isfinite(gaps)), worst)
    if len(again):
        finer = _cell_gaps(tree, lo[:, again], hi[:, again], r[again], cut, extent, over, 4)
        gaps[again] = np.fmin(gaps[again], finer)  # both hold: the smaller, or the one known
    return float(gaps.max()) if np.all(np.isfinite(gaps)) else None


def _cell_gaps(tree, lo: np.ndarray, hi: np.ndarray, r: np.ndarray, cut: float, extent: float,
               over: float, split: int) -> np.ndarray | None:
    """Per triangle (boxes [lo, hi], enclosing radii r) its bound, NaN where none is known;
    None where the formula is not covered."""
    bounds = complex_derivative_bounds(tree, "z", lo, hi, split)
    if bounds is None:
        return None
    top, _, _, second = bounds
    with np.errstate(all="ignore"):  # overflow or a zero slope: no bound there (inf, NaN)
        gap = 0.5 * second * r * r
        dip = np.flatnonzero(top > cut)
        if len(dip):
            g, reach = gap[dip], r[dip] + 1e-9 * extent  # room for a sliver's walk too
            wide_lo, wide_hi = lo[:, dip] - reach, hi[:, dip] + reach
            inside = (wide_lo.min(axis=0) >= -extent) & (wide_hi.max(axis=0) <= extent)
            _, least, most, _ = complex_derivative_bounds(tree, "z", wide_lo, wide_hi, split)
            walk = (g + over) / least
            ok = inside & (walk <= reach)
            gap[dip] = np.where(ok, g + walk * np.sqrt(1.0 + most * most), np.nan)
    return gap


def _sampled_error(fn, vertices: np.ndarray, cells: np.ndarray) -> float:
    """Estimate: the largest gap between graph and mesh at the kept triangles' edge midpoints
    and centroids (it can miss a triangle's worst point)."""
    corners = vertices[cells]
    error = 0.0
    for wts in ((0.5, 0.5, 0), (0, 0.5, 0.5), (0.5, 0, 0.5), (1 / 3, 1 / 3, 1 / 3)):
        p = np.einsum("k,tkd->td", np.array(wts), corners)
        exact, _ = _modulus(fn, p[:, 0], p[:, 1])
        gap = np.hypot(exact.real - p[:, 2], exact.imag - p[:, 3])
        error = max(error, float(np.nanmax(np.where(np.isfinite(gap), gap, 0.0))))
    return error


def build_complex(resolution: int | None = None, f: str = "1/z", cut: float = 4.0,
                  extent: float = 2.0) -> Shape:
    """The graph of f over [-extent, extent]^2 (n x n squares, 2 triangles each), kept where
    |f| <= cut. Triangles crossing |f| = cut are clipped there (the crossing found on the true
    |f| by bisection along each edge). Scalars: 'x' (Murata colours by it), 'u', 'v', 'modulus'.
    The error is a rigorous bound: in closed form for 1/z (`reciprocal_bound`), from interval
    enclosures for another holomorphic f (`formula_bound`); where that gives none, a sampled
    estimate (`_sampled_error`), which can under-state it."""
    n = parse_resolution(resolution, default=64, minimum=2, maximum=2048)
    bound = positive("cut", cut)
    half = positive("extent", extent)
    fn = compile_expression(f, ("z",))
    axis = np.linspace(-half, half, n + 1)
    xx, yy = np.meshgrid(axis, axis, indexing="ij")
    x, y = xx.ravel(), yy.ravel()
    _, mod = _modulus(fn, x, y)
    tris = periodic_grid(n, n, wrap_u=False, wrap_v=False)
    inside = mod[tris] <= bound
    count = inside.sum(axis=1)
    keep = tris[count == 3]
    crossing = np.flatnonzero((count > 0) & (count < 3))
    px, py = [x], [y]
    cells = [keep]
    if len(crossing):
        cc = tris[crossing]
        pairs = np.array(LOCAL_EDGES[3])
        a, b = cc[:, pairs[:, 0]], cc[:, pairs[:, 1]]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = lo * len(x) + hi
        code = (inside[crossing] * np.array([1, 2, 4])).sum(axis=1)
        out_cells, used = [], []
        for case, table in CLIP_TABLES[3].items():
            rows = np.flatnonzero(code == case)
            if len(rows):
                ids = np.concatenate([cc[rows], -1 - key[rows]], axis=1)
                out = ids[:, table].reshape(-1, 3)
                out_cells.append(out)
                used.append(-1 - out[out < 0])
        out = np.concatenate(out_cells)
        keys = np.unique(np.concatenate(used))
        ea, eb = keys // len(x), keys % len(x)
        # the end inside the bound, and the end beyond it, then bisect on the true |f|
        ins_a = mod[ea] <= bound
        pin, pout = np.where(ins_a, ea, eb), np.where(ins_a, eb, ea)
        t_in, t_out = np.zeros(len(keys)), np.ones(len(keys))
        for _ in range(48):
            t = (t_in + t_out) / 2
            _, m = _modulus(fn, x[pin] + t * (x[pout] - x[pin]), y[pin] + t * (y[pout] - y[pin]))
            ok = m <= bound
            t_in, t_out = np.where(ok, t, t_in), np.where(ok, t_out, t)
        neg = out < 0
        out[neg] = len(x) + np.searchsorted(keys, -1 - out[neg])
        px.append(x[pin] + t_in * (x[pout] - x[pin]))
        py.append(y[pin] + t_in * (y[pout] - y[pin]))
        cells.append(out)
    x, y = np.concatenate(px), np.concatenate(py)
    value, mod = _modulus(fn, x, y)
    cells = np.concatenate(cells)
    used = np.unique(cells)
    if not len(used):
        raise GeometryError(f"|{f}| exceeds the cut {bound} everywhere on the domain")
    remap = np.full(len(x), -1)
    remap[used] = np.arange(len(used))
    x, y, value, mod, cells = x[used], y[used], value[used], mod[used], remap[cells]
    if not np.all(np.isfinite(value)) or mod.max() > bound * (1 + 1e-6):
        raise GeometryError(f"{f} is not finite on the kept part of the domain")
    vertices = np.stack([x, y, value.real, value.imag], axis=1)
    error, kind = None, "bound"
    if is_reciprocal(f):
        error = reciprocal_bound(vertices, cells, bound)
    else:
        error = formula_bound(parse_expression(f, ("z",)), vertices, cells, bound, half)
    if error is None:
        error, kind = _sampled_error(fn, vertices, cells), "estimate"
    scalars = {"x": x.copy(), "u": x.copy(), "v": y.copy(), "modulus": mod}
    mesh = Mesh4(vertices, cells, scalars, name=f"complex {f}")
    return Shape("complex", {"surface": mesh}, error, n,
                 {"f": f, "cut": bound, "extent": half}, error_kind=kind)
