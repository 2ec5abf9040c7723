"""`Shape`: what every object builder returns (its meshes, the error bound, the parameters)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.transforms import cross4


@dataclass(frozen=True, eq=False)
class Shape:
    """A built 4D object.

    `meshes` maps a part name to a Mesh4 of one cell dimension: "solid" (tetrahedra),
    "surface" or "faces" (triangles), "edges" (segments). `error` bounds the distance between
    the meshes and the exact object (0 for polytopes and sampled data); `error_kind` says how it
    was obtained ("exact", "bound" or "estimate"). `implicit`, for smooth 3-manifolds, lets a
    section's vertices be moved onto the exact object (`refine.refine_section`).
    """

    name: str
    meshes: dict[str, Mesh4]
    error: float
    resolution: int
    params: dict = field(default_factory=dict)
    smooth: bool = True
    error_kind: str = "bound"
    # F(points) -> (values, outward gradients), zero on the exact object (smooth 3-manifolds),
    # for `refine.refine_section`; None where the mesh is the object
    implicit: Callable | None = None
    # the bare surface of a thickened one (Steiner, flat torus, knotted sphere): for wireframe
    # and the paper's 3D comparison light; not a part (screens and slices get the tube)
    surface: Mesh4 | None = None
    # that surface's largest turn of the normal plane along an edge (radians): the tubes'
    # estimate counts it (`tube.tube_error`)
    normal_turn: float = 0.0
    # a polytope's facet (boundary cell) of each tetrahedron of the primary part: 4D light
    # shades each facet flat with its own normal (`normals.lit_part`); None where it is smooth
    facets: np.ndarray | None = None

    @property
    def primary(self) -> Mesh4:
        """The main part: the first mesh listed."""
        return next(iter(self.meshes.values()))

    @property
    def cells(self) -> int:
        """Cells of every part together: what a level of detail's cell budget counts."""
        return sum(len(m.cells) for m in self.meshes.values())


def orient_outward(vertices: np.ndarray, tets: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Tetrahedra reordered so cross4(p1-p0, p2-p0, p3-p0) has a positive dot with `direction`.

    `direction` is one outward reference vector per tetrahedron (e.g. its centroid for a
    star-shaped closed 3-manifold around the origin).
    """
    p = vertices[tets]
    x = cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    flip = np.einsum("ij,ij->i", x, direction) < 0
    out = tets.copy()
    out[flip, 2], out[flip, 3] = tets[flip, 3], tets[flip, 2]
    return out


def parse_resolution(resolution: object, default: int, minimum: int = 1, maximum: int = 4096
                     ) -> int:
    """A validated integer resolution."""
    if resolution is None:
        return default
    try:
        n = int(resolution)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"resolution must be an integer, got {resolution!r}") from exc
    if n != float(resolution) or not minimum <= n <= maximum:
        raise GeometryError(f"resolution must be an integer in {minimum}..{maximum}, got "
                            f"{resolution!r}")
    return n


def positive(name: str, value: object) -> float:
    """A parameter that must be a finite positive number."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"parameter {name} must be a number, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0:
        raise GeometryError(f"parameter {name} must be finite and > 0, got {value!r}")
    return v
