"""The 16-byte packet header, big-endian field by field."""

from __future__ import annotations

import struct
from typing import NamedTuple

from protocol.motionstar.choices import MAX_BODY_BYTES, MILLISECONDS_IS_TIMESTAMP_PART
from protocol.motionstar.codes import BARE_CODES, KNOWN_CODES, PROTOCOL_VERSION
from protocol.motionstar.errors import ProtocolError

HEADER = struct.Struct(">HHIBBBBHH")
HEADER_SIZE = HEADER.size  # 16


class Header(NamedTuple):
    """One packet header; `number_bytes` is the length of the body that follows.

    A NamedTuple, not a dataclass: building one per packet must cost well under a microsecond.
    """

    sequence: int
    type: int
    xtype: int = 0
    number_bytes: int = 0
    time: int = 0
    milliseconds: int = 0
    protocol: int = PROTOCOL_VERSION
    error_code: int = 0
    error_code_extension: int = 0

    @property
    def timestamp(self) -> float:
        """The server's timestamp in seconds since 1970 (millisecond resolution)."""
        return self.time + self.milliseconds / 1000.0

    def encode(self) -> bytes:
        """The 16 header bytes."""
        try:
            return HEADER.pack(self.sequence & 0xFFFF, self.milliseconds, self.time, self.type,
                               self.xtype, self.protocol, self.error_code,
                               self.error_code_extension, self.number_bytes)
        except struct.error as exc:
            raise ProtocolError(f"header field out of range: {exc}", field="header") from exc


_make_header = Header._make


def decode_header(data: bytes | bytearray | memoryview, offset: int = 0,
                  stream_offset: int | None = None) -> Header:
    """Decode and validate a header at `offset`; ProtocolError names the offending field."""
    if len(data) - offset < HEADER_SIZE:
        raise ProtocolError(f"header needs {HEADER_SIZE} bytes, got {len(data) - offset}",
                            offset=offset if stream_offset is None else stream_offset,
                            field="header")
    seq, ms, secs, typ, xtype, proto, err, ext, nbytes = HEADER.unpack_from(data, offset)
    where = offset if stream_offset is None else stream_offset
    if proto != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol byte is {proto}, expected {PROTOCOL_VERSION}",
                            offset=where + 10, field="protocol")
    if typ not in KNOWN_CODES:
        raise ProtocolError(f"unknown message code {typ}", offset=where + 8, field="type")
    if nbytes > MAX_BODY_BYTES:
        raise ProtocolError(f"body length {nbytes} over the bound {MAX_BODY_BYTES}",
                            offset=where + 14, field="number_bytes")
    if nbytes and typ in BARE_CODES:
        raise ProtocolError(f"message code {typ} carries no body but number_bytes is {nbytes}",
                            offset=where + 14, field="number_bytes")
    if MILLISECONDS_IS_TIMESTAMP_PART and ms > 999:
        raise ProtocolError(f"milliseconds is {ms}, over 999", offset=where + 2,
                            field="milliseconds")
    return _make_header((seq, typ, xtype, nbytes, secs, ms, proto, err, ext))
