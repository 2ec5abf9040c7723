"""Head-tracked off-axis projection for a planar wall (generalised perspective from three corners).

A wall is a rectangle in the room frame (metres, +y up, -z toward the front wall) given by its
lower-left, lower-right and upper-left corners as seen from inside the room. For an eye anywhere
in front of the wall the projection maps the wall rectangle exactly onto the viewport, so the
virtual scene stays fixed in the room as the head moves and images on adjacent walls meet
without a break along their shared edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from client.errors import WallError


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-9:
        raise WallError(f"{what} has zero length")
    return v / n


@dataclass(frozen=True)
class Wall:
    """A projection surface: name and its lower-left, lower-right, upper-left corners (room, m)."""

    name: str
    lower_left: tuple[float, float, float]
    lower_right: tuple[float, float, float]
    upper_left: tuple[float, float, float]

    def __post_init__(self) -> None:
        pa, pb, pc = self.corners()
        if not np.all(np.isfinite([pa, pb, pc])):
            raise WallError(f"wall {self.name!r}: corners must be finite numbers")
        vr = _unit(pb - pa, f"wall {self.name!r}: lower edge (lower_right - lower_left)")
        vu = _unit(pc - pa, f"wall {self.name!r}: left edge (upper_left - lower_left)")
        if abs(float(vr @ vu)) > 1e-3:
            raise WallError(
                f"wall {self.name!r}: the lower and left edges must be perpendicular "
                f"(cos of angle {float(vr @ vu):.4f})"
            )

    def corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The three corners as float64 arrays (lower-left, lower-right, upper-left)."""
        return (np.asarray(self.lower_left, np.float64), np.asarray(self.lower_right, np.float64),
                np.asarray(self.upper_left, np.float64))

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit right, up and normal (toward the viewer) vectors of the wall."""
        pa, pb, pc = self.corners()
        vr = _unit(pb - pa, "lower edge")
        vu = _unit(pc - pa, "left edge")
        return vr, vu, _unit(np.cross(vr, vu), "normal")

    @property
    def width(self) -> float:
        """Width of the wall in metres."""
        pa, pb, _ = self.corners()
        return float(np.linalg.norm(pb - pa))

    @property
    def height(self) -> float:
        """Height of the wall in metres."""
        pa, _, pc = self.corners()
        return float(np.linalg.norm(pc - pa))

    @property
    def upper_right(self) -> np.ndarray:
        """The fourth corner."""
        pa, pb, pc = self.corners()
        return pb + pc - pa

    @property
    def aspect(self) -> float:
        """Width over height: the aspect a viewport should have to show square pixels."""
        return self.width / self.height


def frustum(left: float, right: float, bottom: float, top: float,
            near: float, far: float) -> np.ndarray:
    """The OpenGL glFrustum matrix (row-major numpy, column vectors)."""
    m = np.zeros((4, 4))
    m[0, 0] = 2 * near / (right - left)
    m[0, 2] = (right + left) / (right - left)
    m[1, 1] = 2 * near / (top - bottom)
    m[1, 2] = (top + bottom) / (top - bottom)
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def off_axis(wall: Wall, eye: np.ndarray, near: float = 0.05,
             far: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Projection and view matrices (4x4 float64) for `eye` (room frame) looking at `wall`.

    The view matrix rotates the room into the wall's basis about the eye; the projection is an
    asymmetric frustum whose near-plane window is the wall seen from the eye, scaled to `near`.
    """
    eye = np.asarray(eye, np.float64).reshape(3)
    if not np.all(np.isfinite(eye)):
        raise WallError(f"wall {wall.name!r}: eye position is not finite: {eye.tolist()}")
    pa, pb, pc = wall.corners()
    vr, vu, vn = wall.basis()
    va, vb, vc = pa - eye, pb - eye, pc - eye
    dist = -float(va @ vn)
    if dist <= 1e-6:
        raise WallError(
            f"wall {wall.name!r}: the eye {np.round(eye, 3).tolist()} is not in front of the wall "
            f"(distance {dist:.3f} m along its normal)"
        )
    scale = near / dist
    left, right = float(vr @ va) * scale, float(vr @ vb) * scale
    bottom, top = float(vu @ va) * scale, float(vu @ vc) * scale
    proj = frustum(left, right, bottom, top, near, far)
    rot = np.eye(4)
    rot[0, :3], rot[1, :3], rot[2, :3] = vr, vu, vn
    trans = np.eye(4)
    trans[:3, 3] = -eye
    return proj, rot @ trans


def eye_in_front(wall: Wall, eye: np.ndarray, min_distance: float = 0.01,
                 ) -> tuple[np.ndarray, bool]:
    """`eye`, or its push along the wall's normal to `min_distance` in front of the wall when it
    is nearer than that (an off-axis frustum needs the eye off the plane); and whether the eye
    stood behind the wall's plane (a walk through the screen: only then is it worth a caption).

    An eye in front of the wall, however near, sees what a CAVE shows: the scene clipped at the
    near plane, nothing else changed."""
    eye = np.asarray(eye, np.float64).reshape(3)
    _, _, vn = wall.basis()
    dist = float((eye - wall.corners()[0]) @ vn)
    if not np.isfinite(dist) or dist >= min_distance:
        return eye, False
    return eye + (min_distance - dist) * vn, dist < 0.0


def wall_matrix(wall: Wall, eye: np.ndarray, near: float = 0.05, far: float = 100.0) -> np.ndarray:
    """Combined projection @ view matrix: room point (homogeneous) to clip coordinates."""
    proj, view = off_axis(wall, eye, near, far)
    return proj @ view


def eye_positions(head_position: np.ndarray, head_quaternion_wxyz: np.ndarray,
                  separation: float) -> tuple[np.ndarray, np.ndarray]:
    """Left and right eye positions: the head centre -/+ half the separation along the head's +x."""
    w, x, y, z = np.asarray(head_quaternion_wxyz, np.float64)
    norm = np.sqrt(w * w + x * x + y * y + z * z)
    if not np.isfinite(norm) or norm < 1e-9:
        raise WallError("head quaternion is zero or not finite")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    right = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    c = np.asarray(head_position, np.float64)
    return c - right * separation / 2, c + right * separation / 2
