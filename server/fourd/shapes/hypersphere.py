"""The 3-sphere of radius r: the tesseract's boundary lattice warped equiangularly onto S^3."""

from __future__ import annotations

import math

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.refine import sphere_implicit
from server.fourd.shapes._lattice import tesseract_boundary
from server.fourd.shapes.base import Shape, orient_outward, parse_resolution, positive
from server.fourd.transforms import cross4


def sphere3_mesh(resolution: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A unit 3-sphere as tetrahedra, outward: the tesseract's boundary lattice (48 r^3
    tetrahedra) pushed radially onto it, unwarped: the small spheres that thicken points."""
    n = int(resolution)
    if n < 1:
        raise GeometryError(f"3-sphere resolution must be >= 1, got {resolution}")
    lattice, tets, _, _ = tesseract_boundary(n)
    p = lattice * (2.0 / n) - 1.0
    vertices = p / np.linalg.norm(p, axis=1, keepdims=True)
    return vertices, orient_outward(vertices, tets, vertices[tets].mean(axis=1))


def _warp(lattice: np.ndarray, n: int, angle: float) -> np.ndarray:
    """Cube lattice -> cube points whose directions are evenly spread (tan warp of `angle`)."""
    u = lattice * (2.0 / n) - 1.0
    if angle <= 1e-9:
        return u
    return np.tan(u * angle) / math.tan(angle)


def hull_gap(vertices: np.ndarray, tets: np.ndarray, radius: float) -> np.ndarray:
    """Per tetrahedron: radius minus the distance from the origin to its affine 3-flat.

    For a tetrahedron inscribed in the sphere this bounds how far inside the sphere any of its
    points lies, so its maximum bounds the Hausdorff distance between mesh and sphere.
    """
    p = vertices[tets]
    x = cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    dist = np.abs(np.einsum("ij,ij->i", x, p[:, 0])) / np.linalg.norm(x, axis=1)
    return radius - dist


def build_3sphere(resolution: int | None = None, radius: float = 1.0) -> Shape:
    """The 3-sphere of `radius` with 48 n^3 near-uniform tetrahedra (n = resolution), outward.

    The stated error is a rigorous bound on the distance between mesh and sphere.
    """
    n = parse_resolution(resolution, default=8, maximum=64)
    r = positive("radius", radius)
    lattice, tets, _, _ = tesseract_boundary(n)
    p = _warp(lattice, n, math.pi / 4)
    vertices = r * p / np.linalg.norm(p, axis=1, keepdims=True)
    tets = orient_outward(vertices, tets, vertices[tets].mean(axis=1))
    error = float(hull_gap(vertices, tets, r).max())
    scalars = {"w": vertices[:, 3].copy()}
    mesh = Mesh4(vertices, tets, scalars, normals=vertices / r, name="3-sphere")
    return Shape("3-sphere", {"solid": mesh}, error, n, {"radius": r}, error_kind="bound",
                 implicit=sphere_implicit(r))

