"""The knotted sphere (Hanson & Heng, after Artin): an overhand-knotted arc in the half-space
h >= 0 with both ends on the plane h = 0, spun about that plane into the fourth dimension."""

from __future__ import annotations

import math

import numpy as np

from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.parametric import parametric_surface
from server.fourd.shapes.tube import tube_shape

_GAP = 0.35  # the part of the closed trefoil cut away near its top, in its parameter
_MARGIN = 0.6  # how far above the knot the spinning plane lies
_LEG = 0.15  # the share of the arc parameter spent on each straight leg up to the plane


def _trefoil(t: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t),
                     -np.sin(3 * t)], axis=-1)


def knot_arc(s: np.ndarray) -> np.ndarray:
    """The arc for s in [0, 1] as (a, b, h): h > 0 inside, h = 0 at both ends.

    The trefoil's lowest point in y (t = pi, y = -3) is unique; cutting a small piece there
    and running both ends straight down in y to the plane y = -3 - margin leaves a knotted
    arc (closing it along the plane, beyond everything else, gives back the trefoil).
    """
    s = np.asarray(s, dtype=np.float64)
    t0, t1 = math.pi + _GAP, 3 * math.pi - _GAP
    plane_y = -3.0 - _MARGIN
    mid = np.clip((s - _LEG) / (1 - 2 * _LEG), 0.0, 1.0)
    p = _trefoil(t0 + mid * (t1 - t0))
    start, end = _trefoil(np.array(t0)), _trefoil(np.array(t1))
    lead = np.clip(s / _LEG, 0.0, 1.0)[..., None]
    tail = np.clip((1 - s) / _LEG, 0.0, 1.0)[..., None]
    top_start = np.array([start[0], plane_y, start[2]])
    top_end = np.array([end[0], plane_y, end[2]])
    p = np.where(s[..., None] < _LEG, top_start + lead * (start - top_start), p)
    p = np.where(s[..., None] > 1 - _LEG, top_end + tail * (end - top_end), p)
    return np.stack([p[..., 0], p[..., 2], p[..., 1] - plane_y], axis=-1)


def build_knotted_sphere(resolution: int | None = None, scale: float = 1.0,
                         radius: float = 0.04, segments: int = 0) -> Shape:
    """The spun trefoil: (a, b, h cos theta, h sin theta) / 4 * scale, a closed triangle mesh of
    a knotted 2-sphere with 'u' (arc) and 'v' (spin angle) scalars; 4n x n grid. Thickened by
    default into a tube of `radius` (0: the bare surface); tangents by central differences
    (the arc has kinks where its legs meet the knot)."""
    n = parse_resolution(resolution, default=32, minimum=4, maximum=1024)
    k = positive("scale", scale) / 4.0

    def point(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        a, b, h = np.moveaxis(knot_arc(s), -1, 0)
        return k * np.stack([a, b, h * np.cos(theta), h * np.sin(theta) ], axis=-1)

    mesh, error = parametric_surface(point, 4 * n, n, (0.0, 1.0), (0.0, 2 * math.pi),
                                     "knotted-sphere")
    def tangents(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        h = 1e-6
        ds = (point(np.minimum(s + h, 1.0), theta) - point(np.maximum(s - h, 0.0), theta))
        ds /= (np.minimum(s + h, 1.0) - np.maximum(s - h, 0.0))[:, None]
        dt = (point(s, theta + h) - point(s, theta - h)) / (2 * h)
        return np.stack([ds, dt], axis=-2)

    return tube_shape("knotted-sphere", mesh, error, n, {"scale": scale}, radius, segments,
                      tangents)
