"""Data records: round trips of every format, exact scaled values, signed words, buttons."""

import math

import numpy as np
import pytest
from hypothesis import given, settings

from protocol.motionstar import (
    Format,
    ProtocolError,
    Record,
    decode_records,
    encode_records,
    record_values,
)
from tests.protocol.strategies import record_lists, records


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(records())
def test_record_round_trip(rec):
    raw = rec.encode()
    assert len(raw) == rec.size == 2 + 2 * len(rec.words) + (2 if rec.buttons is not None else 0)
    assert decode_records(raw) == (rec,)


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(record_lists())
def test_body_round_trip(recs):
    assert decode_records(encode_records(recs), strict=True) == tuple(recs)


def test_record_byte_layout_is_reversed_from_setup_byte():
    raw = Record(3, Format.POS_ANGLES, (1, 2, 3, 4, 5, 6), buttons=0x0102).encode()
    assert raw[0] == 0x83  # address 3, bit 7: button bytes follow
    assert raw[1] == 0x46  # high nibble format 4, low nibble 6 words
    assert raw[2:4] == b"\x00\x01" and raw[-2:] == b"\x01\x02"


def test_full_scale_and_negative_words_exact():
    words = (0x7FFF, -0x8000, -0x4000, 0x7FFF, -0x8000, 0x4000, -0x4000)
    v = record_values(Record(2, Format.POS_QUAT, words), full_scale=144)
    assert v.position[0] == 144 * 32767 / 32768
    assert v.position[1] == -144.0
    assert v.position[2] == -72.0
    assert list(v.quaternion) == [32767 / 32768, -1.0, 0.5, -0.5]
    # 0xC000 read as a signed word: -0.5 for a matrix element, not 1.5
    raw = bytes([0x02, 0x39]) + bytes.fromhex("C000") + bytes(16)
    m = record_values(decode_records(raw)[0]).matrix
    assert m[0, 0] == -0.5
    ang = record_values(Record(2, Format.ANGLES, (0x4000, -0x8000, 0x7FFF)))
    assert list(ang.angles_deg) == [90.0, -180.0, 180 * 32767 / 32768]


def test_matrix_words_are_column_major():
    words = tuple(range(1, 10))  # M11, M21, M31, M12, ...
    m = record_values(Record(2, Format.MATRIX, words)).matrix * 32768
    assert m[1, 0] == 2 and m[0, 1] == 4 and m[2, 1] == 6 and m[0, 2] == 7


def test_feedthrough_buttons_and_bad_data():
    ft = Record(2, Format.FEEDTHROUGH, (-0x7E00,))  # 0x8200: high byte 0x82, 0x80 masked off
    assert decode_records(ft.encode())[0].feedthrough_buttons == 0x02
    bad = decode_records(Record(4, Format.BAD_DATA, (0,) * 7).encode())[0]
    assert bad.format == Format.BAD_DATA
    with pytest.raises(ProtocolError):
        record_values(bad)


@pytest.mark.parametrize(("raw", "field"), [
    (bytes([0x00, 0x31]) + bytes(6), "address"),
    (bytes([0x02, 0x23]) + bytes(4), "words"),
    (bytes([0x02, 0x35]) + bytes(6), "format"),
    (bytes([0x02, 0x61]) + bytes(2), "format"),
    (bytes([0x02]), "record"),
])
def test_malformed_bodies_name_the_field(raw, field):
    with pytest.raises(ProtocolError) as exc:
        decode_records(raw)
    assert exc.value.field == field


def test_strict_demands_ascending_addresses():
    body = encode_records([Record(3, 1, (0, 0, 0)), Record(2, 1, (0, 0, 0))])
    assert len(decode_records(body)) == 2
    with pytest.raises(ProtocolError, match="ascending"):
        decode_records(body, strict=True)


def test_scaling_divisor_is_32768():
    v = record_values(Record(2, Format.POSITION, (16384, 1, -1)), full_scale=144)
    assert v.position[0] == 72.0
    assert math.isclose(v.position[1], 144 / 32768)
    assert np.all(np.isfinite(v.position))
