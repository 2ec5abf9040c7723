"""Message codes, data formats, status bits and error codes of the MotionStar protocol."""

from __future__ import annotations

from enum import IntEnum

PROTOCOL_VERSION = 3
TCP_PORT = 6000
UDP_PORT = 5000


class Msg(IntEnum):
    """Message code: the header's `type` byte."""

    WAKE_UP = 10
    RSP_WAKE_UP = 20
    SHUT_DOWN = 11
    RSP_SHUT_DOWN = 21
    GET_STATUS = 101
    RSP_GET_STATUS = 201
    SEND_SETUP = 102
    RSP_SEND_SETUP = 202
    SINGLE_SHOT = 103
    RUN_CONTINUOUS = 104
    RSP_RUN_CONTINUOUS = 204
    STOP_DATA = 105
    RSP_STOP_DATA = 205
    SEND_DATA = 106
    RSP_SEND_DATA = 206
    SYNC_SEQUENCE = 30
    RSP_SYNC_SEQUENCE = 31
    DATA_PACKET_MULTI = 210
    DATA_PACKET_ACK = 211
    DATA_PACKET_SINGLE = 212
    RSP_ILLEGAL = 40
    RSP_UNKNOWN = 50


KNOWN_CODES = frozenset(int(m) for m in Msg)

#: Messages that never carry a body; a header of one of these with number_bytes > 0 is impossible.
BARE_CODES = frozenset(int(m) for m in (
    Msg.WAKE_UP, Msg.RSP_WAKE_UP, Msg.SHUT_DOWN, Msg.RSP_SHUT_DOWN, Msg.GET_STATUS,
    Msg.RSP_SEND_SETUP, Msg.SINGLE_SHOT, Msg.RUN_CONTINUOUS, Msg.RSP_RUN_CONTINUOUS,
    Msg.STOP_DATA, Msg.RSP_STOP_DATA, Msg.SEND_DATA, Msg.SYNC_SEQUENCE, Msg.RSP_SYNC_SEQUENCE,
))

DATA_CODES = frozenset((int(Msg.DATA_PACKET_MULTI), int(Msg.DATA_PACKET_SINGLE)))


class Format(IntEnum):
    """Record format code (low nibble of the setup byte, high nibble of a record's byte 1)."""

    NONE = 0
    POSITION = 1
    ANGLES = 2
    MATRIX = 3
    POS_ANGLES = 4
    POS_MATRIX = 5
    QUATERNION = 7
    POS_QUAT = 8
    FEEDTHROUGH = 14
    BAD_DATA = 15


#: Words per format, for the formats whose size is fixed.
FORMAT_WORDS = {
    Format.NONE: 0, Format.POSITION: 3, Format.ANGLES: 3, Format.MATRIX: 9,
    Format.POS_ANGLES: 6, Format.POS_MATRIX: 12, Format.QUATERNION: 4, Format.POS_QUAT: 7,
}

#: Command-line names of the pose formats.
FORMAT_NAMES = {
    "pos": Format.POSITION, "angles": Format.ANGLES, "matrix": Format.MATRIX,
    "pos-angles": Format.POS_ANGLES, "pos-matrix": Format.POS_MATRIX,
    "quat": Format.QUATERNION, "pos-quat": Format.POS_QUAT,
}


def setup_format_byte(fmt: Format) -> int:
    """The bird-setup `dataFormat` byte: high nibble word count, low nibble format code."""
    return (FORMAT_WORDS[Format(fmt)] << 4) | int(fmt)


def parse_setup_format_byte(value: int) -> Format:
    """The format of a bird-setup `dataFormat` byte; ValueError when words and code disagree."""
    fmt = Format(value & 0x0F)
    if FORMAT_WORDS.get(fmt) != value >> 4:
        raise ValueError(f"dataFormat 0x{value:02x}: word count does not match format {fmt.name}")
    return fmt


# System status `all` bits.
SYS_RUNNING = 0x80
SYS_ERROR = 0x40
SYS_FBB_ERROR = 0x20
SYS_LOCAL_CHASSIS_ERROR = 0x10
SYS_LOCAL_POWER_ERROR = 0x08
SYS_MASTER = 0x04
SYS_ERROR_BITS = SYS_ERROR | SYS_FBB_ERROR | SYS_LOCAL_CHASSIS_ERROR | SYS_LOCAL_POWER_ERROR

# FBB device byte bits.
DEV_ACCESSIBLE = 0x80
DEV_RUNNING = 0x40
DEV_HAS_SENSOR = 0x20
DEV_IS_ERC = 0x10
DEV_ERT_MASK = 0x0F

# Bird status bits.
BIRD_ERROR = 0x80
BIRD_RUNNING = 0x40
BIRD_BUTTONS_PRESENT = 0x08
BIRD_SENSOR_PRESENT = 0x04
BIRD_TRANSMITTER_PRESENT = 0x02
BIRD_TRANSMITTER_RUNNING = 0x01

# Bird setup bits.
SETUP_SUDDEN_OUTPUT_FILTER = 0x20
SETUP_XYZ_REFERENCE = 0x10
SETUP_APPEND_BUTTONS = 0x08
SETUP_AC_NARROW = 0x04
SETUP_AC_WIDE = 0x02
SETUP_DC_FILTER = 0x01

# Bird ids.
ID_6DFOB, ID_6DERC, ID_6DBOF, ID_PCBIRD, ID_SPACEPAD, ID_MOTIONSTAR, ID_WIRELESS = range(1, 8)


class ErrorCode(IntEnum):
    """Header `error_code`: the server's complaint about the client's previous packet."""

    NONE = 0
    ONE_MISSING = 1
    TWO_OR_MORE_MISSING = 2
    MANY_MISSING = 3
    SEQUENCE_REPEATED = 4
    UNEXPECTED_TYPE = 6
    UNDETERMINABLE = 7
    NO_SUCH_DEVICE = 8
    ILLEGAL_SETUP = 9
    NOT_READY = 100
