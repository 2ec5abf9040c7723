"""The Steiner surface (Hanson & Heng, after Hilbert and Cohn-Vossen): an embedding of the real
projective plane in 4D, (u, v) in [0, pi) x [0, pi)."""

from __future__ import annotations

import math

import numpy as np

from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.parametric import grid_interpolation_bound, parametric_surface
from server.fourd.shapes.tube import tube_shape


def steiner_point(u: np.ndarray, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """x = cos^2u cos^2v - sin^2u cos^2v, y = sin u cos u cos^2v, z = cos u sin v cos v,
    w = sin u sin v cos v."""
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    return scale * np.stack([cu**2 * cv**2 - su**2 * cv**2, su * cu * cv**2, cu * sv * cv,
                             su * sv * cv], axis=-1)


def steiner_tangents(u: np.ndarray, v: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Analytic (d/du, d/dv) of `steiner_point`, (N, 2, 4); d/du vanishes on v = pi/2."""
    c2u, s2u, c2v, s2v = np.cos(2 * u), np.sin(2 * u), np.cos(2 * v), np.sin(2 * v)
    cu, su, cv = np.cos(u), np.sin(u), np.cos(v)
    du = np.stack([-2 * s2u * cv**2, c2u * cv**2, -0.5 * su * s2v, 0.5 * cu * s2v], axis=-1)
    dv = np.stack([-s2v * c2u, -0.5 * s2u * s2v, cu * c2v, su * c2v], axis=-1)
    return scale * np.stack([du, dv], axis=-2)


def _cos2_max(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest cos^2 on each interval [a, b]: 1 where it holds a multiple of pi (cos^2 is
    monotone between its extremes), else the larger end."""
    holds = np.floor(b / math.pi) * math.pi >= a
    return np.where(holds, 1.0, np.maximum(np.cos(a) ** 2, np.cos(b) ** 2))


def _sin2_max(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _cos2_max(a - math.pi / 2, b - math.pi / 2)


def second_derivative_bound(u0: np.ndarray, u1: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                         scale: float) -> np.ndarray:
    """Bound on |D^2 X(h, h)| / |h|^2 of `steiner_point` on each box [u0,u1] x [v0,v1].

    |X_uu|^2 = cos^4 v (4 + 12 cos^2 2u) + sin^2 2v / 4, |X_uv|^2 = sin^2 2v (1 + 3 sin^2 2u)
    + cos^2 2v, |X_vv|^2 = cos^2 2v (1 + 3 cos^2 2u) + 4 sin^2 2v (times scale^2), each bounded
    term by term on the box; then |D^2 X(h, h)| <= (|h_u|, |h_v|) [[A, B], [B, C]] (|h_u|,
    |h_v|)^T <= lambda_max |h|^2.
    """
    c2u, s2u = _cos2_max(2 * u0, 2 * u1), _sin2_max(2 * u0, 2 * u1)
    cv, c2v, s2v = _cos2_max(v0, v1), _cos2_max(2 * v0, 2 * v1), _sin2_max(2 * v0, 2 * v1)
    a = np.sqrt(cv * cv * (4 + 12 * c2u) + s2v / 4)
    b = np.sqrt(s2v * (1 + 3 * s2u) + c2v)
    c = np.sqrt(c2v * (1 + 3 * c2u) + 4 * s2v)
    return scale * ((a + c) / 2 + np.sqrt(((a - c) / 2) ** 2 + b * b))


def build_steiner(resolution: int | None = None, scale: float = 1.0, radius: float = 0.05,
                  segments: int = 0) -> Shape:
    """The Steiner surface, thickened by default into a tube of `radius` (0: the bare surface).

    The surface is a closed triangle mesh (2 n^2 triangles before welding), with parameter
    scalars 'u' and 'v'. (u, v) ~ (u + pi, pi - v) and the circle v = pi/2 is one point, so
    the mesh is welded there: closed and non-orientable. Its tube (`shapes.tube`) is the
    circle bundle of its normal planes, a closed 3-manifold in 4D (`segments` circle samples,
    0: from the resolution)."""
    n = parse_resolution(resolution, default=48, minimum=4, maximum=1024)
    n += n % 2  # an even v count puts a grid row on the pole v = pi/2
    s = positive("scale", scale)
    mesh, moved = parametric_surface(lambda u, v: steiner_point(u, v, s), n, n,
                                     (0.0, math.pi), (0.0, math.pi), "steiner")
    step = math.pi / n
    u0, v0 = np.meshgrid(np.arange(n) * step, np.arange(n) * step, indexing="ij")
    bound = grid_interpolation_bound(second_derivative_bound(u0, u0 + step, v0, v0 + step, s),
                                     step, step) + moved
    return tube_shape("steiner", mesh, bound, n, {"scale": s}, radius, segments,
                      lambda u, v: steiner_tangents(u, v, s), surface_kind="bound")
