"""The knotted sphere (Hanson & Heng, after Artin): an overhand-knotted arc in the half-space
h >= 0 with both ends on the plane h = 0, spun about that plane into the fourth dimension.

The arc is smooth but for two kinks, where its straight legs meet the knot. The arc's grid
has nodes on them, so each triangle lies over one smooth piece, and the surface's error is a
rigorous bound: X = k (a(s), b(s), h(s) cos t, h(s) sin t) has each component's Hessian
bounded entry by entry on each grid box (interval enclosures of a, b, h and their derivatives
on the arc's intervals, of cos and sin on the spin's), and a triangle's gap to X is at most
sqrt(sum_c ((1/8) e^T Q_c e)^2) for the box's extents e (as for the flat torus,
`shapes.flat_torus`).
"""

from __future__ import annotations

import math

import numpy as np

from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.expressions import parse_expression
from server.fourd.shapes.intervals import formula_jet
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


def arc_nodes(count: int) -> np.ndarray:
    """`count` + 1 arc parameters from 0 to 1, evenly spaced on each of the arc's three smooth
    pieces (legs and knot), with nodes on the two kinks between them."""
    leg = max(1, round(_LEG * count))
    middle = count - 2 * leg
    return np.concatenate([np.linspace(0.0, _LEG, leg + 1),
                           np.linspace(_LEG, 1 - _LEG, middle + 1)[1:],
                           np.linspace(1 - _LEG, 1.0, leg + 1)[1:]])


def _arc_formulas() -> list[tuple[float, float, tuple[str, str, str]]]:
    """(start, end, formulas of a, b, h in s) for each smooth piece of `knot_arc`."""
    t0, t1 = math.pi + _GAP, 3 * math.pi - _GAP
    plane_y = -3.0 - _MARGIN
    start, end = _trefoil(np.array(t0)), _trefoil(np.array(t1))
    t = f"({t0!r} + {(t1 - t0) / (1 - 2 * _LEG)!r} * (s - {_LEG!r}))"
    knot = (f"sin({t}) + 2 * sin(2 * {t})", f"-sin(3 * {t})",
            f"cos({t}) - 2 * cos(2 * {t}) + {-plane_y!r}")
    first = (repr(float(start[0])), repr(float(start[2])),
             f"s * {float(start[1] - plane_y) / _LEG!r}")
    last = (repr(float(end[0])), repr(float(end[2])),
            f"(1 - s) * {float(end[1] - plane_y) / _LEG!r}")
    return [(0.0, _LEG, first), (_LEG, 1 - _LEG, knot), (1 - _LEG, 1.0, last)]


def knotted_surface_bound(nodes: np.ndarray, spins: int, k: float) -> float:
    """The largest gap between X and its linear interpolant over the triangles of the grid of
    arc `nodes` by `spins` spin steps (module docstring), X scaled by k."""
    lo, hi = nodes[:-1], nodes[1:]
    # per arc interval, from the piece holding it: sup |a''|, |b''|, |h|, |h'|, |h''|
    sups = np.zeros((5, len(lo)))
    for p0, p1, formulas in _arc_formulas():
        inside = (lo >= p0 - 1e-12) & (hi <= p1 + 1e-12)
        box = (lo[inside][None], hi[inside][None])
        ja, jb, jh = (formula_jet(parse_expression(f, ("s",)), ("s",), *box) for f in formulas)
        for row, part in enumerate((ja.hess, jb.hess, jh.value, jh.grad, jh.hess)):
            sups[row, inside] = np.broadcast_to(part.magnitude(), (1,) * 2 + lo[inside].shape)
    a2, b2, h0, h1, h2 = sups[:, :, None]  # columns: arc intervals by spin intervals
    theta = np.linspace(0.0, 2 * math.pi, spins + 1)
    box = (theta[None, :-1], theta[None, 1:])
    c, sn = (formula_jet(parse_expression(f, ("t",)), ("t",), *box).value.magnitude()
             for f in ("cos(t)", "sin(t)"))
    es, et = (hi - lo)[:, None], 2 * math.pi / spins
    # e^T Q_c e per component: k a, k b, k h cos t, k h sin t
    parts = (a2 * es * es, b2 * es * es,
             h2 * c * es * es + 2 * h1 * sn * es * et + h0 * c * et * et,
             h2 * sn * es * es + 2 * h1 * c * es * et + h0 * sn * et * et)
    bound = float(np.sqrt(sum(part * part for part in parts)).max()) * k / 8.0
    return bound * (1 + 1e-9)


def build_knotted_sphere(resolution: int | None = None, scale: float = 1.0,
                         radius: float = 0.04, segments: int = 0) -> Shape:
    """The spun trefoil: (a, b, h cos theta, h sin theta) / 4 * scale, a closed triangle mesh of
    a knotted 2-sphere with 'u' (arc) and 'v' (spin angle) scalars; 4n x n grid (`arc_nodes`).
    Thickened by default into a tube of `radius` (0: the bare surface); tangents by central
    differences (the arc has kinks where its legs meet the knot)."""
    n = parse_resolution(resolution, default=32, minimum=4, maximum=1024)
    k = positive("scale", scale) / 4.0

    def point(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        a, b, h = np.moveaxis(knot_arc(s), -1, 0)
        return k * np.stack([a, b, h * np.cos(theta), h * np.sin(theta) ], axis=-1)

    nodes = arc_nodes(4 * n)
    mesh, moved = parametric_surface(point, 4 * n, n, (0.0, 1.0), (0.0, 2 * math.pi),
                                     "knotted-sphere", u_nodes=nodes)
    error = knotted_surface_bound(nodes, n, k) + moved
    def tangents(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        h = 1e-6
        ds = (point(np.minimum(s + h, 1.0), theta) - point(np.maximum(s - h, 0.0), theta))
        ds /= (np.minimum(s + h, 1.0) - np.maximum(s - h, 0.0))[:, None]
        dt = (point(s, theta + h) - point(s, theta - h)) / (2 * h)
        return np.stack([ds, dt], axis=-2)

    return tube_shape("knotted-sphere", mesh, error, n, {"scale": scale}, radius, segments,
                      tangents, surface_kind="bound")
