"""The flat torus of Hanson & Heng: (cos u, sin u, cos v, sin v), two circles in orthogonal
planes."""

from __future__ import annotations

import math

import numpy as np

from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.parametric import parametric_surface


def build_flat_torus(resolution: int | None = None, r1: float = 1.0, r2: float = 1.0) -> Shape:
    """The flat torus (r1 cos u, r1 sin u, r2 cos v, r2 sin v): n x n grid, closed, with
    parameter scalars 'u' and 'v'."""
    n = parse_resolution(resolution, default=48, minimum=3, maximum=2048)
    a, b = positive("r1", r1), positive("r2", r2)

    def point(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.stack([a * np.cos(u), a * np.sin(u), b * np.cos(v), b * np.sin(v)], axis=-1)

    mesh, error = parametric_surface(point, n, n, (0.0, 2 * math.pi), (0.0, 2 * math.pi),
                                     "flat-torus")
    return Shape("flat-torus", {"surface": mesh}, error, n, {"r1": a, "r2": b},
                 error_kind="estimate")
