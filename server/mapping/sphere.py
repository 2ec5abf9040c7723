"""The head's room displacement to a point of the 3-sphere (Murata & Hashimoto §5.2).

A displacement p from home maps to the point reached by going |p| along the great circle of the
sphere of radius R that starts at (0, 0, 0, R) in the direction (p, 0). The functions here return
the *unit* vector n of that point (the sphere point is R * n); plain floats, because a 3-vector
in numpy costs more in allocation than in arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

# Below this |p|/R the sin(theta)/|p| factor is taken from its series: no 0/0 at home.
_SERIES_BELOW = 1e-6


def sphere_normal(px: float, py: float, pz: float, radius: float) -> Vec4:
    """Unit n = (sin(|p|/R) p/|p|, cos(|p|/R)) for the displacement p; (0, 0, 0, 1) at p = 0."""
    r = math.sqrt(px * px + py * py + pz * pz)
    theta = r / radius
    if theta < _SERIES_BELOW:
        k = (1.0 - theta * theta / 6.0) / radius
        c = 1.0 - 0.5 * theta * theta
    else:
        k = math.sin(theta) / r
        c = math.cos(theta)
    return (k * px, k * py, k * pz, c)


def sphere_point(p: np.ndarray | Vec3, radius: float) -> np.ndarray:
    """The point R * n of the sphere of radius R for the displacement p, as a (4,) float64 array."""
    px, py, pz = (float(v) for v in p)
    return radius * np.array(sphere_normal(px, py, pz, radius))


def geodesic_angle(a: Vec4 | np.ndarray, b: Vec4 | np.ndarray) -> float:
    """The angle in radians between two unit 4-vectors, accurate for tiny and near-pi angles."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    # atan2 of |a - b| and |a + b| halves: no loss of precision at 0 or pi, unlike acos(a.b).
    return 2.0 * math.atan2(float(np.linalg.norm(a - b)), float(np.linalg.norm(a + b)))


def radial_frame(px: float, py: float, pz: float, radius: float) -> np.ndarray:
    """The identity frame carried straight out along the radial great circle to the image of p.

    Rows e1, e2, e3, n: the rotation in the plane of w and p/|p| by |p|/R. This is the frame the
    transport gives for a walk in a straight line from home, so the difference between it and the
    transported frame is the holonomy of the path actually walked. Defined for every p (beyond
    pi R too), unlike anything computed from n alone.
    """
    r = math.sqrt(px * px + py * py + pz * pz)
    out = np.eye(4)
    if r == 0.0:
        return out
    u = np.array([px / r, py / r, pz / r])
    theta = r / radius
    c, s = math.cos(theta), math.sin(theta)
    out[:3, :3] += (c - 1.0) * np.outer(u, u)
    out[:3, 3] = -s * u
    out[3, :3] = s * u
    out[3, 3] = c
    return out
