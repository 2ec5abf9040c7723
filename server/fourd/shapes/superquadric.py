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


def _to_surface(p: np.ndarray, g: float, r: float) -> np.ndarray:
    """Points scaled along their rays onto the superquadric."""
    f = np.sum(np.abs(p) ** g, axis=-1, keepdims=True)
    return p * (r / f) ** (1.0 / g)


def radial_error(points: np.ndarray, g: float, r: float) -> np.ndarray:
    """Distance along the ray from each point to the superquadric."""
    on = _to_surface(points, g, r)
    return np.linalg.norm(on - points, axis=-1)


def build_superquadric(resolution: int | None = None, g: float = 4.0, r: float = 1.0) -> Shape:
    """The superquadric of exponent g >= 1 and level r, 48 n^3 tetrahedra, outward.

    The error is estimated: the largest ray distance to the surface over each tetrahedron's
    edge midpoints, face centroids and centroid (vertices lie on the surface exactly).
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
    corners = vertices[tets]
    samples = [corners.mean(axis=1)]
    for a in range(4):
        for b in range(a + 1, 4):
            samples.append((corners[:, a] + corners[:, b]) / 2)
        samples.append((corners.sum(axis=1) - corners[:, a]) / 3)
    error = float(max(radial_error(s, g, r).max() for s in samples))
    scalars = {"w": vertices[:, 3].copy()}
    mesh = Mesh4(vertices, tets, scalars, name=f"superquadric g={g:g}")
    return Shape("superquadric", {"solid": mesh}, error, n, {"g": g, "r": r},
                 error_kind="estimate", implicit=superquadric_implicit(g, r))
