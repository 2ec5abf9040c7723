"""Simplicial meshes: `Mesh4` (4D input of the core) and `Mesh3` (its 3D output).

A mesh holds cells of one dimension: 1 vertex per cell for points, 2 for segments (curves),
3 for triangles (surfaces), 4 for tetrahedra (solids and 3-manifolds). Objects with parts of
several dimensions (a tesseract's solid and its wireframe) are several meshes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CELL_NAMES = {1: "points", 2: "segments", 3: "triangles", 4: "tetrahedra"}


class GeometryError(ValueError):
    """A mesh, shape parameter or view the geometry core cannot work with; the message says why."""


def _check(vertices: np.ndarray, cells: np.ndarray, dim: int, scalars: dict, normals, kind: str):
    if vertices.ndim != 2 or vertices.shape[1] != dim:
        raise GeometryError(f"{kind} vertices must have shape (N, {dim}), got {vertices.shape}")
    if cells.ndim != 2 or cells.shape[1] not in CELL_NAMES:
        raise GeometryError(f"{kind} cells must have shape (M, 1..4), got {cells.shape}")
    if not np.all(np.isfinite(vertices)):
        raise GeometryError(f"{kind} has non-finite vertex coordinates")
    if cells.size and (cells.min() < 0 or cells.max() >= len(vertices)):
        raise GeometryError(
            f"{kind} cell index out of range 0..{len(vertices) - 1}: "
            f"min {cells.min()}, max {cells.max()}"
        )
    for name, values in scalars.items():
        if values.shape != (len(vertices),):
            raise GeometryError(
                f"{kind} scalar {name!r} must have shape ({len(vertices)},), got {values.shape}"
            )
    if normals is not None and normals.shape != vertices.shape:
        raise GeometryError(f"{kind} normals must have shape {vertices.shape}, got {normals.shape}")


@dataclass(frozen=True, eq=False)
class _Simplicial:
    """Storage and validation shared by Mesh4 and Mesh3, which differ only in dimension."""

    vertices: np.ndarray
    cells: np.ndarray
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    normals: np.ndarray | None = None  # (N, DIM) unit normals, where the object defines them
    name: str = ""

    DIM = 0

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        c = np.ascontiguousarray(self.cells, dtype=np.int64)
        if c.ndim == 1:
            c = c.reshape(-1, 1)
        s = {k: np.ascontiguousarray(a, dtype=np.float64) for k, a in self.scalars.items()}
        n = None if self.normals is None else np.ascontiguousarray(self.normals, np.float64)
        _check(v, c, self.DIM, s, n, f"{type(self).__name__} {self.name!r}")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "cells", c)
        object.__setattr__(self, "scalars", s)
        object.__setattr__(self, "normals", n)

    @property
    def cell_size(self) -> int:
        """Vertices per cell: 1 points, 2 segments, 3 triangles, 4 tetrahedra."""
        return self.cells.shape[1]

    @property
    def kind(self) -> str:
        """'points', 'segments', 'triangles' or 'tetrahedra'."""
        return CELL_NAMES[self.cell_size]

    @classmethod
    def trusted(cls, vertices: np.ndarray, cells: np.ndarray, scalars: dict | None = None,
                normals: np.ndarray | None = None, name: str = ""):
        """A mesh from arrays the geometry core has just produced, without re-validating them.

        For per-frame outputs (projection, slicing) whose validity follows from valid inputs;
        arrays are taken as they are (float64 / int64, contiguous where already so).
        """
        self = object.__new__(cls)
        # one update of the instance dict: the frozen dataclass refuses attribute assignment
        self.__dict__.update(vertices=vertices, cells=cells, scalars=dict(scalars or {}),
                             normals=normals, name=name)
        return self

    def with_vertices(self, vertices: np.ndarray, normals: np.ndarray | None = None):
        """The same topology, scalars and name on new vertex positions (and normals)."""
        return type(self)(vertices, self.cells, self.scalars, normals, self.name)


@dataclass(frozen=True, eq=False)
class Mesh4(_Simplicial):
    """A 4D simplicial mesh: float64 vertices (N, 4), int cells (M, k), per-vertex scalars."""

    DIM = 4


@dataclass(frozen=True, eq=False)
class Mesh3(_Simplicial):
    """A 3D simplicial mesh, the output of projection or slicing, as the screens draw it."""

    DIM = 3
