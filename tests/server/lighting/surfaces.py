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
    """Hanson's Steiner surface on [0, pi]^2: mesh, analytic tangents (zero at v = pi/2)."""
    t = np.linspace(0.0, np.pi, n + 1)
    u, v = (a.reshape(-1) for a in np.meshgrid(t, t, indexing="ij"))
    cu, su, cv, sv = np.cos(u), np.sin(u), np.cos(v), np.sin(v)
    x = np.stack([cu**2 * cv**2 - su**2 * cv**2, su * cu * cv**2, cu * sv * cv, su * sv * cv], 1)
    pu = np.stack([-2 * np.sin(2 * u) * cv**2, np.cos(2 * u) * cv**2, -su * sv * cv,
                   cu * sv * cv], 1)
    pv = np.stack([-np.cos(2 * u) * np.sin(2 * v), -np.sin(2 * u) * np.sin(2 * v) / 2,
                   cu * np.cos(2 * v), su * np.cos(2 * v)], 1)
    mesh = Mesh4(x, grid_triangles(n + 1, n + 1, False, False), {"u": u, "v": v}, name="steiner")
    return mesh, np.stack([pu, pv], 1)


def tesseract_boundary(n: int, center=(0.0, 0.0, 0.0, 0.0), half: float = 1.0) -> Mesh4:
    """The boundary of an axis-aligned tesseract as Kuhn-split tetrahedra (n cubes per edge)."""
    grid = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    perms = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]])
    steps = np.eye(3, dtype=np.int64)[perms]
    path = np.concatenate([np.zeros((6, 1, 3), np.int64), np.cumsum(steps, axis=1)], axis=1)
    local = grid[:, None, None, :] + path[None]
    pts = []
    for axis in range(4):
        others = [i for i in range(4) if i != axis]
        for side in (0, n):
            p = np.zeros(local.shape[:-1] + (4,), dtype=np.int64)
            p[..., others] = local
            p[..., axis] = side
            pts.append(p.reshape(-1, 4))
    uniq, inv = np.unique(np.concatenate(pts), axis=0, return_inverse=True)
    verts = (uniq / n * 2.0 - 1.0) * half + np.asarray(center)
    return Mesh4(verts, inv.reshape(-1, 4), name="tesseract")
