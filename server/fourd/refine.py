"""Moving section vertices onto the exact object: for smooth objects given implicitly
(F(p) = 0, gradient pointing outward), a few Newton steps inside the slicing hyperplane.

Cost is proportional to the section's vertices, not to the mesh. Topology, winding and scalars
are kept; normals become the exact ones (the gradient within the hyperplane). What remains is
the chord error of flat triangles between exact vertices.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from server.fourd.mesh import Mesh3

Implicit = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def refine_section(section: Mesh3, implicit: Implicit, frame: np.ndarray, depth: float,
                   steps: int = 3) -> Mesh3:
    """Section vertices (frame coordinates, hyperplane n . x = depth) moved onto F = 0."""
    if not len(section.vertices) or section.cell_size < 2:
        return section
    f3 = frame[:3]
    n = frame[3]
    p = section.vertices @ f3 + depth * n
    g_in = None
    for _ in range(steps):
        value, grad = implicit(p)
        g_in = grad - np.outer(grad @ n, n)  # the gradient within the hyperplane
        norm2 = np.einsum("ij,ij->i", g_in, g_in)
        ok = norm2 > 1e-24
        step = np.where(ok, value / np.where(ok, norm2, 1.0), 0.0)
        p = p - step[:, None] * g_in
    vertices = p @ f3.T
    normals = None
    if g_in is not None and section.cell_size == 3:
        n3 = g_in @ f3.T
        length = np.linalg.norm(n3, axis=1, keepdims=True)
        normals = n3 / np.where(length > 0, length, 1.0)
    return Mesh3.trusted(vertices, section.cells, section.scalars, normals, section.name)


def sphere_implicit(radius: float) -> Implicit:
    """|p|^2 - r^2."""
    def fn(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.einsum("ij,ij->i", p, p) - radius * radius, 2 * p
    return fn


def superquadric_implicit(g: float, r: float) -> Implicit:
    """sum |p_i|^g - r."""
    def fn(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = np.abs(p)
        return np.sum(a**g, axis=1) - r, g * np.sign(p) * a ** (g - 1)
    return fn


def graph_implicit(field: Callable[..., np.ndarray], h: float = 1e-6) -> Implicit:
    """w - f(x, y, z) with a central-difference gradient (outward for an upward-facing graph:
    within a slice w = c it points away from the region f > c)."""
    def fn(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        value = p[:, 3] - np.real(field(x, y, z))
        grad = np.empty_like(p)
        for axis, (dx, dy, dz) in enumerate(((h, 0, 0), (0, h, 0), (0, 0, h))):
            up = np.real(field(x + dx, y + dy, z + dz))
            down = np.real(field(x - dx, y - dy, z - dz))
            grad[:, axis] = -(up - down) / (2 * h)
        grad[:, 3] = 1.0
        return value, grad
    return fn
