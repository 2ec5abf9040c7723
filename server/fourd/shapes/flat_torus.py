"""The flat torus of Hanson & Heng: (cos u, sin u, cos v, sin v), two circles in orthogonal
planes, and its tube.

Both come with a rigorous error bound. The tube is the image of
X(u, v, t) = ((r1 + r cos t) cos u, (r1 + r cos t) sin u, (r2 + r sin t) cos v,
(r2 + r sin t) sin v) (r = 0: the surface), and every cell of the mesh is the linear
interpolant of X over a parameter box of du x dv x dt (the torus's normal frame is parallel:
transport keeps every circle's phase, and each vertex lies on X). In coordinates turned to the
cell's centre (u_c, v_c) each component X_c of X has a Hessian bounded entry by entry over the
box by Q_c; by Taylor's theorem at a point p towards each corner, weighted by the barycentric
coordinates, |X_c(p) - L_c(p)| <= (1/2) sum_i l_i |d_i|^T Q_c |d_i| (d_i the corner's offset),
and the weighted second moments of the offsets are at most e_j e_k / 4 for the box's extents
e (Popoviciu, then Cauchy-Schwarz): the gap is at most sqrt(sum_c ((1/8) e^T Q_c e)^2).
"""

from __future__ import annotations

import math

import numpy as np

from server.fourd.mesh import Mesh4
from server.fourd.refine import flat_torus_tube_implicit
from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.intervals import cos_sin
from server.fourd.shapes.parametric import parametric_surface
from server.fourd.shapes.tube import check_radius, tube_segments, tube_shape

_ROUNDING = 1e-9  # relative margin for the rounding of the vertices and their parameters
_WINDOWS = 8  # circle phases per step the bound tries (any cell's lies in one)
_CHUNK = 1 << 16


def _box_bound(a: float, b: float, radius: float, extents: np.ndarray, t_lo: np.ndarray,
               t_hi: np.ndarray) -> np.ndarray:
    """The gap (module docstring) per parameter box: extents (..., 3) in (u, v, t), the circle
    phase running over [t_lo, t_hi]."""
    r = radius
    cos, sin = cos_sin(t_lo, t_hi)  # over the phases
    cmin, cmax, smin, smax = cos.lo, cos.hi, sin.lo, sin.hi
    c, s = np.maximum(cmax, -cmin), np.maximum(smax, -smin)  # sup |cos t|, sup |sin t|
    ring1 = np.maximum(np.abs(a + r * cmax), np.abs(a + r * cmin))  # sup |r1 + r cos t|
    ring2 = np.maximum(np.abs(b + r * smax), np.abs(b + r * smin))
    eu, ev, et = np.moveaxis(extents, -1, 0)
    # |sin| of the angle from the cell's centre (cosines at most 1)
    su, sv = np.sin(np.minimum(eu, np.pi) / 2), np.sin(np.minimum(ev, np.pi) / 2)
    # e^T Q_c e for the components r1 cos, r1 sin (about u_c), r2 cos, r2 sin (about v_c)
    parts = (ring1 * eu * eu + r * c * et * et + 2 * r * s * su * eu * et,
             ring1 * su * eu * eu + r * c * su * et * et + 2 * r * s * eu * et,
             ring2 * ev * ev + r * s * et * et + 2 * r * c * sv * ev * et,
             ring2 * sv * ev * ev + r * s * sv * et * et + 2 * r * c * ev * et)
    return np.sqrt(sum(part * part for part in parts)) / 8.0


def _windowed_bound(a: float, b: float, radius: float, extents: np.ndarray) -> float:
    """The largest gap over cells whose parameter boxes span at most `extents` (u, v, t),
    whatever circle phase they start at, with a margin for rounding."""
    dt = float(extents[2])
    # a cell's phases [t0, t0 + dt] lie in one of these windows, each widened by its spacing
    count = _WINDOWS * math.ceil(2 * math.pi / dt) if dt > 0 else 0
    t_lo = np.arange(count + 1) * (dt / _WINDOWS)
    t_hi = t_lo + dt * (1 + 1 / _WINDOWS)
    bound = float(_box_bound(a, b, radius, extents, t_lo, t_hi).max())
    return bound * (1 + _ROUNDING) + _ROUNDING * (max(a, b) + radius)


def flat_torus_error(n: int, a: float, b: float, radius: float, segments: int) -> float:
    """The stated error of the flat torus on an n x n grid (radius 0: the surface), or of its
    tube with `segments` circle samples: a rigorous bound (module docstring)."""
    step = 2 * math.pi / n
    return _windowed_bound(a, b, radius,
                           np.array([step, step, 2 * math.pi / segments if radius > 0 else 0.0]))


def tube_parameter_extents(solid: Mesh4, a: float, b: float, radius: float
                           ) -> tuple[np.ndarray, float]:
    """(the largest parameter extents (u, v, t) of a built tube's cells, how far a vertex sits
    from X at its parameters): every vertex's (u, v) is its surface vertex's, t comes from its
    exact normal, and a cell's box is unwrapped about its first corner (periodic)."""
    p, nrm = solid.vertices, solid.normals
    u, v = solid.scalars["u"], solid.scalars["v"]
    # the normal is cos t n1 + sin t n2, n1 = (cos u, sin u, 0, 0), n2 = (0, 0, cos v, sin v)
    t = np.arctan2(nrm[:, 2] * np.cos(v) + nrm[:, 3] * np.sin(v),
                   nrm[:, 0] * np.cos(u) + nrm[:, 1] * np.sin(u))
    ring1, ring2 = a + radius * np.cos(t), b + radius * np.sin(t)
    on = np.stack([ring1 * np.cos(u), ring1 * np.sin(u), ring2 * np.cos(v), ring2 * np.sin(v)],
                  axis=1)
    off = float(np.linalg.norm(on - p, axis=1).max(initial=0.0))
    extents = np.zeros(3)
    two_pi = 2 * np.pi
    for c0 in range(0, len(solid.cells), _CHUNK):  # bounded, cache-sized temporaries
        corners = solid.cells[c0:c0 + _CHUNK].T
        for j, values in enumerate((u, v, t)):
            # corner-major rows: pairwise extremes of whole rows (a reduction along rows of 4
            # runs several times slower), offsets from the first corner taken modulo 2 pi
            c = np.take(values, corners)
            d = c[1:] - c[0]
            d -= two_pi * np.round(d * (1 / two_pi))
            hi = np.maximum(np.maximum(d[0], d[1]), np.maximum(d[2], 0.0))
            lo = np.minimum(np.minimum(d[0], d[1]), np.minimum(d[2], 0.0))
            extents[j] = max(extents[j], float((hi - lo).max(initial=0.0)))
    return extents, off


def flat_torus_error_of(resolution: int, r1: float = 1.0, r2: float = 1.0,
                        radius: float = 0.1, segments: int = 0) -> float:
    """The flat torus's stated error at a resolution without building it (the registry's
    error_of)."""
    n = parse_resolution(resolution, default=48, minimum=3, maximum=2048)
    a, b, r = positive("r1", r1), positive("r2", r2), check_radius(radius)
    surface = flat_torus_error(n, a, b, 0.0, 0)
    return flat_torus_error(n, a, b, r, tube_segments(r, surface, segments))


def build_flat_torus(resolution: int | None = None, r1: float = 1.0, r2: float = 1.0,
                     radius: float = 0.1, segments: int = 0) -> Shape:
    """The flat torus (r1 cos u, r1 sin u, r2 cos v, r2 sin v), thickened by default into a
    tube of `radius` (0: the bare surface, an n x n grid, closed, with scalars 'u', 'v')."""
    n = parse_resolution(resolution, default=48, minimum=3, maximum=2048)
    a, b = positive("r1", r1), positive("r2", r2)

    def point(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.stack([a * np.cos(u), a * np.sin(u), b * np.cos(v), b * np.sin(v)], axis=-1)

    mesh, moved = parametric_surface(point, n, n, (0.0, 2 * math.pi), (0.0, 2 * math.pi),
                                     "flat-torus")
    surface_error = flat_torus_error(n, a, b, 0.0, 0)
    if moved > _ROUNDING * max(a, b):  # the seams' welds: rounding, within the margin
        surface_error += moved

    def tangents(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        zero = np.zeros_like(u)
        du = np.stack([-a * np.sin(u), a * np.cos(u), zero, zero], axis=-1)
        dv = np.stack([zero, zero, -b * np.sin(v), b * np.cos(v)], axis=-1)
        return np.stack([du, dv], axis=-2)

    def tube_bound(solid: Mesh4, k: int) -> float:
        # the a-priori bound (what error_of states), checked on the built tube: cells wider
        # than a grid step (a frame that turned) or vertices off X get the bound they need
        r = check_radius(radius)
        stated = flat_torus_error(n, a, b, r, k)
        steps = np.array([2 * math.pi / n, 2 * math.pi / n, 2 * math.pi / k])
        extents, off = tube_parameter_extents(solid, a, b, r)
        if np.all(extents <= steps * (1 + _ROUNDING)) and off <= _ROUNDING * (max(a, b) + r):
            return stated
        return max(stated, _windowed_bound(a, b, r, np.maximum(extents, steps)) + off)

    return tube_shape("flat-torus", mesh, surface_error, n,
                      {"r1": a, "r2": b}, radius, segments, tangents, surface_kind="bound",
                      tube_bound=tube_bound,
                      implicit=flat_torus_tube_implicit(a, b, check_radius(radius)))
