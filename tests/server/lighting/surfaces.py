"""Parametric test surfaces for the lighting tests (closed forms from Hanson & Heng)."""

from __future__ import annotations

import numpy as np

from server.fourd.mesh import Mesh4


def grid_triangles(nu: int, nv: int, wrap_u: bool, wrap_v: bool) -> np.ndarray:
    """Triangles of an nu x nv vertex grid (index i * nv + j), optionally periodic."""
    cu = nu if wrap_u else nu - 1
    cv = nv if wrap_v else nv - 1
    i, j = np.meshgrid(np.arange(cu), np.arange(cv), indexing="ij")

    def idx(a, b):
        return (a % nu) * nv + (b % nv)

    t1 = np.stack([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)], -1).reshape(-1, 3)
    t2 = np.stack([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)], -1).reshape(-1, 3)
    return np.concatenate([t1, t2])


def flat_torus(n: int = 24):
    """(cos u, sin u, cos v, sin v) / sqrt(2): the mesh and its analytic tangents (N, 2, 4)."""
    t = 2 * np.pi * np.arange(n) / n
    u, v = (a.reshape(-1) for a in np.meshgrid(t, t, indexing="ij"))
    z = np.zeros_like(u)
    x = np.stack([np.cos(u), np.sin(u), np.cos(v), np.sin(v)], 1) / np.sqrt(2)
    tu = np.stack([-np.sin(u), np.cos(u), z, z], 1) / np.sqrt(2)
    tv = np.stack([z, z, -np.sin(v), np.cos(v)], 1) / np.sqrt(2)
    mesh = Mesh4(x, grid_triangles(n, n, True, True), {"u": u, "v": v}, name="flat torus")
    return mesh, np.stack([tu, tv], 1)


def steiner(n: int = 24):
    """Hanson's Steiner surface on an unwelded [0, pi]^2 grid: mesh, analytic tangents.

    The row v = pi/2 is n + 1 coincident vertices at the origin, where d/du vanishes.
    """
    t = np.linspace(0.0, np.pi, n + 1)
    u, v = (a.reshape(-1) for a in np.meshgrid(t, t, indexing="ij"))
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    x = np.stack([cu**2 * cv**2 - su**2 * cv**2, su * cu * cv**2, cu * sv * cv, su * sv * cv], 1)
    mesh = Mesh4(x, grid_triangles(n + 1, n + 1, False, False), {"u": u, "v": v}, name="steiner")
    return mesh, steiner_tangents(u, v)


def tesseract(center=(0.0, 0.0, 0.0, 0.0), half: float = 1.0, resolution: int = 2) -> Mesh4:
    """The shapes registry's tesseract (boundary tetrahedra), scaled and moved."""
    from server.fourd.shapes import registry

    solid = registry.build("tesseract", resolution, size=2.0 * half).primary
    return Mesh4(solid.vertices + np.asarray(center, dtype=float), solid.cells, name="tesseract")


def steiner_tangents(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Analytic (d/du, d/dv) of Hanson's Steiner parametrisation, (N, 2, 4)."""
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    pu = np.stack([-2 * np.sin(2 * u) * cv**2, np.cos(2 * u) * cv**2, -su * sv * cv,
                   cu * sv * cv], 1)
    pv = np.stack([-np.cos(2 * u) * np.sin(2 * v), -np.sin(2 * u) * np.sin(2 * v) / 2,
                   cu * np.cos(2 * v), su * np.cos(2 * v)], 1)
    return np.stack([pu, pv], 1)
