"""Data packet bodies: sensor records, their button bytes, and the scaling of signed words."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from protocol.motionstar.choices import (
    BUTTONS_BIG_ENDIAN_U16,
    DEFAULT_FULL_SCALE_INCHES,
    FEEDTHROUGH_BUTTON_MASK,
    WORD_DIVISOR,
)
from protocol.motionstar.codes import FORMAT_WORDS, Format
from protocol.motionstar.errors import ProtocolError

MAX_ADDRESS = 120
_WORDS = [struct.Struct(f">{n}h") for n in range(16)]
_BUTTONS = struct.Struct(">H" if BUTTONS_BIG_ENDIAN_U16 else "<H")
_VALID_CODES = frozenset(int(f) for f in Format)
# Expected word count per record format code; None: any count (feed-through, bad data).
_EXPECTED_WORDS: list[int | None] = [
    FORMAT_WORDS.get(Format(c)) if c in _VALID_CODES else -1 for c in range(16)
]
_EXPECTED_WORDS[Format.FEEDTHROUGH] = None
_EXPECTED_WORDS[Format.BAD_DATA] = None


class Record(NamedTuple):
    """One sensor's record: FBB address, format code, raw signed words, buttons (None: absent).

    A NamedTuple so that decoding a packet's records stays in the microseconds.
    """

    address: int
    format: int
    words: tuple[int, ...]
    buttons: int | None = None

    @property
    def size(self) -> int:
        """Bytes on the wire: 2 + 2 x words (+ 2 with buttons)."""
        return 2 + 2 * len(self.words) + (2 if self.buttons is not None else 0)

    def encode(self) -> bytes:
        """The record's bytes."""
        n = len(self.words)
        if not 1 <= self.address <= MAX_ADDRESS:
            raise ProtocolError(f"FBB address {self.address} outside 1..{MAX_ADDRESS}",
                                field="address")
        if n > 15 or not 0 <= self.format <= 15:
            raise ProtocolError(f"format {self.format} with {n} words cannot be encoded",
                                field="format")
        try:
            out = bytes(((self.address | (0x80 if self.buttons is not None else 0)),
                         (self.format << 4) | n)) + _WORDS[n].pack(*self.words)
            if self.buttons is not None:
                out += _BUTTONS.pack(self.buttons)
        except struct.error as exc:
            raise ProtocolError(f"record word out of range: {exc}", field="words") from exc
        return out

    @property
    def feedthrough_buttons(self) -> int:
        """Buttons of a format-14 record: high byte of the first word, 0x80 masked off."""
        if not self.words:
            return 0
        return ((self.words[0] & 0xFFFF) >> 8) & FEEDTHROUGH_BUTTON_MASK


_make_record = Record._make


def encode_records(records: list[Record] | tuple[Record, ...]) -> bytes:
    """A data packet body: the records in the order given (ascending FBB address on the wire)."""
    return b"".join(r.encode() for r in records)


def decode_records(body: bytes | bytearray | memoryview, *, strict: bool = False,
                   base_offset: int = 0) -> tuple[Record, ...]:
    """Decode every record of a data packet body.

    `strict` also demands strictly ascending addresses (used while resynchronising, where a
    tighter test keeps random bytes from passing as a packet). ProtocolError names the offset
    (body offset plus `base_offset`) and the field.
    """
    out = []
    off = 0
    end = len(body)
    last = 0
    while off < end:
        if end - off < 2:
            raise ProtocolError("record header cut short", offset=base_offset + off,
                                field="record")
        b0 = body[off]
        b1 = body[off + 1]
        address = b0 & 0x7F
        code = b1 >> 4
        n = b1 & 0x0F
        if not 1 <= address <= MAX_ADDRESS:
            raise ProtocolError(f"FBB address {address} outside 1..{MAX_ADDRESS}",
                                offset=base_offset + off, field="address")
        expected = _EXPECTED_WORDS[code]
        if expected is not None and expected != n:
            what = "unknown format code" if expected < 0 else f"{n} words for format"
            raise ProtocolError(f"{what} {code} (byte 0x{b1:02x})",
                                offset=base_offset + off + 1, field="format")
        if strict and address <= last:
            raise ProtocolError(f"address {address} after {last}: not ascending",
                                offset=base_offset + off, field="address")
        last = address
        has_buttons = b0 & 0x80
        size = 2 + 2 * n + (2 if has_buttons else 0)
        if off + size > end:
            raise ProtocolError(f"record of {size} bytes runs past the body end {end}",
                                offset=base_offset + off, field="words")
        words = _WORDS[n].unpack_from(body, off + 2)
        buttons = _BUTTONS.unpack_from(body, off + 2 + 2 * n)[0] if has_buttons else None
        out.append(_make_record((address, code, words, buttons)))
        off += size
    return tuple(out)


# --- scaling ---------------------------------------------------------------------------------

def word_to_unit(words: np.ndarray | float) -> np.ndarray:
    """Matrix and quaternion elements: s / 32768 (range -1 .. +0.99997)."""
    return np.asarray(words, dtype=np.float64) / WORD_DIVISOR


def word_to_degrees(words: np.ndarray | float) -> np.ndarray:
    """Angles: s * 180 / 32768 degrees."""
    return np.asarray(words, dtype=np.float64) * (180.0 / WORD_DIVISOR)


def word_to_position(words: np.ndarray | float, full_scale: float) -> np.ndarray:
    """Positions: s * FS / 32768 in the bird's unit (inches)."""
    return np.asarray(words, dtype=np.float64) * (full_scale / WORD_DIVISOR)


def _quantise(values: np.ndarray, per_word: float) -> tuple[int, ...]:
    q = np.clip(np.rint(np.asarray(values, dtype=np.float64) * (WORD_DIVISOR / per_word)),
                -32768, 32767)
    return tuple(int(v) for v in q.ravel())


def unit_to_words(values: np.ndarray) -> tuple[int, ...]:
    """Matrix / quaternion elements to words (saturating at +0.99997)."""
    return _quantise(values, 1.0)


def degrees_to_words(values: np.ndarray) -> tuple[int, ...]:
    """Angles in degrees to words; angles are wrapped into -180 .. +180 first."""
    wrapped = (np.asarray(values, dtype=np.float64) + 180.0) % 360.0 - 180.0
    return _quantise(wrapped, 180.0)


def position_to_words(values: np.ndarray, full_scale: float) -> tuple[int, ...]:
    """Positions in the bird's unit to words (saturating at the full scale)."""
    return _quantise(values, full_scale)


@dataclass(frozen=True)
class RecordValues:
    """A record's values in Ascension's units and axes; None where the format has no such part.

    `matrix` is the 3x3 matrix exactly as Ascension defines it (rows and columns as M11..M33);
    `quaternion` is (q0, q1, q2, q3) with q0 the scalar, as on the wire.
    """

    address: int
    format: int
    position: np.ndarray | None = None
    angles_deg: np.ndarray | None = None
    matrix: np.ndarray | None = None
    quaternion: np.ndarray | None = None
    buttons: int | None = None


def record_values(record: Record, full_scale: float = DEFAULT_FULL_SCALE_INCHES) -> RecordValues:
    """Scale one record's words (ProtocolError for formats 14 and 15, which carry no pose)."""
    fmt = record.format
    w = np.asarray(record.words, dtype=np.float64)
    pos = ang = mat = quat = None
    if fmt == Format.POSITION:
        pos = word_to_position(w, full_scale)
    elif fmt == Format.ANGLES:
        ang = word_to_degrees(w)
    elif fmt == Format.MATRIX:
        mat = word_to_unit(w).reshape(3, 3).T  # column-major on the wire
    elif fmt == Format.POS_ANGLES:
        pos, ang = word_to_position(w[:3], full_scale), word_to_degrees(w[3:])
    elif fmt == Format.POS_MATRIX:
        pos, mat = word_to_position(w[:3], full_scale), word_to_unit(w[3:]).reshape(3, 3).T
    elif fmt == Format.QUATERNION:
        quat = word_to_unit(w)
    elif fmt == Format.POS_QUAT:
        pos, quat = word_to_position(w[:3], full_scale), word_to_unit(w[3:])
    elif fmt == Format.NONE:
        pass
    else:
        raise ProtocolError(f"record format {fmt} carries no pose", field="format")
    return RecordValues(record.address, fmt, pos, ang, mat, quat, record.buttons)


def values_record(address: int, fmt: Format, *, position: np.ndarray | None = None,
                  angles_deg: np.ndarray | None = None, matrix: np.ndarray | None = None,
                  quaternion: np.ndarray | None = None, buttons: int | None = None,
                  full_scale: float = DEFAULT_FULL_SCALE_INCHES) -> Record:
    """Quantise values (Ascension units and axes) into a record of format `fmt`."""
    fmt = Format(fmt)
    words: tuple[int, ...] = ()
    if fmt in (Format.POSITION, Format.POS_ANGLES, Format.POS_MATRIX, Format.POS_QUAT):
        words += position_to_words(np.asarray(position).reshape(3), full_scale)
    if fmt in (Format.ANGLES, Format.POS_ANGLES):
        words += degrees_to_words(np.asarray(angles_deg).reshape(3))
    if fmt in (Format.MATRIX, Format.POS_MATRIX):
        words += unit_to_words(np.asarray(matrix).reshape(3, 3).T)  # column-major
    if fmt in (Format.QUATERNION, Format.POS_QUAT):
        words += unit_to_words(np.asarray(quaternion).reshape(4))
    if fmt not in FORMAT_WORDS:
        raise ProtocolError(f"format {fmt.name} is not a pose format", field="format")
    return Record(address, int(fmt), words, buttons)
