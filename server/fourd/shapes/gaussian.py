"""The graph w = f(x, y, z) of a 3D scalar field (Murata & Hashimoto Fig. 8), by default the
Gaussian exp(-(x^2 + y^2 + z^2)): a 3-manifold of Kuhn tetrahedra over a cube grid."""

from __future__ import annotations

import itertools

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.refine import graph_implicit
from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.expressions import compile_expression

DEFAULT_FIELD = "exp(-(x^2 + y^2 + z^2))"
_CHUNK = 1 << 20


def kuhn_graph_tets(n: int) -> np.ndarray:
    """(6 n^3, 4) vertex indices of the Kuhn tetrahedra of an n^3 grid of (n + 1)^3 vertices
    (x-major), each wound so that the graph's 4D normal cross4(p1-p0, p2-p0, p3-p0) has w > 0.

    The w component is the 3D determinant of the tetrahedron's xyz edges, the sign of its axis
    permutation, so odd permutations swap their last two vertices: no geometry needed.
    """
    stride = ((n + 1) ** 2, n + 1, 1)
    i, j, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    base = (i * stride[0] + j * stride[1] + k * stride[2]).ravel()
    out = np.empty((6, len(base), 4), dtype=np.int64)
    for t, perm in enumerate(itertools.permutations(range(3))):
        offsets = np.cumsum([0] + [stride[a] for a in perm])
        inversions = sum(perm[a] > perm[b] for a in range(3) for b in range(a + 1, 3))
        if inversions % 2:
            offsets[[2, 3]] = offsets[[3, 2]]
        out[t] = base[:, None] + offsets[None, :]
    return out.reshape(-1, 4)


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
    tets = kuhn_graph_tets(n)
    error = 0.0
    for start in range(0, len(tets), _CHUNK):  # in chunks: the corners of 10^7 cells are GBs
        corners = vertices[tets[start:start + _CHUNK]]
        samples = [corners.mean(axis=1)] + [(corners[:, a] + corners[:, b]) / 2
                                            for a in range(4) for b in range(a + 1, 4)]
        for p in samples:
            exact = np.asarray(field(p[:, 0], p[:, 1], p[:, 2])).real
            error = max(error, float(np.abs(exact - p[:, 3]).max()))
    mesh = Mesh4(vertices, tets, {"value": vertices[:, 3].copy()}, name="gaussian")
    return Shape("gaussian", {"solid": mesh}, error, n, {"f": f, "extent": half},
                 error_kind="estimate", implicit=graph_implicit(field))
