"""The superquadric |x|^g + |y|^g + |z|^g + |w|^g = r (Hanson Fig. 6): from the 3-sphere
(g = 2) toward the tesseract (g large)."""

from __future__ import annotations

import math

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.refine import superquadric_implicit
from server.fourd.shapes._lattice import tesseract_boundary
from server.fourd.shapes.base import Shape, orient_outward, parse_resolution, positive
from server.fourd.shapes.hypersphere import _warp
from server.fourd.transforms import cross4


def _to_surface(p: np.ndarray, g: float, r: float) -> np.ndarray:
    """Points scaled along their rays onto the superquadric."""
    f = np.sum(np.abs(p) ** g, axis=-1, keepdims=True)
    return p * (r / f) ** (1.0 / g)


def dual_norm(v: np.ndarray, g: float) -> np.ndarray:
    """The norm dual to the l^g norm, row-wise: l^q with 1/g + 1/q = 1 (l^inf for g = 1)."""
    a = np.abs(v)
    if g == 1.0:
        return a.max(axis=-1)
    q = g / (g - 1.0)
    top = a.max(axis=-1, keepdims=True)
    top = np.where(top > 0, top, 1.0)  # scaled by the largest entry: no overflow at large q
    return top[..., 0] * np.sum((a / top) ** q, axis=-1) ** (1.0 / q)


def cap_height(vertices: np.ndarray, tets: np.ndarray, g: float, r: float) -> np.ndarray:
    """Per tetrahedron, a bound on the distance from any of its points to the superquadric.

    For g >= 1 the body K = {sum |x_i|^g <= r} is convex, so a tetrahedron whose corners lie on
    its boundary lies inside K, in the 3-flat {n . x = c} (n its unit outward normal). From a
    point of it, the ray along n leaves K before n . x exceeds K's support value
    h(n) = max over K of n . x = r^(1/g) |n|_q (Hoelder, q the dual exponent), so the distance
    to the boundary is at most the cap's height h(n) - c (for the sphere: radius minus the
    flat's distance from the centre, `hypersphere.hull_gap`).
    """
    p = vertices[tets]
    x = cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    unit = x / np.linalg.norm(x, axis=1, keepdims=True)
    c = np.einsum("ij,ij->i", unit, p[:, 0])
    return r ** (1.0 / g) * dual_norm(unit, g) - c


def build_superquadric(resolution: int | None = None, g: float = 4.0, r: float = 1.0) -> Shape:
    """The superquadric of exponent g >= 1 and level r, 48 n^3 tetrahedra, outward.

    The error is a rigorous bound for every g >= 1 (`cap_height`): it needs only convexity,
    not the curvature, which is unbounded for 1 <= g < 2 (where a coordinate vanishes) and
    grows without limit toward the tesseract's edges as g grows.
    """
    n = parse_resolution(resolution, default=8, maximum=64)
    g = positive("g", g)
    if g < 1:
        raise GeometryError(f"superquadric exponent g must be >= 1 (convex), got {g}")
    r = positive("r", r)
    lattice, tets, _, _ = tesseract_boundary(n)
    # the equiangular warp evens out the sphere; toward the cube, the plain lattice already is
    p = _warp(lattice, n, (math.pi / 4) * min(1.0, 2.0 / g))
    vertices = _to_surface(p, g, r)
    tets = orient_outward(vertices, tets, vertices[tets].mean(axis=1))
    error = float(cap_height(vertices, tets, g, r).max())
    scalars = {"w": vertices[:, 3].copy()}
    mesh = Mesh4(vertices, tets, scalars, name=f"superquadric g={g:g}")
    return Shape("superquadric", {"solid": mesh}, error, n, {"g": g, "r": r},
                 error_kind="bound", implicit=superquadric_implicit(g, r))
