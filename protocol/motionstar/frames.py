"""Ascension's units and axes <-> the room frame (metres, right-handed, +y up), in one place.

Ascension's transmitter frame: X forward, Y right, Z down (right-handed), positions in inches,
orientation from azimuth (about Z), elevation (about Y), roll (about X), applied Z, Y, X. The
room frame: origin at the floor centre, +y up, -z toward the front wall. `TrackerToRoom` holds the
rotation and translation that take the first to the second; everything the project reports in
the room frame goes through it, and the simulator uses its inverse to encode.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from protocol.config import Key, Number, Rule, Section, Vector, read_section
from protocol.motionstar.choices import WIRE_ROTATION_IS_REFERENCE_TO_SENSOR

# Transmitter X (forward) -> room -z, Y (right) -> room +x, Z (down) -> room -y.
ASCENSION_TO_ROOM_AXES = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def rotation_from_angles(angles_deg: np.ndarray) -> np.ndarray:
    """Sensor -> transmitter rotation Rz(A) Ry(E) Rx(R) from (..., 3) azimuth, elevation, roll."""
    a = np.radians(np.asarray(angles_deg, dtype=np.float64))
    return _rz(a[..., 0]) @ _ry(a[..., 1]) @ _rx(a[..., 2])


def angles_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """(A, E, R) in degrees of a sensor -> transmitter rotation (inverse of the above)."""
    r = np.asarray(rotation, dtype=np.float64)
    elev = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    locked = np.hypot(r[..., 0, 0], r[..., 1, 0]) < 1e-9
    # At elevation +-90 deg only A -+ R is defined: put it all in the azimuth, roll 0.
    azim = np.where(locked, np.arctan2(-r[..., 0, 1], r[..., 1, 1]),
                    np.arctan2(r[..., 1, 0], r[..., 0, 0]))
    roll = np.where(locked, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    return np.degrees(np.stack([azim, elev, roll], -1))


def ascension_matrix(angles_deg: np.ndarray) -> np.ndarray:
    """Ascension's matrix from (A, E, R): M12 = cos E sin A, M13 = -sin E, M23 = sin R cos E."""
    return np.swapaxes(rotation_from_angles(angles_deg), -1, -2)


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
    pw, px, py, pz = np.moveaxis(np.asarray(p, dtype=np.float64), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], -1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse for unit quaternions) of (..., 4) quaternions."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalise(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with w >= 0; a zero quaternion becomes the identity."""
    q = np.asarray(q, dtype=np.float64)
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    ok = n > 1e-12
    out = q / np.where(ok, n, 1.0)
    if not ok.all():
        out = np.where(ok, out, np.array([1.0, 0.0, 0.0, 0.0]))
    return out * np.where(out[..., :1] < 0, -1.0, 1.0)


def quat_left_matrix(p: np.ndarray) -> np.ndarray:
    """The 4x4 matrix L with L @ q == p * q (Hamilton product, w first)."""
    return np.stack([quat_multiply(p, e) for e in np.eye(4)], axis=-1)


def quat_right_matrix(q: np.ndarray) -> np.ndarray:
    """The 4x4 matrix R with R @ p == p * q."""
    return np.stack([quat_multiply(e, q) for e in np.eye(4)], axis=-1)


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) (w, x, y, z)."""
    w, x, y, z = np.moveaxis(quat_normalise(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation matrices (..., 3, 3); robust for every rotation."""
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate forms; pick per matrix the one with the largest (best conditioned) root.
    cands = np.stack([
        np.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2],
                  m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
        np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                  m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                  1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
        np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                  m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
    ], -2)
    diag = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                     1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    return quat_normalise(q)


# --- the wire convention (choices.WIRE_ROTATION_IS_REFERENCE_TO_SENSOR) -----------------------

def rotation_from_wire_matrix(matrix: np.ndarray) -> np.ndarray:
    """Sensor -> transmitter rotation from the matrix as Ascension sends it."""
    m = np.asarray(matrix, dtype=np.float64)
    return np.swapaxes(m, -1, -2) if WIRE_ROTATION_IS_REFERENCE_TO_SENSOR else m


def wire_matrix_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """The matrix Ascension would send for a sensor -> transmitter rotation."""
    return rotation_from_wire_matrix(rotation)  # an involution either way


def quat_from_wire(q: np.ndarray) -> np.ndarray:
    """Sensor -> transmitter quaternion from the wire's (q0, q1, q2, q3)."""
    q = quat_normalise(q)
    return quat_conjugate(q) if WIRE_ROTATION_IS_REFERENCE_TO_SENSOR else q


#: Linear map from the wire's (q0..q3) to the sensor -> transmitter quaternion (unnormalised).
WIRE_TO_SENSOR_QUAT = np.diag([1.0, -1.0, -1.0, -1.0]) if WIRE_ROTATION_IS_REFERENCE_TO_SENSOR \
    else np.eye(4)


def wire_from_quat(q: np.ndarray) -> np.ndarray:
    """The wire's (q0, q1, q2, q3) for a sensor -> transmitter quaternion."""
    return quat_normalise(quat_from_wire(q))


@dataclass(frozen=True)
class TrackerToRoom:
    """Transmitter frame and units -> room frame: p_room = R (s p) + t, body axes alike.

    `rotation` takes transmitter axes to room axes; `translation_m` is the transmitter's origin
    in the room; `metres_per_unit` converts the position unit (inches); `body_rotation` takes
    Ascension's sensor body axes to the project's (x right, y up, -z forward), so a sensor with
    zero angles reports the identity quaternion when `body_rotation == rotation`.
    """

    rotation: np.ndarray = field(default_factory=lambda: ASCENSION_TO_ROOM_AXES.copy())
    translation_m: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.5, -1.0]))
    metres_per_unit: float = 0.0254
    body_rotation: np.ndarray = field(default_factory=lambda: ASCENSION_TO_ROOM_AXES.copy())

    def __post_init__(self) -> None:
        for name in ("rotation", "body_rotation"):
            r = np.asarray(getattr(self, name), dtype=np.float64)
            if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6) \
                    or np.linalg.det(r) < 0:
                raise ValueError(f"TrackerToRoom.{name} must be a proper 3x3 rotation")
            object.__setattr__(self, name, r)
        t = np.asarray(self.translation_m, dtype=np.float64).reshape(3)
        object.__setattr__(self, "translation_m", t)
        q_axes = quat_from_matrix(self.rotation)
        q_body = quat_from_matrix(self.body_rotation)
        # q_room = q_axes * q * conj(q_body) is linear in q: one 4x4 matrix.
        to_room = quat_left_matrix(q_axes) @ quat_right_matrix(quat_conjugate(q_body))
        object.__setattr__(self, "_to_room", to_room)
        object.__setattr__(self, "_from_room", to_room.T)  # orthogonal: inverse = transpose
        object.__setattr__(self, "wire_quat_to_room_matrix", to_room @ WIRE_TO_SENSOR_QUAT)
        # The same maps as Python floats, for the few poses of one packet (`room_poses`):
        # a dozen numpy calls on 3-row arrays cost more than the arithmetic itself.
        object.__setattr__(self, "_scalar_maps", (
            tuple(map(tuple, (self.rotation * self.metres_per_unit).tolist())),
            tuple(t.tolist()), tuple(map(tuple, self.wire_quat_to_room_matrix.tolist()))))

    @classmethod
    def from_config(cls, config: dict, source: str = "tracker-to-room") -> TrackerToRoom:
        """From a `[tracker]` table (keys: TRACKER_KEYS, all optional; `body_rotation` follows
        `rotation` unless given); ConfigError (a ValueError) naming `source` and the key."""
        return read_section(config, TRACKER_TABLE, source, "tracker")

    def position_to_room(self, position_units: np.ndarray) -> np.ndarray:
        """(..., 3) transmitter-frame positions in tracker units -> room metres."""
        p = np.asarray(position_units, dtype=np.float64) * self.metres_per_unit
        return p @ self.rotation.T + self.translation_m

    def position_from_room(self, position_m: np.ndarray) -> np.ndarray:
        """(..., 3) room metres -> transmitter-frame positions in tracker units."""
        p = np.asarray(position_m, dtype=np.float64) - self.translation_m
        return (p @ self.rotation) / self.metres_per_unit

    def quat_to_room(self, q_sensor_to_tx: np.ndarray) -> np.ndarray:
        """Sensor -> transmitter quaternions (..., 4) -> sensor -> room (project body axes)."""
        return quat_normalise(np.asarray(q_sensor_to_tx, dtype=np.float64) @ self._to_room.T)

    def quat_from_room(self, q_room: np.ndarray) -> np.ndarray:
        """Inverse of `quat_to_room`."""
        return quat_normalise(np.asarray(q_room, dtype=np.float64) @ self._from_room.T)


def _rows3(value: object) -> np.ndarray:
    """A 3x3 matrix of finite numbers from its rows (ValueError otherwise)."""
    if not (isinstance(value, list | tuple | np.ndarray) and len(value) == 3):
        raise ValueError
    return np.array([Vector(3).convert(row) for row in value])


def _tracker_to_room(**values: object) -> TrackerToRoom:
    """The transform of a checked [tracker] table: the body axes turn as the axes do unless
    the table says otherwise."""
    if "rotation" in values:
        values.setdefault("body_rotation", values["rotation"])
    return TrackerToRoom(**values)  # type: ignore[arg-type]


_DEFAULT = TrackerToRoom()
_ROWS = Rule("3 rows of 3 numbers", _rows3)
#: The `[tracker]` table of a server file: the transmitter's frame and units to the room's.
TRACKER_KEYS = (
    Key("rotation", _ROWS, _DEFAULT.rotation, "rows: the room's x, y, z in transmitter axes"),
    Key("translation_m", Vector(3), _DEFAULT.translation_m, "the transmitter's origin in the "
        "room", unit="m"),
    Key("metres_per_unit", Number(above=0), _DEFAULT.metres_per_unit,
        "the tracker's position unit (inches)", unit="m"),
    Key("body_rotation", _ROWS, _DEFAULT.body_rotation, "the sensors' body axes to the "
        "project's", shown="rotation"),
)
TRACKER_TABLE = Section(TRACKER_KEYS, _tracker_to_room)
