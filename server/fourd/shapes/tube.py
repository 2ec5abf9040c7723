"""Surfaces of the registry made lightable: the tube of radius r around a surface in 4D.

Hanson & Heng light only 3-manifolds, so the Steiner surface, the flat torus and the knotted
sphere come thickened (Eq. 7, `server.fourd.thicken`): every point gets the circle of radius r in
its normal plane. `radius = 0` keeps the bare surface (wireframe, the paper's 3D comparison).
The circle's sample count follows the surface's resolution (`segments = 0`): the smallest count
whose chord error r (1 - cos(pi / k)) is within the surface's own error, so the tube's stated
error, surface error + chord error, falls with the resolution and level of detail still works.

Each surface's error is a rigorous bound from its parametrisation's second derivatives (the
knotted sphere's arc, kinked where its legs meet the knot, piece by piece), passed with
`surface_kind="bound"`. The flat torus's tube has a rigorous bound of its own (`flat_torus`:
its normal frame is parallel, so the tube is a parametrised 3-manifold meshed on a parameter
grid). The other tubes' total stays an estimate: surface bound plus chord error leaves out how
the normal frame turns across a cell, which moves points along the tube (to first order) but
can still deepen them by a second-order amount.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.shapes.base import Shape

MIN_SEGMENTS = 8
MAX_SEGMENTS = 64

Tangents = Callable[[np.ndarray, np.ndarray], np.ndarray]


def tube_segments(radius: float, surface_error: float, segments: int = 0) -> int:
    """Circle samples: `segments` when given (>= 3), else the auto count described above."""
    if segments:
        k = int(segments)
        if k != segments or k < 3:
            raise GeometryError(f"segments must be an integer >= 3 (or 0: automatic), got "
                                f"{segments!r}")
        return k
    if radius <= 0:
        return 0
    ratio = min(1.0, max(surface_error, 1e-12) / radius)
    k = math.ceil(math.pi / math.acos(1.0 - ratio)) if ratio < 1.0 else MIN_SEGMENTS
    return int(min(MAX_SEGMENTS, max(MIN_SEGMENTS, k)))


def tube_error(surface_error: float, radius: float, segments: int) -> float:
    """Stated error of the tube: the surface's plus the circle's chord error."""
    if radius <= 0:
        return surface_error
    return surface_error + radius * (1.0 - math.cos(math.pi / segments))


def check_radius(value: object) -> float:
    """A tube radius: a finite number >= 0 (0: the bare surface)."""
    try:
        r = float(value)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"parameter radius must be a number, got {value!r}") from exc
    if not math.isfinite(r) or r < 0:
        raise GeometryError(f"parameter radius must be finite and >= 0 (0: the bare surface), "
                            f"got {value!r}")
    return r


def tube_shape(name: str, surface: Mesh4, surface_error: float, resolution: int, params: dict,
               radius: float, segments: int, tangents: Tangents | None,
               surface_kind: str = "estimate",
               tube_bound: Callable[[Mesh4, int], float] | None = None) -> Shape:
    """The Shape of a surface: its tube as the "solid" part (radius > 0), or the surface.

    The bare surface is kept as `Shape.surface` either way (wireframe, 3D comparison light).
    `tangents(u, v)` -> (N, 2, 4) analytic tangents at the surface's 'u', 'v' scalars; where
    they vanish the thickening takes the normal plane from the mesh. `surface_kind`: how
    `surface_error` was obtained ("bound" or "estimate"), the bare surface's error kind.
    `tube_bound(solid, segments)`: a rigorous bound of the built tube's error, where the surface
    has one (else the tube states the estimate surface error + chord error).
    """
    from server.fourd.thicken import thicken_surface

    r = check_radius(radius)
    k = tube_segments(r, surface_error, segments)
    params = dict(params, radius=r, segments=int(segments))
    if r == 0:
        return Shape(name, {"surface": surface}, surface_error, resolution, params,
                     error_kind=surface_kind, surface=surface)
    t = None
    if tangents is not None:
        t = tangents(surface.scalars["u"], surface.scalars["v"])
        t = np.where(np.isfinite(t), t, 0.0)
    solid = thicken_surface(surface, r, k, tangents=t)
    if tube_bound is not None:
        return Shape(name, {"solid": solid}, tube_bound(solid, k), resolution, params,
                     error_kind="bound", surface=surface)
    return Shape(name, {"solid": solid}, tube_error(surface_error, r, k), resolution, params,
                 error_kind="estimate", surface=surface)


def tube_error_of(builder: Callable[..., Shape]) -> Callable[..., float]:
    """error_at for a tube builder: its bare surface's error (cheap) plus the chord error."""
    def error_of(resolution: int, **params: object) -> float:
        r = check_radius(params.get("radius", 0.0))
        segments = params.get("segments", 0)
        bare = builder(resolution, **dict(params, radius=0.0))
        return tube_error(bare.error, r, tube_segments(r, bare.error, segments))
    return error_of
