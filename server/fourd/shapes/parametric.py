"""Triangulated parametric surfaces in 4D, welded where the parametrisation identifies points
(periodic seams, twisted gluings, collapsed poles), with a sampled error estimate."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from server.fourd.mesh import Mesh4
from server.fourd.shapes._lattice import periodic_grid, weld

WELD_TOL = 1e-7


def parametric_surface(fn: Callable[[np.ndarray, np.ndarray], np.ndarray], nu: int, nv: int,
                       u_range: tuple[float, float], v_range: tuple[float, float], name: str,
                       estimate: bool = True, u_nodes: np.ndarray | None = None
                       ) -> tuple[Mesh4, float]:
    """Mesh of (u, v) -> fn(u, v) (N, 4) on an nu x nv grid (`u_nodes`: its nu + 1 u values,
    else evenly spaced over u_range), and its estimated error.

    Points the map sends to the same place are merged and the triangles that collapse are
    dropped, so a closed surface comes out closed. The error is the largest distance between
    the surface and the mesh at each triangle's edge midpoints and centroid (in parameters);
    without `estimate` (a caller with a bound of its own, `grid_interpolation_bound`) it is not
    sampled and comes back NaN.
    """
    u = np.linspace(*u_range, nu + 1) if u_nodes is None else np.asarray(u_nodes, float)
    v = np.linspace(*v_range, nv + 1)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    uu, vv = uu.ravel(), vv.ravel()
    points = fn(uu, vv)
    tris = periodic_grid(nu, nv, wrap_u=False, wrap_v=False)
    error = _sampled_error(fn, uu[tris], vv[tris], points[tris]) if estimate else float("nan")
    scale = max(float(np.abs(points).max()), 1.0)
    welded, cells = weld(points, tris, WELD_TOL * scale)
    key = np.round(points / (WELD_TOL * scale)).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    scalars = {"u": uu[first], "v": vv[first]}
    # drop triangles that became duplicates of another (opposite sheets glued onto each other)
    srt = np.sort(cells, axis=1)
    _, keep = np.unique(srt, axis=0, return_index=True)
    cells = cells[np.sort(keep)]
    return Mesh4(welded, cells, scalars, name=name), error


def _sampled_error(fn: Callable[[np.ndarray, np.ndarray], np.ndarray], pu: np.ndarray,
                   pv: np.ndarray, pp: np.ndarray) -> float:
    """Largest distance between the surface and its triangles (parameter corners pu, pv,
    points pp, before welding) at the edge midpoints and centroids."""
    error = 0.0
    for wa in ((0.5, 0.5, 0), (0, 0.5, 0.5), (0.5, 0, 0.5), (1 / 3, 1 / 3, 1 / 3)):
        w = np.array(wa)
        linear = np.einsum("k,tkd->td", w, pp)
        error = max(error, float(np.linalg.norm(fn(pu @ w, pv @ w) - linear, axis=1).max()))
    return error


def grid_interpolation_bound(m: np.ndarray, du: float, dv: float) -> float:
    """(1/2) M r^2 over the right triangles of a du x dv parameter grid (r: half the
    hypotenuse, the smallest enclosing radius): the largest distance between a C^2 map and its
    linear interpolant on them, M bounding |D^2 X(h, h)| / |h|^2 per cell (Taylor at p toward
    each corner, weighted by the barycentric coordinates; Waldron, SIAM J. Numer. Anal. 35,
    1998)."""
    return float(0.5 * np.max(m) * (du * du + dv * dv) / 4.0)
