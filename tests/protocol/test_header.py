"""The 16-byte header: round trips, exact bytes, and impossible headers named by field."""

import pytest
from hypothesis import given, settings

from protocol.motionstar import HEADER_SIZE, Header, Msg, ProtocolError, decode_header
from tests.protocol.strategies import headers


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(headers())
def test_header_round_trip(h):
    raw = h.encode()
    assert len(raw) == HEADER_SIZE
    assert decode_header(raw) == h


def test_header_exact_bytes_big_endian():
    h = Header(sequence=0x0102, type=Msg.RSP_GET_STATUS, xtype=3, number_bytes=70,
               time=0x0A0B0C0D, milliseconds=999, error_code=9, error_code_extension=0x1234)
    assert h.encode() == bytes([0x01, 0x02, 0x03, 0xE7, 0x0A, 0x0B, 0x0C, 0x0D, 201, 3, 3, 9,
                                0x12, 0x34, 0x00, 70])
    assert h.timestamp == pytest.approx(0x0A0B0C0D + 0.999)


@pytest.mark.parametrize(("offset", "value", "field"), [
    (10, 2, "protocol"), (8, 99, "type"), (14, 0xFF, "number_bytes"), (2, 0xFF, "milliseconds"),
])
def test_impossible_header_names_field_and_offset(offset, value, field):
    raw = bytearray(Header(7, Msg.DATA_PACKET_MULTI, number_bytes=16).encode())
    raw[offset] = value
    with pytest.raises(ProtocolError) as exc:
        decode_header(bytes(raw), stream_offset=1000)
    assert exc.value.field == field
    assert exc.value.offset == 1000 + offset
    assert field in str(exc.value)


def test_bare_message_with_body_is_impossible():
    raw = bytearray(Header(1, Msg.RSP_WAKE_UP).encode())
    raw[15] = 4
    with pytest.raises(ProtocolError, match="number_bytes"):
        decode_header(bytes(raw))
