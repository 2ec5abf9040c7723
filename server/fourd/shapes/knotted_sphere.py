"""The knotted sphere (Hanson & Heng, after Artin): an overhand-knotted arc in the half-space
h >= 0 with both ends on the plane h = 0, spun about that plane into the fourth dimension.

The arc is a trefoil cut open near its lowest point, each end bent down by a cubic blend
(matching the trefoil's tangent) into a straight leg that meets the plane at a right angle, so
the arc's tangent turns continuously (the pieces meet with one tangent direction; the curvature
jumps at the four joints) and the spun surface has no crease, flat at its two poles. The arc's
grid has nodes on the joints, so each triangle lies over one smooth piece, and the surface's
error is a rigorous bound: X = k (a(s), b(s), h(s) cos t, h(s) sin t) has each component's
Hessian bounded entry by entry on each grid box (interval enclosures of a, b, h and their
derivatives on the arc's intervals, of cos and sin on the spin's), and a triangle's gap to X is
at most sqrt(sum_c ((1/8) e^T Q_c e)^2) for the box's extents e (as for the flat torus,
`shapes.flat_torus`).
"""

from __future__ import annotations

import math

import numpy as np

from server.fourd.mesh import GeometryError
from server.fourd.shapes.base import Shape, parse_resolution, positive
from server.fourd.shapes.expressions import parse_expression
from server.fourd.shapes.intervals import cos_sin, formula_jet
from server.fourd.shapes.parametric import parametric_surface
from server.fourd.shapes.tube import tube_shape

_GAP = 0.35  # the part of the closed trefoil cut away near its lowest point, in its parameter
_MARGIN = 0.6  # how far below the trefoil's lowest point the spinning plane lies
_STRAIGHT = 0.3  # how far each leg runs straight up from the plane
_BACK = 0.5  # how far back along the knot's tangent a leg stands (share of the drop)
_T0 = math.pi + _GAP  # the knot's first trefoil parameter; its last is 4 pi - _T0
_PLANE_Y = -3.0 - _MARGIN
_MIRROR = np.array([-1.0, 1.0, -1.0])  # T(4 pi - t) = M T(t): the arc's second half


def _trefoil(t: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t),
                     -np.sin(3 * t)], axis=-1)


def _trefoil_tangent(t: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(t) + 4 * np.cos(2 * t), -np.sin(t) + 4 * np.sin(2 * t),
                     -3 * np.cos(3 * t)], axis=-1)


def _blend() -> np.ndarray:
    """The first blend's monomial coefficients (4, 3) in its own parameter q in [0, 1]: the
    cubic from the leg's top (tangent straight up) to the knot's start (its tangent), both
    tangents as long as the chord."""
    start = _trefoil(np.array(_T0))
    u = _trefoil_tangent(np.array(_T0))
    u /= np.linalg.norm(u)
    top_y = _PLANE_Y + _STRAIGHT
    drop = start[1] - top_y
    p0 = np.array([start[0] - _BACK * drop * u[0], top_y, start[2] - _BACK * drop * u[2]])
    length = float(np.linalg.norm(start - p0))
    v0, v1 = np.array([0.0, length, 0.0]), length * u
    return np.stack([p0, v0, 3 * (start - p0) - 2 * v0 - v1, 2 * (p0 - start) + v0 + v1])


def _pieces() -> tuple[float, float]:
    """(leg end, blend end) in the arc parameter: each piece's share of the first half by its
    length, so the grid's steps along the arc are about even."""
    q = np.linspace(0.0, 1.0, 4097)
    blend = _polynomial(_BLEND, q)
    blend_len = float(np.linalg.norm(np.diff(blend, axis=0), axis=1).sum())
    knot = _trefoil(np.linspace(_T0, 2 * math.pi, 4097))
    knot_len = float(np.linalg.norm(np.diff(knot, axis=0), axis=1).sum())
    half = 2 * (_STRAIGHT + blend_len + knot_len)
    return _STRAIGHT / half, (_STRAIGHT + blend_len) / half


def _polynomial(coefficients: np.ndarray, q: np.ndarray) -> np.ndarray:
    """sum_i c_i q^i per coordinate (Horner), q (...,) -> (..., 3)."""
    q = np.asarray(q, dtype=np.float64)[..., None]
    out = np.broadcast_to(coefficients[-1], q.shape[:-1] + (3,)).copy()
    for c in coefficients[-2::-1]:
        out *= q
        out += c
    return out


_BLEND = _blend()
_BLEND_D = _BLEND[1:] * np.arange(1, 4)[:, None]  # its derivative's coefficients
_S_LEG, _S_KNOT = _pieces()
_KNOT_RATE = (2 * math.pi - _T0) / (0.5 - _S_KNOT)  # trefoil parameter per arc parameter


def _half_arc(q: np.ndarray, derivative: bool = False) -> np.ndarray:
    """The first half of the arc (or its derivative) in trefoil coordinates, q in [0, 1/2]."""
    leg_rate = (_BLEND[0] - np.array([_BLEND[0, 0], _PLANE_Y, _BLEND[0, 2]])) / _S_LEG
    width = _S_KNOT - _S_LEG
    sigma = (q - _S_LEG) / width
    t = _T0 + (q - _S_KNOT) * _KNOT_RATE
    inside_leg, inside_blend = (q < _S_LEG)[..., None], (q < _S_KNOT)[..., None]
    if derivative:
        leg = np.broadcast_to(leg_rate, q.shape + (3,))
        blend = _polynomial(_BLEND_D, sigma) / width
        knot = _trefoil_tangent(t) * _KNOT_RATE
    else:
        leg = _BLEND[0] + (q - _S_LEG)[..., None] * leg_rate
        blend = _polynomial(_BLEND, sigma)
        knot = _trefoil(t)
    return np.where(inside_leg, leg, np.where(inside_blend, blend, knot))


def _to_arc(p: np.ndarray) -> np.ndarray:
    return np.stack([p[..., 0], p[..., 2], p[..., 1]], axis=-1)


def knot_arc(s: np.ndarray) -> np.ndarray:
    """The arc for s in [0, 1] as (a, b, h): h > 0 inside, h = 0 at both ends.

    The trefoil's lowest point in y (t = pi, y = -3) is unique; cutting a small piece there
    and bending both ends down to the plane y = -3 - margin leaves a knotted arc (closing it
    along the plane, beyond everything else, gives back the trefoil).
    """
    s = np.asarray(s, dtype=np.float64)
    second = (s > 0.5)[..., None]
    p = _half_arc(np.minimum(s, 1.0 - s))
    p = np.where(second, p * _MIRROR, p)
    p[..., 1] -= _PLANE_Y
    return _to_arc(p)


def knot_arc_tangent(s: np.ndarray) -> np.ndarray:
    """d/ds of `knot_arc` (at a joint: the next piece's, the same direction as the last's)."""
    s = np.asarray(s, dtype=np.float64)
    second = (s > 0.5)[..., None]
    d = _half_arc(np.minimum(s, 1.0 - s), derivative=True)
    return _to_arc(np.where(second, -d * _MIRROR, d))


def arc_nodes(count: int) -> np.ndarray:
    """`count` + 1 arc parameters from 0 to 1, evenly spaced on each of the arc's five smooth
    pieces (legs, blends, knot), with nodes on the four joints between them."""
    leg = max(1, round(_S_LEG * count))
    blend = max(1, round((_S_KNOT - _S_LEG) * count))
    knot = max(2, count - 2 * (leg + blend))
    ends = (0.0, _S_LEG, _S_KNOT, 1 - _S_KNOT, 1 - _S_LEG, 1.0)
    parts = [np.linspace(a, b, m + 1)[1:] for a, b, m in zip(
        ends[:-1], ends[1:], (leg, blend, knot, blend, leg), strict=True)]
    return np.concatenate([[0.0], *parts])


def _arc_formulas() -> list[tuple[float, float, tuple[str, str, str]]]:
    """(start, end, formulas of a, b, h in s) for each smooth piece of `knot_arc`."""
    def poly(coefficients: np.ndarray, q: str, sign: float, shift: float) -> str:
        return " + ".join([repr(float(sign * coefficients[0] + shift))] +
                          [f"{float(sign * c)!r} * {q}^{i}" for i, c in
                           enumerate(coefficients[1:], 1)])

    p0 = _BLEND[0]
    rise = float(p0[1] - _PLANE_Y)
    q1 = f"((s - {_S_LEG!r}) / {_S_KNOT - _S_LEG!r})"
    q2 = f"((1 - s - {_S_LEG!r}) / {_S_KNOT - _S_LEG!r})"
    t = f"({_T0!r} + {_KNOT_RATE!r} * (s - {_S_KNOT!r}))"
    c = _BLEND
    return [
        (0.0, _S_LEG, (repr(float(p0[0])), repr(float(p0[2])), f"s * {rise / _S_LEG!r}")),
        (_S_LEG, _S_KNOT, (poly(c[:, 0], q1, 1, 0), poly(c[:, 2], q1, 1, 0),
                           poly(c[:, 1], q1, 1, -_PLANE_Y))),
        (_S_KNOT, 1 - _S_KNOT, (f"sin({t}) + 2 * sin(2 * {t})", f"-sin(3 * {t})",
                                f"cos({t}) - 2 * cos(2 * {t}) + {-_PLANE_Y!r}")),
        (1 - _S_KNOT, 1 - _S_LEG, (poly(c[:, 0], q2, -1, 0), poly(c[:, 2], q2, -1, 0),
                                   poly(c[:, 1], q2, 1, -_PLANE_Y))),
        (1 - _S_LEG, 1.0, (repr(float(-p0[0])), repr(float(-p0[2])),
                           f"(1 - s) * {rise / _S_LEG!r}")),
    ]


def knotted_surface_bound(nodes: np.ndarray, spins: int, k: float) -> float:
    """The largest gap between X and its linear interpolant over the triangles of the grid of
    arc `nodes` by `spins` spin steps (module docstring), X scaled by k."""
    lo, hi = nodes[:-1], nodes[1:]
    # per arc interval, from the piece holding it: sup |a''|, |b''|, |h|, |h'|, |h''|
    sups = np.zeros((5, len(lo)))
    covered = np.zeros(len(lo), dtype=bool)
    for p0, p1, formulas in _arc_formulas():
        inside = (lo >= p0 - 1e-12) & (hi <= p1 + 1e-12)
        covered |= inside
        box = (lo[inside][None], hi[inside][None])
        ja, jb, jh = (formula_jet(parse_expression(f, ("s",)), ("s",), *box) for f in formulas)
        for row, part in enumerate((ja.hess, jb.hess, jh.value, jh.grad, jh.hess)):
            sups[row, inside] = np.broadcast_to(part.magnitude(), (1,) * 2 + lo[inside].shape)
    if not covered.all():  # an interval across a joint: no smooth piece to bound it on
        raise GeometryError("the knotted sphere's arc grid must have nodes on its joints")
    a2, b2, h0, h1, h2 = sups[:, :, None]  # columns: arc intervals by spin intervals
    theta = np.linspace(0.0, 2 * math.pi, spins + 1)
    c, sn = (part.magnitude() for part in cos_sin(theta[None, :-1], theta[None, 1:]))
    es, et = (hi - lo)[:, None], 2 * math.pi / spins
    # e^T Q_c e per component: k a, k b, k h cos t, k h sin t
    parts = (a2 * es * es, b2 * es * es,
             h2 * c * es * es + 2 * h1 * sn * es * et + h0 * c * et * et,
             h2 * sn * es * es + 2 * h1 * c * es * et + h0 * sn * et * et)
    bound = float(np.sqrt(sum(part * part for part in parts)).max()) * k / 8.0
    # margins: rounding of the enclosures, and of the mesh's points against the formulas
    return bound * (1 + 1e-9) + 1e-12 * k


def build_knotted_sphere(resolution: int | None = None, scale: float = 1.0,
                         radius: float = 0.04, segments: int = 0) -> Shape:
    """The spun trefoil: (a, b, h cos theta, h sin theta) / 4 * scale, a closed triangle mesh of
    a knotted 2-sphere with 'u' (arc) and 'v' (spin angle) scalars; 4n x n grid (`arc_nodes`).
    Thickened by default into a tube of `radius` (0: the bare surface), about the normal
    planes of its analytic tangents."""
    n = parse_resolution(resolution, default=32, minimum=4, maximum=1024)
    k = positive("scale", scale) / 4.0

    def point(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        a, b, h = np.moveaxis(knot_arc(s), -1, 0)
        return k * np.stack([a, b, h * np.cos(theta), h * np.sin(theta)], axis=-1)

    def tangents(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        (a, b, h), (da, db, dh) = (np.moveaxis(f(s), -1, 0) for f in (knot_arc, knot_arc_tangent))
        c, sn, zero = np.cos(theta), np.sin(theta), np.zeros_like(s)
        along = np.stack([da, db, dh * c, dh * sn], axis=-1)
        around = np.stack([zero, zero, -h * sn, h * c], axis=-1)  # zero at the poles
        return k * np.stack([along, around], axis=-2)

    nodes = arc_nodes(4 * n)
    mesh, moved = parametric_surface(point, 4 * n, n, (0.0, 1.0), (0.0, 2 * math.pi),
                                     "knotted-sphere", u_nodes=nodes)
    error = knotted_surface_bound(nodes, n, k) + moved
    return tube_shape("knotted-sphere", mesh, error, n, {"scale": scale}, radius, segments,
                      tangents, surface_kind="bound")
