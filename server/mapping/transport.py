"""The transported 4D frame (e1, e2, e3, n): parallel transport along the image path on S^3.

From sample to sample the frame is turned by the rotation in the plane of the old and the new n
that takes one to the other (Murata's "incrementing the differential rotation according to the
movement"). n is then set to the new sphere point exactly, so it never drifts from the head, and
e1, e2, e3 are re-orthonormalised every few steps (Gram-Schmidt against n), which bounds the
rounding error whatever the length of the path.

`rotate_tangent` is written with + - * and `** 0.5` only, so the same kernel runs on floats (the
per-sample path) and on numpy arrays of many frames at once (the long-path tests).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

Vec4 = tuple[Any, Any, Any, Any]

# A step whose sine is below this is no rotation at all: the plane is not defined by rounding.
_NO_PLANE = 1e-13
# Steps with cos below this (wider than about 84 degrees) are split at their midpoint first, so
# the kernel's (1 + c) never loses precision; the mapper's sub-stepping keeps steps far smaller.
_SPLIT_COS = 0.1


def _dot(a: Vec4, b: Vec4) -> Any:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]


def rotate_tangent(rows: tuple[Vec4, ...], u: Vec4, v: Vec4) -> tuple[Vec4, ...]:
    """Apply the rotation in the plane (u, v) taking unit u to unit v to each row; return them.

    Requires u . v > -1 and u != v (callers check); elementwise, so arrays broadcast.
    """
    c = _dot(u, v)
    tx, ty, tz, tw = v[0] - c * u[0], v[1] - c * u[1], v[2] - c * u[2], v[3] - c * u[3]
    s = (tx * tx + ty * ty + tz * tz + tw * tw) ** 0.5
    inv = 1.0 / s
    tx, ty, tz, tw = tx * inv, ty * inv, tz * inv, tw * inv
    # cos - 1 from the sine: exact to rounding for the small steps that are the common case.
    cm1 = -s * s / (1.0 + c)
    out = []
    for e in rows:
        a = _dot(e, u)
        b = e[0] * tx + e[1] * ty + e[2] * tz + e[3] * tw
        ku = cm1 * a - s * b
        kt = s * a + cm1 * b
        out.append((e[0] + ku * u[0] + kt * tx, e[1] + ku * u[1] + kt * ty,
                    e[2] + ku * u[2] + kt * tz, e[3] + ku * u[3] + kt * tw))
    return tuple(out)


def orthonormalise_tangent(e1: Vec4, e2: Vec4, e3: Vec4, n: Vec4) -> tuple[Vec4, Vec4, Vec4]:
    """Gram-Schmidt of e1, e2, e3 against the unit n and each other (elementwise, arrays too)."""
    def minus(e: Vec4, k: Any, f: Vec4) -> Vec4:
        return (e[0] - k * f[0], e[1] - k * f[1], e[2] - k * f[2], e[3] - k * f[3])

    def unit(e: Vec4) -> Vec4:
        inv = 1.0 / _dot(e, e) ** 0.5
        return (e[0] * inv, e[1] * inv, e[2] * inv, e[3] * inv)

    e1 = unit(minus(e1, _dot(e1, n), n))
    e2 = minus(e2, _dot(e2, n), n)
    e2 = unit(minus(e2, _dot(e2, e1), e1))
    e3 = minus(e3, _dot(e3, n), n)
    e3 = minus(e3, _dot(e3, e1), e1)
    e3 = unit(minus(e3, _dot(e3, e2), e2))
    return e1, e2, e3


def orthonormality_error(frame: np.ndarray) -> float:
    """|| F F^T - I ||_F for one (4, 4) frame or the largest over a stack (..., 4, 4)."""
    f = np.asarray(frame, dtype=np.float64)
    gram = f @ np.swapaxes(f, -1, -2)
    err = np.sqrt(((gram - np.eye(4)) ** 2).sum(axis=(-1, -2)))
    return float(np.max(err))


class TransportedFrame:
    """A 4D orthonormal frame carried along a path on S^3 by parallel transport.

    Rows e1, e2, e3, n as plain float tuples; identity (x, y, z, w) at the start.
    """

    __slots__ = ("e1", "e2", "e3", "n", "steps", "_since_ortho", "reortho_every")

    def __init__(self, reortho_every: int = 8) -> None:
        self.reortho_every = max(1, int(reortho_every))
        self.reset()

    def reset(self) -> None:
        """Back to the identity frame at home."""
        self.e1: Vec4 = (1.0, 0.0, 0.0, 0.0)
        self.e2: Vec4 = (0.0, 1.0, 0.0, 0.0)
        self.e3: Vec4 = (0.0, 0.0, 1.0, 0.0)
        self.n: Vec4 = (0.0, 0.0, 0.0, 1.0)
        self.steps = 0
        self._since_ortho = 0

    def move_to(self, v: Vec4) -> None:
        """Transport the frame from its n to the unit 4-vector v along the great circle between."""
        u = self.n
        c = _dot(u, v)
        if c < _SPLIT_COS:
            # A wide step (the mapper sub-steps, so only direct callers get here): halve it.
            mx, my, mz, mw = u[0] + v[0], u[1] + v[1], u[2] + v[2], u[3] + v[3]
            norm = math.sqrt(mx * mx + my * my + mz * mz + mw * mw)
            if norm < 1e-6:
                # Exactly antipodal: no unique great circle. Go through e3, a tangent direction.
                mid = self.e3
            else:
                mid = (mx / norm, my / norm, mz / norm, mw / norm)
            self.move_to(mid)
            self.move_to(v)
            return
        tx, ty, tz, tw = v[0] - c * u[0], v[1] - c * u[1], v[2] - c * u[2], v[3] - c * u[3]
        if tx * tx + ty * ty + tz * tz + tw * tw > _NO_PLANE * _NO_PLANE:
            self.e1, self.e2, self.e3 = rotate_tangent((self.e1, self.e2, self.e3), u, v)
            self._since_ortho += 1
        else:
            self._since_ortho = self.reortho_every  # n changed by rounding only: tidy now
        self.n = v
        self.steps += 1
        if self._since_ortho >= self.reortho_every:
            self.e1, self.e2, self.e3 = orthonormalise_tangent(self.e1, self.e2, self.e3, v)
            self._since_ortho = 0

    def set_rows(self, rows: np.ndarray) -> None:
        """Replace the frame by the rows of a (4, 4) orthonormal array (re-orthonormalised)."""
        r = [tuple(float(x) for x in row) for row in np.asarray(rows, dtype=np.float64)]
        n = r[3]
        inv = 1.0 / math.sqrt(_dot(n, n))
        self.n = (n[0] * inv, n[1] * inv, n[2] * inv, n[3] * inv)
        self.e1, self.e2, self.e3 = orthonormalise_tangent(r[0], r[1], r[2], self.n)
        self._since_ortho = 0

    def as_list(self) -> list[float]:
        """The 16 entries, row-major."""
        return [*self.e1, *self.e2, *self.e3, *self.n]

    def as_array(self) -> np.ndarray:
        """The frame as a new (4, 4) float64 array, rows e1, e2, e3, n."""
        return np.array(self.as_list()).reshape(4, 4)
