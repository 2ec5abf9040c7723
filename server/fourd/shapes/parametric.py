"""Triangulated parametric surfaces in 4D, welded where the parametrisation identifies points
(periodic seams, twisted gluings, collapsed poles); their error bounds come from the second
derivatives of each parametrisation."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from server.fourd.mesh import Mesh4
from server.fourd.shapes._lattice import periodic_grid, weld_index, welded_cells

#: Points closer than this (times the surface's size, at least 1) are merged.
WELD_TOL = 1e-7


def parametric_surface(fn: Callable[[np.ndarray, np.ndarray], np.ndarray], nu: int, nv: int,
                       u_range: tuple[float, float], v_range: tuple[float, float], name: str,
                       u_nodes: np.ndarray | None = None) -> tuple[Mesh4, float]:
    """Mesh of (u, v) -> fn(u, v) (N, 4) on an nu x nv grid (`u_nodes`: its nu + 1 u values,
    else evenly spaced over u_range), with each vertex's 'u' and 'v', and how far merging
    moved a grid point (an error bound adds it).

    Points the map sends to the same place are merged and the triangles that collapse are
    dropped, so a closed surface comes out closed.
    """
    u = np.linspace(*u_range, nu + 1) if u_nodes is None else np.asarray(u_nodes, float)
    v = np.linspace(*v_range, nv + 1)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    uu, vv = uu.ravel(), vv.ravel()
    points = fn(uu, vv)
    tris = periodic_grid(nu, nv, wrap_u=False, wrap_v=False)
    first, group = weld_index(points, WELD_TOL * max(float(np.abs(points).max()), 1.0))
    moved = float(np.linalg.norm(points[first][group] - points, axis=1).max(initial=0.0))
    cells = welded_cells(tris, group)
    # drop triangles that became duplicates of another (opposite sheets glued onto each other)
    srt = np.sort(cells, axis=1)
    _, keep = np.unique(srt, axis=0, return_index=True)
    cells = cells[np.sort(keep)]
    return Mesh4(points[first], cells, {"u": uu[first], "v": vv[first]}, name=name), moved


def grid_interpolation_bound(m: np.ndarray, du: float, dv: float) -> float:
    """(1/2) M r^2 over the right triangles of a du x dv parameter grid (r: half the
    hypotenuse, the smallest enclosing radius): the largest distance between a C^2 map and its
    linear interpolant on them, M bounding |D^2 X(h, h)| / |h|^2 per cell (Taylor at p toward
    each corner, weighted by the barycentric coordinates; Waldron, SIAM J. Numer. Anal. 35,
    1998)."""
    return float(0.5 * np.max(m) * (du * du + dv * dv) / 4.0)
