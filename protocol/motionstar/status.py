"""System status / system setup block and the 70-byte bird status / bird setup block."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field, replace

from protocol.motionstar.choices import (
    DEFAULT_FULL_SCALE_INCHES,
    FBB_DEVICE_BYTE_OFFSET,
    MAX_RATE_HZ,
    MIN_RATE_HZ,
)
from protocol.motionstar.codes import (
    BIRD_BUTTONS_PRESENT,
    BIRD_SENSOR_PRESENT,
    DEV_HAS_SENSOR,
    DEV_IS_ERC,
    SETUP_APPEND_BUTTONS,
    SYS_ERROR_BITS,
    SYS_RUNNING,
    Format,
    parse_setup_format_byte,
    setup_format_byte,
)
from protocol.motionstar.errors import ProtocolError

SYSTEM_HEAD = struct.Struct(">BBBBB6sBBBBB")  # 16 bytes
SYSTEM_HEAD_SIZE = SYSTEM_HEAD.size
BIRD = struct.Struct(">BBBBBBBBHBBB3s7H7H7H3h3h")
BIRD_SIZE = BIRD.size  # 70


def encode_rate(hz: float) -> bytes:
    """Six ASCII digits of Hz x 1000, no terminator: 80 Hz is b'080000'."""
    milli = round(hz * 1000)
    if not 0 <= milli <= 999_999:
        raise ProtocolError(f"measurement rate {hz} Hz does not fit six digits",
                            offset=5, field="measurementRate")
    return f"{milli:06d}".encode("ascii")


def decode_rate(raw: bytes) -> float:
    """Hz from the six ASCII digits of the measurement rate."""
    if len(raw) != 6 or not raw.isdigit():
        raise ProtocolError(f"measurement rate {raw!r} is not six ASCII digits",
                            offset=5, field="measurementRate")
    return int(raw) / 1000.0


def clamp_rate(hz: float) -> float:
    """The measurement rate clamped to what chassis accept (20..144 Hz)."""
    return min(MAX_RATE_HZ, max(MIN_RATE_HZ, float(hz)))


@dataclass(frozen=True)
class SystemStatus:
    """RSP_GET_STATUS xtype 0, and the block sent back with MSG_SEND_SETUP xtype 0."""

    all: int = 0x84
    error: int = 0
    flock_number: int = 0
    server_number: int = 1
    transmitter_number: int = 0x10
    measurement_rate_hz: float = 80.0
    chassis_number: int = 1
    chassis_devices: int = 0
    first_address: int = 1
    software_revision: tuple[int, int] = (3, 0)
    devices: bytes = b""  # byte k describes FBB address k+1

    def device_byte(self, address: int) -> int:
        """The FBB device byte of `address` (1..120), 0 when the block has none for it."""
        k = address - 1
        return self.devices[k] if 0 <= k < len(self.devices) else 0

    def sensor_addresses(self) -> list[int]:
        """Addresses whose device byte says: has a sensor and is not an ERC."""
        return [k + 1 for k, b in enumerate(self.devices)
                if b & DEV_HAS_SENSOR and not b & DEV_IS_ERC]

    @property
    def usable(self) -> bool:
        """Running and no error bit: a client may start on this chassis."""
        return bool(self.all & SYS_RUNNING) and not self.all & SYS_ERROR_BITS

    def encode(self, head_only: bool = False) -> bytes:
        """The block's bytes; `head_only` gives the 16-byte form a SEND_SETUP may carry."""
        try:
            head = SYSTEM_HEAD.pack(
                self.all, self.error, self.flock_number, self.server_number,
                self.transmitter_number, encode_rate(self.measurement_rate_hz),
                self.chassis_number, self.chassis_devices, self.first_address,
                self.software_revision[0], self.software_revision[1])
        except struct.error as exc:
            raise ProtocolError(f"system status field out of range: {exc}",
                                field="system status") from exc
        return head if head_only else head + bytes(self.devices)


def decode_system_status(body: bytes | bytearray | memoryview) -> SystemStatus:
    """Decode a system block of 16 bytes or more (the device bytes follow at 16)."""
    if len(body) < SYSTEM_HEAD_SIZE:
        raise ProtocolError(f"system status needs {SYSTEM_HEAD_SIZE} bytes, got {len(body)}",
                            offset=len(body), field="system status")
    (all_, error, flock, server, transmitter, rate, chassis, chassis_devices, first,
     major, minor) = SYSTEM_HEAD.unpack_from(body, 0)
    return SystemStatus(all_, error, flock, server, transmitter, decode_rate(rate), chassis,
                        chassis_devices, first, (major, minor),
                        bytes(body[FBB_DEVICE_BYTE_OFFSET:]))


@dataclass(frozen=True)
class BirdStatus:
    """The 70-byte bird status (RSP_GET_STATUS xtype = address) and bird setup block."""

    status: int = 0x44
    id: int = 6
    software_revision: tuple[int, int] = (3, 0)
    error_code: int = 0
    setup: int = 0
    data_format: int = 0x64  # setup byte: high nibble words, low nibble format code
    report_rate: int = 1
    scaling: int = DEFAULT_FULL_SCALE_INCHES  # high nibble unit code, low 12 bits full scale
    hemisphere: int = 0
    fbb_address: int = 2
    transmitter_type: int = 0
    spare: bytes = b"\x00\x00\x00"
    alpha_min: tuple[int, ...] = field(default=(0,) * 7)
    alpha_max: tuple[int, ...] = field(default=(0,) * 7)
    vm: tuple[int, ...] = field(default=(0,) * 7)
    xyz_reference_frame: tuple[int, int, int] = (0, 0, 0)
    xyz_angle_align: tuple[int, int, int] = (0, 0, 0)

    @property
    def format(self) -> Format:
        """The configured record format (ProtocolError when the byte is inconsistent)."""
        try:
            return parse_setup_format_byte(self.data_format)
        except ValueError as exc:
            raise ProtocolError(str(exc), offset=6, field="dataFormat") from exc

    @property
    def full_scale(self) -> int:
        """Full-scale position in the bird's unit (144 inches for extended range)."""
        return self.scaling & 0x0FFF

    @property
    def unit_code(self) -> int:
        """Position unit code (0 = inches)."""
        return self.scaling >> 12

    @property
    def has_sensor(self) -> bool:
        """A sensor is present at this address."""
        return bool(self.status & BIRD_SENSOR_PRESENT)

    @property
    def has_buttons(self) -> bool:
        """The bird has buttons."""
        return bool(self.status & BIRD_BUTTONS_PRESENT)

    @property
    def appends_buttons(self) -> bool:
        """The setup asks for the two button bytes after each record."""
        return bool(self.setup & SETUP_APPEND_BUTTONS)

    def configured(self, fmt: Format, *, report_rate: int = 1,
                   buttons: bool | None = None) -> BirdStatus:
        """A copy set up for `fmt` at `report_rate`; buttons default to 'where present'."""
        want = self.has_buttons if buttons is None else buttons
        setup = self.setup | SETUP_APPEND_BUTTONS if want else self.setup & ~SETUP_APPEND_BUTTONS
        return replace(self, data_format=setup_format_byte(fmt), report_rate=report_rate,
                       setup=setup & 0xFF)

    def encode(self) -> bytes:
        """The 70 bytes of the block."""
        if len(self.spare) != 3 or not all(
                len(t) == 7 for t in (self.alpha_min, self.alpha_max, self.vm)):
            raise ProtocolError("bird status tables have the wrong length", field="bird status")
        try:
            return BIRD.pack(
                self.status, self.id, self.software_revision[0], self.software_revision[1],
                self.error_code, self.setup, self.data_format, self.report_rate, self.scaling,
                self.hemisphere, self.fbb_address, self.transmitter_type, self.spare,
                *self.alpha_min, *self.alpha_max, *self.vm, *self.xyz_reference_frame,
                *self.xyz_angle_align)
        except struct.error as exc:
            raise ProtocolError(f"bird status field out of range: {exc}",
                                field="bird status") from exc


def decode_bird_status(body: bytes | bytearray | memoryview) -> BirdStatus:
    """Decode a 70-byte bird block (longer bodies: the first 70 bytes)."""
    if len(body) < BIRD_SIZE:
        raise ProtocolError(f"bird status needs {BIRD_SIZE} bytes, got {len(body)}",
                            offset=len(body), field="bird status")
    v = BIRD.unpack_from(body, 0)
    return BirdStatus(
        status=v[0], id=v[1], software_revision=(v[2], v[3]), error_code=v[4], setup=v[5],
        data_format=v[6], report_rate=v[7], scaling=v[8], hemisphere=v[9], fbb_address=v[10],
        transmitter_type=v[11], spare=v[12], alpha_min=tuple(v[13:20]),
        alpha_max=tuple(v[20:27]), vm=tuple(v[27:34]), xyz_reference_frame=tuple(v[34:37]),
        xyz_angle_align=tuple(v[37:40]))
