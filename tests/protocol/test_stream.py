"""The reassembler: any chunking, impossible headers, garbage and resync."""

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.motionstar import (
    BirdStatus,
    Format,
    Header,
    Msg,
    ProtocolError,
    Record,
    StreamReassembler,
    SystemStatus,
    encode_packet,
    encode_records,
)


def sample_stream(n=6):
    body = encode_records([Record(a, Format.POS_QUAT, (a, -a, 7, 32767, 0, -1, 5))
                           for a in (2, 3, 4)])
    pkts = [encode_packet(Msg.RSP_WAKE_UP, 1), encode_packet(Msg.RSP_GET_STATUS, 2,
            SystemStatus(devices=bytes([0xD1, 0xE0, 0xE0, 0xE0])).encode()),
            encode_packet(Msg.RSP_GET_STATUS, 3, BirdStatus().encode(), xtype=2)]
    pkts += [encode_packet(Msg.DATA_PACKET_MULTI, 10 + k, body, time=1_700_000_000 + k,
                           milliseconds=k) for k in range(n)]
    return pkts


def test_one_byte_at_a_time():
    pkts = sample_stream()
    r = StreamReassembler()
    got = []
    for byte in b"".join(pkts):
        r.feed(bytes([byte]))
        got += r.drain()
    assert [p.encode() for p in got] == pkts
    assert r.errors == 0 and r.pending == 0
    assert got[4].offset == sum(len(p) for p in pkts[:4])


@settings(deadline=None)  # a shared 2-core machine: no per-example deadline
@given(st.lists(st.integers(1, 200), min_size=1, max_size=40))
def test_random_chunks(cuts):
    pkts = sample_stream()
    data = b"".join(pkts)
    r = StreamReassembler()
    got, pos = [], 0
    for c in cuts * 20:
        if pos >= len(data):
            break
        r.feed(data[pos:pos + c])
        pos += c
        got += r.drain()
    r.feed(data[pos:])
    got += r.drain()
    assert [p.encode() for p in got] == pkts


def test_many_packets_in_one_chunk():
    pkts = sample_stream(50)
    r = StreamReassembler()
    r.feed(b"".join(pkts))
    assert len(r.drain()) == len(pkts)


def test_impossible_header_raises_with_stream_offset_then_resyncs():
    pkts = sample_stream(3)
    bad = bytearray(pkts[3])
    bad[10] = 9  # protocol byte
    data = b"".join(pkts[:3]) + bytes(bad) + b"".join(pkts[4:])
    r = StreamReassembler()
    r.feed(data)
    for _ in range(3):
        assert r.next_packet() is not None
    with pytest.raises(ProtocolError) as exc:
        r.next_packet()
    assert exc.value.field == "protocol"
    assert exc.value.offset == sum(len(p) for p in pkts[:3]) + 10
    rest = r.drain()
    assert [p.encode() for p in rest] == pkts[4:]


@settings(max_examples=300, deadline=None)
@given(garbage=st.binary(min_size=1, max_size=300), chunk=st.integers(1, 64),
       seed=st.integers(0, 2**16))
def test_garbage_only_protocol_errors_and_next_good_packet_recovered(garbage, chunk, seed):
    pkts = sample_stream(3)
    good = pkts[3:]
    data = pkts[0] + garbage + b"".join(good)
    rng = random.Random(seed)
    r = StreamReassembler()
    got = []
    pos = 0
    while pos < len(data):
        step = rng.randint(1, chunk)
        r.feed(data[pos:pos + step])
        pos += step
        while True:
            try:
                p = r.next_packet()
            except ProtocolError:
                continue  # the only exception allowed
            if p is None:
                break
            got.append(p.encode())
    assert got[0] == pkts[0]
    # Every good packet after the garbage comes out, in order, as the last packets.
    assert got[-len(good):] == good


def test_garbage_of_random_bytes_counts_errors_and_skips():
    rng = random.Random(5)
    garbage = bytes(rng.randrange(256) for _ in range(500))
    pkts = sample_stream(4)
    r = StreamReassembler()
    r.feed(garbage + b"".join(pkts))
    got = r.drain()
    assert [p.encode() for p in got][-len(pkts):] == pkts
    assert r.errors >= 1 and r.skipped_bytes >= 400


@st.composite
def any_packet(draw):
    from protocol.motionstar.codes import BARE_CODES
    from tests.protocol.strategies import headers, record_lists


    kind = draw(st.sampled_from(["bare", "system", "bird", "data"]))
    if kind == "bare":
        h = draw(headers(body_len=0).filter(lambda h: h.type in BARE_CODES))
        return h, b""
    if kind == "system":
        body = SystemStatus(measurement_rate_hz=draw(st.integers(20_000, 144_000)) / 1000,
                            devices=draw(st.binary(max_size=120))).encode()
        code = draw(st.sampled_from([Msg.RSP_GET_STATUS, Msg.SEND_SETUP]))
        return Header(draw(st.integers(0, 0xFFFF)), int(code), 0, len(body)), body
    if kind == "bird":
        body = BirdStatus(fbb_address=draw(st.integers(1, 120))).encode()
        code = draw(st.sampled_from([Msg.RSP_GET_STATUS, Msg.SEND_SETUP]))
        return Header(draw(st.integers(0, 0xFFFF)), int(code), draw(st.integers(1, 120)),
                      70), body
    body = encode_records(draw(record_lists()))
    code = draw(st.sampled_from([Msg.DATA_PACKET_MULTI, Msg.DATA_PACKET_SINGLE]))
    return Header(draw(st.integers(0, 0xFFFF)), int(code), 0, len(body),
                  draw(st.integers(0, 2**32 - 1)), draw(st.integers(0, 999))), body


@settings(max_examples=150, deadline=None)
@given(st.lists(any_packet(), min_size=1, max_size=8), st.integers(1, 97))
def test_every_message_round_trips_through_the_stream(items, chunk):
    from protocol.motionstar import decode_bird_status, decode_records, decode_system_status
    from protocol.motionstar.stream import validate_body

    data = b"".join(h.encode() + body for h, body in items)
    r = StreamReassembler()
    got = []
    for i in range(0, len(data), chunk):
        r.feed(data[i:i + chunk])
        got += r.drain()
    assert r.errors == 0
    assert [(p.header, p.body) for p in got] == items
    for p in got:
        validate_body(p.header, p.body)  # what a resync would accept, too
        if p.type in (Msg.DATA_PACKET_MULTI, Msg.DATA_PACKET_SINGLE):
            assert encode_records(decode_records(p.body)) == p.body
        elif p.body and p.header.xtype == 0:
            assert decode_system_status(p.body).encode() == p.body
        elif p.body:
            assert decode_bird_status(p.body).encode() == p.body


def test_fake_long_header_in_garbage_does_not_swallow_the_next_packet():
    pkts = sample_stream(3)
    # A plausible header claiming a 4000-byte status body, then junk, then good packets.
    fake = Header(9, Msg.RSP_GET_STATUS, 0, 4000).encode()
    data = pkts[0] + b"\xff" + fake + b"\x55" * 40 + b"".join(pkts[3:])
    r = StreamReassembler()
    got = []
    for byte in data:  # one byte at a time, the hardest case for a resync
        r.feed(bytes([byte]))
        got += r.drain()
    assert [p.encode() for p in got] == [pkts[0], *pkts[3:]]


def test_after_resync_normal_framing_resumes():
    pkts = sample_stream(8)
    r = StreamReassembler()
    r.feed(pkts[3] + b"\x00\x01\x02" + b"".join(pkts[4:]))
    got = r.drain()
    assert len(got) == 1 + len(pkts[4:]) and not r.resyncing
    assert r.errors == 1 and r.skipped_bytes == 3
