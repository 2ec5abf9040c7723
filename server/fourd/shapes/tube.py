"""Surfaces of the registry made lightable: the tube of radius r around a surface in 4D.

Hanson & Heng light only 3-manifolds, so the Steiner surface, the flat torus and the knotted
sphere come thickened (Eq. 7, `server.fourd.thicken`): every point gets the circle of radius r in
its normal plane. `radius = 0` keeps the bare surface (wireframe, the paper's 3D comparison).
The circle's sample count follows the surface's resolution (`segments = 0`): the smallest count
whose chord error r (1 - cos(pi / k)) is within the surface's own error, so the tube's stated
error falls with the resolution and level of detail still works.

Each surface's error is a rigorous bound from its parametrisation's second derivatives (the
knotted sphere's arc piece by piece), passed with `surface_kind="bound"`. The flat torus's tube
has a rigorous bound of its own (`flat_torus`: its normal frame is parallel, so the tube is a
parametrised 3-manifold meshed on a parameter grid). The other tubes state an estimate
(`tube_error`): the surface's bound plus how far a cell sinks below the tube between corner
normals a circle step and the normal plane's largest turn along an edge apart, r (1 - cos(pi /
k + turn / 2)). It leaves out the circles' phases drifting between neighbours, and it held in
every measurement (`bench geometry_accuracy`; the chord error alone under-stated the Steiner
tube at resolution 64).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.shapes.base import Shape

MIN_SEGMENTS = 8
MAX_SEGMENTS = 64
_CHUNK = 1 << 16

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


def tube_error(surface_error: float, radius: float, segments: int, turn: float = 0.0) -> float:
    """Stated error of the tube (an estimate): the surface's, plus how far a cell sinks below
    the tube between corner normals up to a circle step and the normal plane's turn along a
    surface edge apart: r (1 - cos(pi / segments + turn / 2)) (the chord error of the circle
    alone for turn 0)."""
    if radius <= 0:
        return surface_error
    return surface_error + radius * (1.0 - math.cos(min(math.pi / segments + turn / 2,
                                                        math.pi / 2)))


def normal_turn(surface: Mesh4, tangents: np.ndarray) -> float:
    """The largest angle between the tangent planes (so between the normal planes) at the two
    ends of a surface edge, from the analytic tangents (N, 2, 4); ends whose tangents are
    degenerate (a pole of the parametrisation) are skipped."""
    t1, t2 = tangents[:, 0], tangents[:, 1]
    # orthonormal bases of the tangent planes (Gram-Schmidt)
    n1 = np.sqrt(np.einsum("ij,ij->i", t1, t1))
    e1 = t1 / np.where(n1 > 0, n1, 1.0)[:, None]
    t2 = t2 - np.einsum("ij,ij->i", t2, e1)[:, None] * e1
    n2 = np.sqrt(np.einsum("ij,ij->i", t2, t2))
    e2 = t2 / np.where(n2 > 0, n2, 1.0)[:, None]
    scale = max(float(np.abs(tangents).max(initial=0.0)), 1e-300)
    good = (n1 > 1e-6 * scale) & (n2 > 1e-6 * scale)
    # both basis vectors of a vertex as one row (a gather reads one cache line)
    rows = np.concatenate([e1, e2], axis=1)
    least = 1.0
    for c0 in range(0, len(surface.cells), _CHUNK):  # bounded, cache-sized temporaries
        cells = surface.cells[c0:c0 + _CHUNK]
        for i, j in ((0, 1), (1, 2), (2, 0)):
            pa, pb = rows.take(cells[:, i], axis=0), rows.take(cells[:, j], axis=0)
            # M = Qa^T Qb (2 x 2): the cosine of the largest principal angle is its smaller
            # singular value, sqrt((|M|^2 - sqrt(|M|^4 - 4 det^2)) / 2)
            m11 = np.einsum("ij,ij->i", pa[:, :4], pb[:, :4])
            m12 = np.einsum("ij,ij->i", pa[:, :4], pb[:, 4:])
            m21 = np.einsum("ij,ij->i", pa[:, 4:], pb[:, :4])
            m22 = np.einsum("ij,ij->i", pa[:, 4:], pb[:, 4:])
            frob = m11 * m11 + m12 * m12 + m21 * m21 + m22 * m22
            det = m11 * m22 - m12 * m21
            small = np.sqrt(np.maximum(frob * frob - 4 * det * det, 0.0))
            cos = np.sqrt(np.clip((frob - small) / 2, 0.0, 1.0))
            kept = good.take(cells[:, i]) & good.take(cells[:, j])
            least = min(least, float(cos[kept].min(initial=1.0)))
    return float(np.arccos(least))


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
               tube_bound: Callable[[Mesh4, int], float] | None = None,
               implicit: Callable | None = None) -> Shape:
    """The Shape of a surface: its tube as the "solid" part (radius > 0), or the surface.

    The bare surface is kept as `Shape.surface` either way (wireframe, 3D comparison light).
    `tangents(u, v)` -> (N, 2, 4) analytic tangents at the surface's 'u', 'v' scalars; where
    they vanish the thickening takes the normal plane from the mesh. `surface_kind`: how
    `surface_error` was obtained ("bound" or "estimate"), the bare surface's error kind.
    `tube_bound(solid, segments)`: a rigorous bound of the built tube's error, where the surface
    has one (else the tube states the estimate `tube_error`). `implicit`: the
    tube's exact form where known (`refine.refine_section` moves its sections onto it).
    """
    from server.fourd.thicken import thicken_surface

    r = check_radius(radius)
    k = tube_segments(r, surface_error, segments)
    params = dict(params, radius=r, segments=int(segments))
    t, turn = None, 0.0
    if tangents is not None and (r > 0 or tube_bound is None):  # thickening or the estimate
        t = tangents(surface.scalars["u"], surface.scalars["v"])
        t = np.where(np.isfinite(t), t, 0.0)
        turn = normal_turn(surface, t) if tube_bound is None else 0.0
    if r == 0:
        return Shape(name, {"surface": surface}, surface_error, resolution, params,
                     error_kind=surface_kind, surface=surface, normal_turn=turn)
    solid = thicken_surface(surface, r, k, tangents=t)
    if tube_bound is not None:
        return Shape(name, {"solid": solid}, tube_bound(solid, k), resolution, params,
                     error_kind="bound", surface=surface, implicit=implicit)
    return Shape(name, {"solid": solid}, tube_error(surface_error, r, k, turn), resolution,
                 params, error_kind="estimate", surface=surface, normal_turn=turn)


def tube_error_of(builder: Callable[..., Shape]) -> Callable[..., float]:
    """error_at for a tube builder: from its bare surface (cheap) as `tube_error`."""
    def error_of(resolution: int, **params: object) -> float:
        r = check_radius(params.get("radius", 0.0))
        segments = params.get("segments", 0)
        bare = builder(resolution, **dict(params, radius=0.0))
        return tube_error(bare.error, r, tube_segments(r, bare.error, segments),
                          bare.normal_turn)
    return error_of
