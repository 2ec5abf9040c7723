"""Packets and the stream reassembler: arbitrary chunks in, whole packets out, with resync."""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

from protocol.motionstar.codes import (
    BARE_CODES,
    DATA_CODES,
    KNOWN_CODES,
    PROTOCOL_VERSION,
    Msg,
)
from protocol.motionstar.errors import ProtocolError
from protocol.motionstar.header import HEADER_SIZE, Header, decode_header
from protocol.motionstar.records import decode_records
from protocol.motionstar.status import BIRD_SIZE, decode_system_status


class Packet(NamedTuple):
    """One whole packet: its header, its body, and the stream offset where it began."""

    header: Header
    body: bytes = b""
    offset: int = 0

    @property
    def type(self) -> int:
        """The message code."""
        return self.header.type

    def encode(self) -> bytes:
        """Header and body bytes (number_bytes taken from the body)."""
        h = self.header
        if h.number_bytes != len(self.body):
            h = h._replace(number_bytes=len(self.body))
        return h.encode() + self.body


def encode_packet(type: int, sequence: int, body: bytes = b"", *, xtype: int = 0,
                  time: int = 0, milliseconds: int = 0, error_code: int = 0,
                  error_code_extension: int = 0) -> bytes:
    """One packet's bytes, header packed field by field, big-endian."""
    return Header(sequence & 0xFFFF, int(type), xtype, len(body), time, milliseconds,
                  PROTOCOL_VERSION, error_code, error_code_extension).encode() + body


def validate_body(header: Header, body: bytes | bytearray | memoryview, offset: int = 0) -> None:
    """Strict structural check of a body against its header (ProtocolError when impossible).

    Used while resynchronising: a candidate packet found in the middle of garbage must look
    exactly like what a chassis or a client sends.
    """
    typ, n = header.type, len(body)
    base = offset + HEADER_SIZE
    if typ in DATA_CODES:
        decode_records(body, strict=True, base_offset=base)
    elif typ in (Msg.RSP_GET_STATUS, Msg.SEND_SETUP):
        if header.xtype == 0:
            if n == 0 and typ == Msg.RSP_GET_STATUS and header.error_code:
                return
            decode_system_status(body)
        elif n != BIRD_SIZE and not (n == 0 and header.error_code):
            raise ProtocolError(f"bird block of {n} bytes, expected {BIRD_SIZE}",
                                offset=base, field="number_bytes")
    elif n:
        raise ProtocolError(f"message code {typ} with an unexpected body of {n} bytes",
                            offset=offset + 14, field="number_bytes")


class StreamReassembler:
    """Feed it TCP bytes in any chunking; take whole packets out.

    An impossible header raises ProtocolError (offset and field named) from `next_packet`; the
    reassembler has then already moved one byte on and is in resync mode, where it looks for the
    next offset that holds a structurally valid packet followed by a plausible header.
    """

    def __init__(self, max_buffer: int = 1 << 16) -> None:
        self._buf = bytearray()
        self._pos = 0
        self._base = 0  # stream offset of self._buf[0]
        self._max_buffer = max_buffer
        self.resyncing = False
        self.packets = 0
        self.errors = 0
        self.skipped_bytes = 0

    @property
    def pending(self) -> int:
        """Bytes buffered and not yet part of a yielded packet."""
        return len(self._buf) - self._pos

    @property
    def stream_offset(self) -> int:
        """Stream offset of the first unconsumed byte."""
        return self._base + self._pos

    def feed(self, data: bytes | bytearray | memoryview) -> None:
        """Append received bytes."""
        if self._pos and self._pos == len(self._buf):
            self._base += self._pos
            self._buf.clear()
            self._pos = 0
        elif self._pos > 8192:
            self._base += self._pos
            del self._buf[:self._pos]
            self._pos = 0
        self._buf += data

    def next_packet(self) -> Packet | None:
        """The next whole packet, None when more bytes are needed; ProtocolError on bad bytes."""
        if self.resyncing:
            return self._resync()
        buf, pos = self._buf, self._pos
        if len(buf) - pos < HEADER_SIZE:
            return None
        try:
            header = decode_header(buf, pos, self._base + pos)
        except ProtocolError:
            self.errors += 1
            self.resyncing = True
            self._pos += 1
            self.skipped_bytes += 1
            raise
        end = pos + HEADER_SIZE + header.number_bytes
        if end > len(buf):
            return None
        self._pos = end
        self.packets += 1
        return Packet(header, bytes(buf[pos + HEADER_SIZE:end]), self._base + pos)

    def _plausible_header(self, i: int) -> Header | None:
        buf = self._buf
        if buf[i + 10] != PROTOCOL_VERSION or buf[i + 8] not in KNOWN_CODES:
            return None
        try:
            return decode_header(buf, i, self._base + i)
        except ProtocolError:
            return None

    def _resync(self) -> Packet | None:
        buf = self._buf
        size = len(buf)
        first_incomplete = None
        for i in range(self._pos, size - HEADER_SIZE + 1):
            header = self._plausible_header(i)
            if header is None:
                continue
            end = i + HEADER_SIZE + header.number_bytes
            if end > size:
                if first_incomplete is None:
                    first_incomplete = i
                continue
            body = bytes(buf[i + HEADER_SIZE:end])
            try:
                validate_body(header, body, self._base + i)
            except ProtocolError:
                continue
            if end + HEADER_SIZE <= size and self._plausible_header(end) is None:
                continue  # what follows a real packet is another packet
            if header.type in BARE_CODES and first_incomplete is not None \
                    and end + HEADER_SIZE > size:
                continue  # too weak on its own to overrule an earlier candidate
            self.skipped_bytes += i - self._pos
            self._pos = end
            self.resyncing = False
            self.packets += 1
            return Packet(header, body, self._base + i)
        keep_from = first_incomplete if first_incomplete is not None \
            else max(self._pos, size - HEADER_SIZE + 1)
        if size - keep_from > self._max_buffer:
            keep_from = size - HEADER_SIZE + 1
        self.skipped_bytes += keep_from - self._pos
        self._pos = keep_from
        return None

    def drain(self) -> list[Packet]:
        """Every whole packet now available; ProtocolErrors are counted in `errors`, not raised."""
        out = []
        while True:
            try:
                packet = self.next_packet()
            except ProtocolError:
                continue
            if packet is None:
                return out
            out.append(packet)

    def __iter__(self) -> Iterator[Packet]:
        return iter(self.drain())
