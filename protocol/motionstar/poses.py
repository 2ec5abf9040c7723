"""Records <-> room-frame poses: the edge where Ascension's units and axes become the room's."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from protocol.motionstar.choices import DEFAULT_FULL_SCALE_INCHES, WORD_DIVISOR
from protocol.motionstar.codes import Format
from protocol.motionstar.frames import (
    TrackerToRoom,
    angles_from_rotation,
    matrix_from_quat,
    quat_from_matrix,
    quat_from_wire,
    quat_normalise,
    rotation_from_angles,
    rotation_from_wire_matrix,
    wire_from_quat,
    wire_matrix_from_rotation,
)
from protocol.motionstar.records import Record

_HAS_POS = {Format.POSITION: 0, Format.POS_ANGLES: 0, Format.POS_MATRIX: 0, Format.POS_QUAT: 0}
# Offset of the orientation words and their kind, per format.
_ORIENT = {Format.ANGLES: (0, "angles"), Format.POS_ANGLES: (3, "angles"),
           Format.MATRIX: (0, "matrix"), Format.POS_MATRIX: (3, "matrix"),
           Format.QUATERNION: (0, "quat"), Format.POS_QUAT: (3, "quat")}
POSE_FORMATS = frozenset(_ORIENT) | {Format.POSITION}


def _sensor_quats(words: np.ndarray, fmt: Format) -> np.ndarray | None:
    """Sensor -> transmitter quaternions (n, 4) from (n, k) words, None without orientation."""
    if fmt not in _ORIENT:
        return None
    start, kind = _ORIENT[fmt]
    if kind == "quat":
        return quat_from_wire(words[:, start:start + 4] / WORD_DIVISOR)
    if kind == "matrix":
        m = (words[:, start:start + 9] / WORD_DIVISOR).reshape(-1, 3, 3).transpose(0, 2, 1)
        return quat_from_matrix(rotation_from_wire_matrix(m))
    angles = words[:, start:start + 3] * (180.0 / WORD_DIVISOR)
    return quat_from_matrix(rotation_from_angles(angles))


def room_poses(records: Sequence[Record], transform: TrackerToRoom,
               full_scale: Mapping[int, float] | float = DEFAULT_FULL_SCALE_INCHES,
               ) -> tuple[np.ndarray, np.ndarray]:
    """Room positions (n, 3) in metres and sensor -> room quaternions (n, 4) of pose records.

    All records must carry one pose format (the usual case: vectorised in one pass). A format
    without orientation gives the identity quaternion; one without position gives NaN.
    """
    n = len(records)
    fmt = records[0].format
    if any(r.format != fmt for r in records):
        raise ValueError("room_poses needs records of one format; split them first")
    if fmt == Format.POS_QUAT:
        return _pos_quat_poses(records, transform, full_scale)
    words = np.array([r.words for r in records], dtype=np.float64).reshape(n, -1)
    if fmt in _HAS_POS:
        if isinstance(full_scale, dict | Mapping):
            fs = np.array([full_scale.get(r.address, DEFAULT_FULL_SCALE_INCHES)
                           for r in records])[:, None]
        else:
            fs = float(full_scale)
        pos = transform.position_to_room(words[:, :3] * (fs / WORD_DIVISOR))
    else:
        pos = np.full((n, 3), np.nan)
    if fmt == Format.QUATERNION:
        # wire words -> room quaternion is one 4x4 matrix and a normalisation
        raw = words[:, 0:4]
        quat = quat_normalise(raw @ transform.wire_quat_to_room_matrix.T)
        # A chassis sends unit quaternions (|q| = 1 within the words' rounding); one far from
        # unit length (all zero words: a record of nothing) is no orientation at all: NaN, so
        # the mapping rejects and counts it instead of taking quat_normalise's identity.
        short = np.einsum("ij,ij->i", raw, raw) < (0.5 * WORD_DIVISOR) ** 2
        if short.any():
            quat[short] = np.nan
        return pos, quat
    q = _sensor_quats(words, Format(fmt))
    if q is None:
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    else:
        quat = transform.quat_to_room(q)
    return pos, quat


def _pos_quat_poses(records: Sequence[Record], transform: TrackerToRoom,
                    full_scale: Mapping[int, float] | float) -> tuple[np.ndarray, np.ndarray]:
    """`room_poses` of POS_QUAT records, the format every packet carries, in plain floats:
    the same maps as the numpy path (position: R (s p) + t; quaternion: one 4x4 matrix, unit
    length, w >= 0, NaN for a record of near-zero words) without a numpy call per step."""
    (r0, r1, r2), (t0, t1, t2), (m0, m1, m2, m3) = transform._scalar_maps
    per_map = isinstance(full_scale, dict | Mapping)
    short = (0.5 * WORD_DIVISOR) ** 2
    rows = []
    for rec in records:
        x, y, z, a, b, c, d = rec.words
        fs = (full_scale.get(rec.address, DEFAULT_FULL_SCALE_INCHES)  # type: ignore[union-attr]
              if per_map else float(full_scale)) / WORD_DIVISOR
        x, y, z = x * fs, y * fs, z * fs
        pose = [r0[0] * x + r0[1] * y + r0[2] * z + t0, r1[0] * x + r1[1] * y + r1[2] * z + t1,
                r2[0] * x + r2[1] * y + r2[2] * z + t2]
        if a * a + b * b + c * c + d * d < short:
            # far from unit length (all zero words: a record of nothing) is no orientation at
            # all: NaN, so the mapping rejects and counts it
            pose += [math.nan] * 4
        else:
            q = [m[0] * a + m[1] * b + m[2] * c + m[3] * d for m in (m0, m1, m2, m3)]
            scale = (-1.0 if q[0] < 0 else 1.0) / math.sqrt(q[0] * q[0] + q[1] * q[1]
                                                         + q[2] * q[2] + q[3] * q[3])
            pose += [v * scale for v in q]
        rows.append(pose)
    out = np.array(rows, dtype=np.float64).reshape(len(rows), 7)
    return out[:, :3], out[:, 3:]


def _to_words(values: np.ndarray, per_word: np.ndarray | float) -> np.ndarray:
    return np.clip(np.rint(values * (WORD_DIVISOR / per_word)), -32768, 32767).astype(np.int64)


def pose_words(fmt: Format, positions_m: np.ndarray, quats_room: np.ndarray,
               transform: TrackerToRoom,
               full_scale: np.ndarray | float = DEFAULT_FULL_SCALE_INCHES) -> np.ndarray:
    """(n, words) signed words of format `fmt` for n room-frame poses (vectorised)."""
    fmt = Format(fmt)
    p = np.asarray(positions_m, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(quats_room, dtype=np.float64).reshape(-1, 4)
    parts = []
    if fmt in _HAS_POS:
        fs = np.asarray(full_scale, dtype=np.float64).reshape(-1, 1) if np.ndim(full_scale) \
            else float(full_scale)
        parts.append(_to_words(transform.position_from_room(p), fs))
    if fmt in _ORIENT:
        q_tx = transform.quat_from_room(q)
        kind = _ORIENT[fmt][1]
        if kind == "quat":
            parts.append(_to_words(wire_from_quat(q_tx), 1.0))
        else:
            rot = matrix_from_quat(q_tx)
            if kind == "matrix":
                m = wire_matrix_from_rotation(rot)
                parts.append(_to_words(m.transpose(0, 2, 1).reshape(-1, 9), 1.0))  # col-major
            else:
                angles = (angles_from_rotation(rot) + 180.0) % 360.0 - 180.0
                parts.append(_to_words(angles, 180.0))
    if not parts:
        raise ValueError(f"format {fmt.name} carries no pose")
    return np.concatenate(parts, axis=1)


def pose_records(addresses: Sequence[int], fmt: Format, positions_m: np.ndarray,
                 quats_room: np.ndarray, transform: TrackerToRoom, *,
                 full_scale: np.ndarray | float = DEFAULT_FULL_SCALE_INCHES,
                 buttons: Sequence[int | None] | None = None) -> list[Record]:
    """Records a chassis would send for room-frame poses, all in one format."""
    words = pose_words(fmt, positions_m, quats_room, transform, full_scale).tolist()
    btn = buttons if buttons is not None else [None] * len(addresses)
    return [Record(int(a), int(fmt), tuple(w), b)
            for a, w, b in zip(addresses, words, btn, strict=True)]


def pose_record(address: int, fmt: Format, position_m: np.ndarray, quat_room: np.ndarray,
                transform: TrackerToRoom, *, full_scale: float = DEFAULT_FULL_SCALE_INCHES,
                buttons: int | None = None) -> Record:
    """The record a chassis would send for one room-frame pose (the simulator's direction)."""
    return pose_records([address], fmt, position_m, quat_room, transform,
                        full_scale=full_scale, buttons=[buttons])[0]
