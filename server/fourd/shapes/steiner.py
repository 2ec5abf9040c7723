"""The Steiner surface (Hanson & Heng, after Hilbert and Cohn-Vossen): an embedding of the real
projective plane in 4D, (u, v) in [0, pi) x [0, pi)."""

from __future__ import annotations

import math

import numpy as np

from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.parametric import parametric_surface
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
    mesh, error = parametric_surface(lambda u, v: steiner_point(u, v, s), n, n,
                                     (0.0, math.pi), (0.0, math.pi), "steiner")
    return tube_shape("steiner", mesh, error, n, {"scale": s}, radius, segments,
                      lambda u, v: steiner_tangents(u, v, s))
