"""System and bird status blocks: round trips, the rate digits, device bytes, exact layout."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.motionstar import (
    BirdStatus,
    Format,
    ProtocolError,
    SystemStatus,
    decode_bird_status,
    decode_system_status,
)
from tests.protocol.strategies import s16, u8, u16

sev = st.lists(u16, min_size=7, max_size=7).map(tuple)


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(all_=u8, error=u8, flock=u8, tx=u8, rate=st.integers(0, 999_999), rev=st.tuples(u8, u8),
       devices=st.binary(max_size=120))
def test_system_status_round_trip(all_, error, flock, tx, rate, rev, devices):
    s = SystemStatus(all=all_, error=error, flock_number=flock, transmitter_number=tx,
                     measurement_rate_hz=rate / 1000, software_revision=rev, devices=devices)
    raw = s.encode()
    assert len(raw) == 16 + len(devices)
    assert decode_system_status(raw) == s


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(status=u8, ident=u8, setup=u8, fmt=u8, rr=u8, scaling=u16, hemi=u8, addr=u8, tt=u8,
       amin=sev, amax=sev, vm=sev, ref=st.tuples(s16, s16, s16), align=st.tuples(s16, s16, s16))
def test_bird_status_round_trip(status, ident, setup, fmt, rr, scaling, hemi, addr, tt, amin,
                                amax, vm, ref, align):
    b = BirdStatus(status=status, id=ident, setup=setup, data_format=fmt, report_rate=rr,
                   scaling=scaling, hemisphere=hemi, fbb_address=addr, transmitter_type=tt,
                   alpha_min=amin, alpha_max=amax, vm=vm, xyz_reference_frame=ref,
                   xyz_angle_align=align)
    raw = b.encode()
    assert len(raw) == 70
    assert decode_bird_status(raw) == b


def test_rate_is_six_ascii_digits_of_millihertz():
    raw = SystemStatus(measurement_rate_hz=80.0).encode()
    assert raw[5:11] == b"080000"
    assert decode_system_status(raw[:5] + b"144000" + raw[11:]).measurement_rate_hz == 144.0
    with pytest.raises(ProtocolError) as exc:
        decode_system_status(raw[:5] + b"08x000" + raw[11:])
    assert exc.value.field == "measurementRate" and exc.value.offset == 5


def test_device_bytes_index_address_k_plus_1_and_16_byte_setup_accepted():
    s = SystemStatus(all=0x84, devices=bytes([0xD1, 0xE0, 0xE0, 0x80]))
    assert s.device_byte(1) == 0xD1 and s.device_byte(2) == 0xE0 and s.device_byte(9) == 0
    assert s.sensor_addresses() == [2, 3]  # the ERC at 1 and the bare address 4 carry none
    assert s.usable
    short = decode_system_status(s.encode(head_only=True))
    assert short.devices == b"" and short.measurement_rate_hz == 80.0
    assert not SystemStatus(all=0xC4).usable and not SystemStatus(all=0x04).usable


def test_bird_block_offsets_and_setup_byte():
    b = BirdStatus(status=0x4C, scaling=0x0090, fbb_address=3).configured(Format.POS_QUAT)
    raw = b.encode()
    assert raw[0] == 0x4C and raw[6] == 0x78 and raw[7] == 1
    assert raw[8:10] == b"\x00\x90" and raw[11] == 3
    assert raw[5] & 0x08  # buttons present -> append button data
    assert b.format == Format.POS_QUAT and b.full_scale == 144
    plain = BirdStatus(status=0x44).configured(Format.POS_ANGLES)
    assert plain.data_format == 0x64 and not plain.appends_buttons
    with pytest.raises(ProtocolError, match="dataFormat"):
        _ = BirdStatus(data_format=0x65).format


def test_short_blocks_raise_protocol_error():
    with pytest.raises(ProtocolError):
        decode_bird_status(bytes(69))
    with pytest.raises(ProtocolError):
        decode_system_status(bytes(15))
