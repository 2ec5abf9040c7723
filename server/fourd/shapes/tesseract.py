"""The tesseract [-h, h]^4: its 8 cubic cells as conforming tetrahedra, 24 squares, 32 edges."""

from __future__ import annotations

import numpy as np

from server.fourd.mesh import Mesh4
from server.fourd.shapes._lattice import tesseract_boundary
from server.fourd.shapes.base import Shape, orient_outward, parse_resolution, positive


def build_tesseract(resolution: int | None = None, size: float = 2.0) -> Shape:
    """The tesseract of edge `size` centred at the origin, each edge cut into `resolution` parts.

    The solid is the closed 3-manifold of its boundary cells (48 n^3 tetrahedra, outward, welded:
    its slices are closed), the faces its 24 squares (48 n^2 triangles), the edges its 32 edges
    (32 n segments). `facets` names each tetrahedron's cube, so 4D light shades the cubes flat.
    """
    n = parse_resolution(resolution, default=1, maximum=64)
    half = positive("size", size) / 2.0
    lattice, tets, tris, segs = tesseract_boundary(n)
    vertices = (lattice * (2.0 / n) - 1.0) * half
    tets = orient_outward(vertices, tets, vertices[tets].mean(axis=1))
    scalars = {"w": vertices[:, 3].copy()}
    meshes = {
        "solid": Mesh4(vertices, tets, scalars, name="tesseract"),
        "faces": Mesh4(vertices, tris, scalars, name="tesseract faces"),
        "edges": Mesh4(vertices, segs, scalars, name="tesseract edges"),
    }
    # tesseract_boundary lists the cubes' tetrahedra cube by cube, 6 n^3 each
    facets = np.repeat(np.arange(8), 6 * n**3)
    return Shape("tesseract", meshes, 0.0, n, {"size": 2 * half}, smooth=False,
                 error_kind="exact", facets=facets)
