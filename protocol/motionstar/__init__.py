"""The MotionStar Ethernet ("BIRDNET", protocol 3) codec, sans-I/O.

Bytes in, values out; values in, bytes out; no sockets. See ../shared/specs/motionstar.md;
the spec's open choices live in `protocol.motionstar.choices`.
"""

from protocol.motionstar.codes import (
    FORMAT_NAMES,
    FORMAT_WORDS,
    PROTOCOL_VERSION,
    ErrorCode,
    Format,
    Msg,
    setup_format_byte,
)
from protocol.motionstar.errors import ProtocolError
from protocol.motionstar.frames import TrackerToRoom
from protocol.motionstar.header import HEADER_SIZE, Header, decode_header
from protocol.motionstar.records import (
    Record,
    RecordValues,
    decode_records,
    encode_records,
    record_values,
    values_record,
)
from protocol.motionstar.status import (
    BirdStatus,
    SystemStatus,
    decode_bird_status,
    decode_system_status,
)
from protocol.motionstar.stream import Packet, StreamReassembler, encode_packet

__all__ = [
    "FORMAT_NAMES", "FORMAT_WORDS", "HEADER_SIZE", "PROTOCOL_VERSION", "BirdStatus", "ErrorCode",
    "Format", "Header", "Msg", "Packet", "ProtocolError", "Record", "RecordValues",
    "StreamReassembler", "SystemStatus", "TrackerToRoom", "decode_bird_status",
    "decode_header", "decode_records", "decode_system_status", "encode_packet",
    "encode_records", "record_values", "setup_format_byte", "values_record",
]
