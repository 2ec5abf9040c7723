"""4D affine transforms: plane rotations, frames, translation, uniform scale, and 4D vector algebra.

Convention: a rotation in plane "ab" by angle t turns axis a toward axis b
(a' = a cos t - b sin t, b' = a sin t + b cos t). Points are rows; `Affine4.apply(p)` is
`p @ linear.T + offset`. `compose(t1, t2, ...)` applies t1 first, then t2, and so on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4

AXES = {"x": 0, "y": 1, "z": 2, "w": 3}
PLANES = ("xy", "xz", "xw", "yz", "yw", "zw")


@dataclass(frozen=True, eq=False)
class Affine4:
    """x -> linear @ x + offset on 4D points."""

    linear: np.ndarray = field(default_factory=lambda: np.eye(4))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(4))

    def __post_init__(self) -> None:
        lin = np.asarray(self.linear, dtype=np.float64)
        off = np.asarray(self.offset, dtype=np.float64)
        if lin.shape != (4, 4) or off.shape != (4,):
            raise GeometryError(f"Affine4 needs a (4, 4) linear part and a (4,) offset, "
                                f"got {lin.shape} and {off.shape}")
        if not (np.all(np.isfinite(lin)) and np.all(np.isfinite(off))):
            raise GeometryError("Affine4 has non-finite entries")
        object.__setattr__(self, "linear", lin)
        object.__setattr__(self, "offset", off)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform (N, 4) points (or one (4,) point)."""
        return np.asarray(points, dtype=np.float64) @ self.linear.T + self.offset

    def then(self, other: Affine4) -> Affine4:
        """This transform followed by `other`."""
        return Affine4(other.linear @ self.linear, other.linear @ self.offset + other.offset)

    def inverse(self) -> Affine4:
        """The inverse transform (GeometryError when singular)."""
        try:
            inv = np.linalg.inv(self.linear)
        except np.linalg.LinAlgError as exc:
            raise GeometryError("transform is singular and has no inverse") from exc
        return Affine4(inv, -inv @ self.offset)

    def matrix5(self) -> np.ndarray:
        """The 5x5 homogeneous matrix."""
        m = np.eye(5)
        m[:4, :4] = self.linear
        m[:4, 4] = self.offset
        return m


def identity() -> Affine4:
    """The identity transform."""
    return Affine4()


def rotation(plane: str, angle: float) -> Affine4:
    """Rotation by `angle` radians in a coordinate plane 'xy', 'xz', 'xw', 'yz', 'yw' or 'zw'."""
    key = plane.lower()
    if len(key) != 2 or key[0] not in AXES or key[1] not in AXES or key[0] == key[1]:
        raise GeometryError(f"unknown rotation plane {plane!r}; use one of {', '.join(PLANES)}")
    a, b = AXES[key[0]], AXES[key[1]]
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    m[a, a], m[a, b], m[b, a], m[b, b] = c, -s, s, c
    return Affine4(m)


def rotation_deg(plane: str, degrees: float) -> Affine4:
    """Rotation by `degrees` in a coordinate plane."""
    return rotation(plane, math.radians(degrees))


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0, w: float = 0.0) -> Affine4:
    """Translation along x, y, z, w."""
    return Affine4(np.eye(4), np.array([x, y, z, w], dtype=np.float64))


def scale(factor: float) -> Affine4:
    """Uniform scale about the origin (factor must be finite and non-zero)."""
    if not math.isfinite(factor) or factor == 0:
        raise GeometryError(f"scale factor must be finite and non-zero, got {factor}")
    return Affine4(np.eye(4) * factor)


def compose(*transforms: Affine4) -> Affine4:
    """One transform applying `transforms` in the order given (first listed acts first)."""
    out = identity()
    for t in transforms:
        out = out.then(t)
    return out


def check_orthonormal(frame: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """The frame as a float64 (4, 4) array; GeometryError unless its rows are orthonormal."""
    f = np.asarray(frame, dtype=np.float64)
    if f.shape != (4, 4) or not np.all(np.isfinite(f)):
        raise GeometryError(f"a 4D frame must be a finite (4, 4) array, got shape {f.shape}")
    err = np.abs(f @ f.T - np.eye(4)).max()
    if err > tol:
        raise GeometryError(f"frame rows are not orthonormal (|F F^T - I| = {err:.2e})")
    return f


def rotation_from_frame(frame: np.ndarray) -> Affine4:
    """The rotation taking world coordinates to frame coordinates (rows e1, e2, e3, n)."""
    return Affine4(check_orthonormal(frame))


def parse_rotations(text: str) -> Affine4:
    """'xw=30,yz=10' (degrees) -> the rotations composed in the order written."""
    out = identity()
    for part in filter(None, (p.strip() for p in text.split(","))):
        plane, sep, value = part.partition("=")
        if not sep:
            raise GeometryError(f"rotation {part!r} must look like PLANE=DEGREES, e.g. xw=30")
        try:
            degrees = float(value)
        except ValueError as exc:
            raise GeometryError(f"rotation angle {value!r} in {part!r} is not a number") from exc
        out = out.then(rotation_deg(plane.strip(), degrees))
    return out


def transform_mesh(mesh: Mesh4, transform: Affine4) -> Mesh4:
    """The mesh with transformed vertices; normals follow the inverse transpose, renormalised."""
    normals = None
    if mesh.normals is not None:
        n = mesh.normals @ np.linalg.inv(transform.linear)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        normals = n / np.where(length > 0, length, 1.0)
    return Mesh4(transform.apply(mesh.vertices), mesh.cells, mesh.scalars, normals, mesh.name)


def cross4(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The 4D cross product X of three (..., 4) vectors: X . y = det[a; b; c; y] for every y.

    So X is orthogonal to a, b, c and det[a; b; c; X] = |X|^2 >= 0 (the orientation convention
    of the core: a tetrahedron (p0, p1, p2, p3) faces along cross4(p1-p0, p2-p0, p3-p0)).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)

    def minor(i: int, j: int, k: int) -> np.ndarray:
        return (a[..., i] * (b[..., j] * c[..., k] - b[..., k] * c[..., j])
                - a[..., j] * (b[..., i] * c[..., k] - b[..., k] * c[..., i])
                + a[..., k] * (b[..., i] * c[..., j] - b[..., j] * c[..., i]))

    return np.stack([-minor(1, 2, 3), minor(0, 2, 3), -minor(0, 1, 3), minor(0, 1, 2)], axis=-1)


def frame_from_normal(normal: np.ndarray) -> np.ndarray:
    """A positively oriented orthonormal frame (rows e1, e2, e3, n) for a 4D direction.

    It is the w axis carried to n by the rotation in the plane (w, n), so for n = (0, 0, 0, 1)
    the frame is x, y, z, and it varies smoothly with n everywhere except near n = -w.
    """
    n = np.asarray(normal, dtype=np.float64).reshape(-1)
    length = math.sqrt(float(n @ n)) if n.shape == (4,) else math.nan
    if not math.isfinite(length):  # NaN or inf in any coordinate, or not 4 of them
        raise GeometryError(f"a 4D normal must be 4 finite numbers, got {normal!r}")
    if length < 1e-12:
        raise GeometryError("the normal (0, 0, 0, 0) has no direction")
    b = n / length
    cos = float(b[3])  # w . b
    if cos < -1 + 1e-9:
        # n = -w: a half turn in the xw plane keeps the frame orthonormal and positive
        return np.diag([-1.0, 1.0, 1.0, -1.0])
    # the rotation R = I - (w + b)(w + b)^T / (1 + cos) + 2 b w^T; its columns are the images
    # of x, y, z, w, and for x, y, z the last term vanishes
    c = b.copy()
    c[3] += 1.0
    frame = np.eye(4)
    frame -= np.multiply.outer(c, c / (1.0 + cos))
    frame[3] = b
    return frame
