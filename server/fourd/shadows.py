"""4D shadows (Hanson & Heng, "Projections and shadows", Eq. 2) on shadow hyperplanes ("walls").

A point P seen from the light X lands on the hyperplane n . x = c at

    I = (X (n . P - c) + P (c - n . X)) / (n . P - n . X)                      (Eq. 2)

(the line X + t (P - X) at t0 = (c - n . X) / (n . (P - X))). A directional light (at infinity,
shining along -L) casts I = P - ((n . P - c) / (n . L')) L' with L' = -L the direction of travel.
Only points between the light and the wall cast a shadow (t0 >= 1), and on a finite wall
(`ShadowPlane.half_size`, the paper's rectangular solids) only those landing on it; cells with
a vertex that casts none are dropped. The result is a Mesh4 lying in the hyperplane, with the
object's scalars and a 'shadow' scalar (1.0), that the scene projects or slices and sends
semi-transparent.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4


@dataclass(frozen=True)
class ShadowPlane:
    """A shadow hyperplane n . x = c with unit normal n (normalised on construction)."""

    normal: tuple[float, float, float, float]
    offset: float
    # A finite wall: the rectangular solid |coordinate_i| <= half_size_i in the hyperplane, on
    # the axes e1, e2, e3 of transforms.frame_from_normal(normal), centred at offset * normal.
    half_size: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float).reshape(-1)
        length = np.linalg.norm(n)
        if n.shape != (4,) or not np.isfinite(length) or length == 0 or not np.isfinite(
            self.offset
        ):
            raise GeometryError(
                f"a shadow hyperplane needs a finite non-zero 4D normal and a finite offset, "
                f"got {self.normal!r}, {self.offset!r}"
            )
        object.__setattr__(self, "normal", tuple(n / length))
        object.__setattr__(self, "offset", float(self.offset) / length)
        if self.half_size is not None:
            h = np.broadcast_to(np.asarray(self.half_size, dtype=float), (3,))
            if not (np.all(np.isfinite(h)) and np.all(h > 0)):
                raise GeometryError(f"a wall's half sizes must be > 0, got {self.half_size!r}")
            object.__setattr__(self, "half_size", tuple(float(x) for x in h))

    def wall_coordinates(self, points: np.ndarray) -> np.ndarray:
        """Coordinates (N, 3) of points of the hyperplane on the wall's axes e1, e2, e3."""
        from server.fourd.transforms import frame_from_normal

        frame = frame_from_normal(np.asarray(self.normal))
        centre = self.offset * np.asarray(self.normal)
        return (np.asarray(points, dtype=float) - centre) @ frame[:3].T

    @classmethod
    def through(cls, point, normal) -> ShadowPlane:
        """The hyperplane with this normal through a known point H (c = n . H)."""
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        return cls(tuple(n), float(n @ np.asarray(point, dtype=float)))


def cast_points(
    points: np.ndarray,
    plane: ShadowPlane,
    light_pos=None,
    light_dir=None,
    eps: float = 1e-9,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2 for many points: (images (N, 4), cast (N,) bool: a shadow lands on the wall)."""
    p = np.asarray(points, dtype=float)
    n = np.asarray(plane.normal)
    c = plane.offset
    np_ = p @ n
    if light_pos is not None:
        x = np.asarray(light_pos, dtype=float).reshape(4)
        nx = float(n @ x)
        denom = np_ - nx
        ok = np.abs(denom) > eps
        safe = np.where(ok, denom, 1.0)
        images = (x[None] * (np_ - c)[:, None] + p * (c - nx)) / safe[:, None]
        t0 = (c - nx) / safe
        cast = ok & (t0 >= 1.0 - eps)
    elif light_dir is not None:
        travel = -np.asarray(light_dir, dtype=float).reshape(4)
        travel = travel / np.linalg.norm(travel)
        nd = float(n @ travel)
        if abs(nd) <= eps:
            return p.copy(), np.zeros(len(p), dtype=bool)
        t = (c - np_) / nd
        images = p + t[:, None] * travel[None]
        cast = t >= -eps
    else:
        raise GeometryError("a shadow needs a light position or a light direction")
    images = np.where(cast[:, None], images, p)
    if plane.half_size is not None:
        # Shadows fall only on the finite wall (a rectangular solid in the hyperplane).
        inside = (np.abs(plane.wall_coordinates(images)) <= np.asarray(plane.half_size)).all(1)
        cast &= inside
    return images, cast


def shadow_mesh(
    mesh: Mesh4, plane: ShadowPlane, light_pos=None, light_dir=None, name: str | None = None
) -> Mesh4:
    """The object's shadow on one hyperplane from a point light (Eq. 2) or directional light."""
    if not isinstance(mesh, Mesh4):
        raise GeometryError(f"shadows are cast by a Mesh4, got {type(mesh).__name__}")
    images, cast = cast_points(mesh.vertices, plane, light_pos, light_dir)
    keep = cast[mesh.cells].all(axis=1)
    used = np.zeros(len(images), dtype=bool)
    used[mesh.cells[keep].reshape(-1)] = True
    remap = np.cumsum(used) - 1
    scalars = {k: v[used] for k, v in mesh.scalars.items()}
    scalars["shadow"] = np.ones(int(used.sum()))
    return Mesh4(
        images[used], remap[mesh.cells[keep]], scalars, None,
        name if name is not None else f"{mesh.name} shadow",
    )


def shadows(
    mesh: Mesh4, planes: Sequence[ShadowPlane], light_pos=None, light_dir=None
) -> list[Mesh4]:
    """One shadow Mesh4 per wall (the paper's 4D "walls"), from the same light."""
    return [
        shadow_mesh(mesh, plane, light_pos, light_dir, name=f"{mesh.name} shadow {i}")
        for i, plane in enumerate(planes)
    ]


#: The grey a shadow is drawn in (0-255 RGB), on the walls and in exported files.
SHADOW_RGB = (120, 120, 136)
#: The shadow wall of `shadow_behind` faces the light from this many object radii behind the
#: origin: near enough that object and shadow share the view, far enough not to overlap much.
SHADOW_DISTANCE = 1.0


def shadow_behind(mesh: Mesh4, radius: float, light_pos=None, light_dir=None,
                  name: str | None = None) -> Mesh4:
    """The object's shadow (Eq. 2) on the hyperplane facing the light SHADOW_DISTANCE radii
    behind the origin, where an object of `radius` around it casts it whole (Figs. 4-5)."""
    towards = np.asarray(light_pos if light_pos is not None else light_dir, dtype=np.float64)
    plane = ShadowPlane(tuple(towards), -SHADOW_DISTANCE * float(radius)
                        * float(np.linalg.norm(towards)))
    return shadow_mesh(mesh, plane, light_pos, light_dir, name=name)
