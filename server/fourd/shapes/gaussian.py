"""The graph w = f(x, y, z) of a 3D scalar field (Murata & Hashimoto Fig. 8), by default the
Gaussian exp(-(x^2 + y^2 + z^2)): a 3-manifold of Kuhn tetrahedra over a cube grid."""

from __future__ import annotations

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.refine import graph_implicit
from server.fourd.shapes._lattice import grid_index, grid_tets
from server.fourd.shapes.base import Shape, orient_outward, parse_resolution, positive
from server.fourd.shapes.expressions import compile_expression

DEFAULT_FIELD = "exp(-(x^2 + y^2 + z^2))"


def build_gaussian(resolution: int | None = None, f: str = DEFAULT_FIELD, extent: float = 2.0
                   ) -> Shape:
    """The graph of f over [-extent, extent]^3 on an n^3 grid (6 n^3 tetrahedra), oriented so
    that each cell's 4D normal has w > 0 (a slice w = c is then wound outward around the region
    where f > c). Scalars: 'value' (= w). The error is estimated: the largest |f - linear
    interpolation| at each tetrahedron's edge midpoints and centroid."""
    n = parse_resolution(resolution, default=32, minimum=1, maximum=128)
    half = positive("extent", extent)
    field = compile_expression(f, ("x", "y", "z"))
    axis = np.linspace(-half, half, n + 1)
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    w = np.asarray(field(x, y, z), dtype=np.complex128)
    if np.abs(w.imag).max() > 0 or not np.all(np.isfinite(w.real)):
        raise GeometryError(f"field {f!r} must be real and finite on [-{half}, {half}]^3")
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel(), w.real.ravel()], axis=1)
    tets = grid_index(grid_tets(n, n, n), (n + 1,) * 3)
    up = np.broadcast_to(np.array([0.0, 0, 0, 1]), (len(tets), 4))
    tets = orient_outward(vertices, tets, up)
    corners = vertices[tets]
    error = 0.0
    samples = [corners.mean(axis=1)] + [(corners[:, a] + corners[:, b]) / 2
                                        for a in range(4) for b in range(a + 1, 4)]
    for p in samples:
        exact = np.asarray(field(p[:, 0], p[:, 1], p[:, 2])).real
        error = max(error, float(np.abs(exact - p[:, 3]).max()))
    mesh = Mesh4(vertices, tets, {"value": vertices[:, 3].copy()}, name="gaussian")
    return Shape("gaussian", {"solid": mesh}, error, n, {"f": f, "extent": half},
                 error_kind="estimate", implicit=graph_implicit(field))
