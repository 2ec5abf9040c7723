"""The simulated chassis over real TCP, driven with the bare codec, as a real driver sees it."""

import asyncio
import time

import pytest

from protocol.motionstar import (
    Format,
    Msg,
    StreamReassembler,
    SystemStatus,
    decode_bird_status,
    decode_records,
    decode_system_status,
    encode_packet,
)
from simulators.chassis import SimulatedChassis


class RawDriver:
    """A minimal driver: send a request, read whole packets."""

    def __init__(self, reader, writer):
        self.reader, self.writer = reader, writer
        self.reasm = StreamReassembler()
        self.seq = 100

    @classmethod
    async def connect(cls, port):
        return cls(*await asyncio.open_connection("127.0.0.1", port))

    async def packet(self, timeout=1.0):
        async with asyncio.timeout(timeout):
            while True:
                p = self.reasm.next_packet()
                if p is not None:
                    return p
                data = await self.reader.read(4096)
                assert data, "connection closed"
                self.reasm.feed(data)

    async def ask(self, code, xtype=0, body=b"", expect=None):
        self.seq += 1
        self.writer.write(encode_packet(code, self.seq, body, xtype=xtype))
        while True:
            p = await self.packet()
            if expect is None or p.type == expect:
                return p

    async def close(self):
        self.writer.close()
        await self.writer.wait_closed()


@pytest.fixture
async def chassis():
    c = SimulatedChassis("still", rate_hz=80)
    await c.start()
    yield c
    await c.close()


async def test_session_as_the_spec_describes(chassis):
    d = await RawDriver.connect(chassis.port)
    t_before = int(time.time())
    p = await d.ask(Msg.WAKE_UP)
    assert p.type == Msg.RSP_WAKE_UP and p.header.sequence == d.seq
    assert p.header.protocol == 3 and p.header.number_bytes == 0 and p.header.error_code == 0
    assert p.header.time >= t_before
    p = await d.ask(Msg.GET_STATUS)
    assert p.type == Msg.RSP_GET_STATUS
    system = decode_system_status(p.body)
    assert system.all == 0x84 and system.chassis_number == 1
    assert p.body[5:11] == b"080000"
    assert system.devices == bytes([0xD1, 0xE0, 0xE0, 0xE0])
    erc = decode_bird_status((await d.ask(Msg.GET_STATUS, xtype=1)).body)
    assert (erc.id, erc.status, erc.transmitter_type) == (2, 0x43, 0x90)
    head = decode_bird_status((await d.ask(Msg.GET_STATUS, xtype=2)).body)
    hand = decode_bird_status((await d.ask(Msg.GET_STATUS, xtype=3)).body)
    assert (head.id, head.status, head.scaling, head.data_format, head.report_rate) == \
        (6, 0x44, 0x0090, 0x64, 1)
    assert hand.status == 0x4C
    none = await d.ask(Msg.GET_STATUS, xtype=9)
    assert none.header.error_code == 8 and none.body == b""
    # New rate through the system block (16-byte form), new format with buttons on a hand.
    p = await d.ask(Msg.SEND_SETUP, body=SystemStatus(measurement_rate_hz=100.0)
                    .encode(head_only=True))
    assert p.type == Msg.RSP_SEND_SETUP and p.header.error_code == 0 and not p.body
    assert decode_system_status((await d.ask(Msg.GET_STATUS)).body).measurement_rate_hz == 100
    p = await d.ask(Msg.SEND_SETUP, xtype=3, body=hand.configured(Format.POS_QUAT).encode())
    assert p.header.error_code == 0
    bad = bytearray(hand.encode())
    bad[6] = 0x65
    assert (await d.ask(Msg.SEND_SETUP, xtype=3, body=bytes(bad))).header.error_code == 9
    # Single shot: one data packet.
    shot = await d.ask(Msg.SINGLE_SHOT)
    assert shot.type == Msg.DATA_PACKET_MULTI and shot.header.sequence == d.seq
    recs = decode_records(shot.body)
    assert [r.address for r in recs] == [2, 3, 4]
    assert recs[0].format == Format.POS_ANGLES and recs[0].buttons is None
    assert recs[1].format == Format.POS_QUAT and recs[1].buttons is not None
    assert recs[2].format == Format.POS_ANGLES and recs[2].buttons is None
    # Continuous: data numbered up from the RUN response's number, one every 10 ms at 100 Hz.
    run = await d.ask(Msg.RUN_CONTINUOUS, expect=Msg.RSP_RUN_CONTINUOUS)
    assert run.header.number_bytes == 0
    seqs, times = [], []
    for _ in range(30):
        p = await d.packet()
        seqs.append(p.header.sequence)
        times.append(time.monotonic())
    assert seqs == [(run.header.sequence + 1 + k) & 0xFFFF for k in range(30)]
    interval = (times[-1] - times[0]) / 29
    assert interval == pytest.approx(0.010, abs=0.002)
    stop = await d.ask(Msg.STOP_DATA, expect=Msg.RSP_STOP_DATA)
    assert stop.header.sequence == d.seq
    with pytest.raises(TimeoutError):
        await d.packet(timeout=0.1)  # nothing after the stop
    p = await d.ask(Msg.SHUT_DOWN)
    assert p.type == Msg.RSP_SHUT_DOWN and not chassis.awake
    await d.close()


async def test_wake_while_awake_errs_until_shut_down(chassis):
    d = await RawDriver.connect(chassis.port)
    assert (await d.ask(Msg.WAKE_UP)).header.error_code == 0
    await d.close()  # gone without a shutdown: the chassis stays awake
    d = await RawDriver.connect(chassis.port)
    assert (await d.ask(Msg.WAKE_UP)).header.error_code != 0
    await d.ask(Msg.SHUT_DOWN)
    assert (await d.ask(Msg.WAKE_UP)).header.error_code == 0
    await d.close()


async def test_requests_before_wake_up_are_illegal_and_silent_shutdown_option():
    c = SimulatedChassis("still", answer_shutdown=False)
    await c.start()
    d = await RawDriver.connect(c.port)
    assert (await d.ask(Msg.GET_STATUS)).type == Msg.RSP_ILLEGAL
    await d.ask(Msg.WAKE_UP)
    d.seq += 1
    d.writer.write(encode_packet(Msg.SHUT_DOWN, d.seq))
    with pytest.raises(TimeoutError):
        await d.packet(timeout=0.2)
    assert not c.awake
    await d.close()
    await c.close()


async def test_report_rate_divides_the_measurement_rate(chassis):
    d = await RawDriver.connect(chassis.port)
    await d.ask(Msg.WAKE_UP)
    head = decode_bird_status((await d.ask(Msg.GET_STATUS, xtype=2)).body)
    await d.ask(Msg.SEND_SETUP, xtype=2, body=head.configured(Format.POSITION, report_rate=2)
                .encode())
    await d.ask(Msg.RUN_CONTINUOUS, expect=Msg.RSP_RUN_CONTINUOUS)
    counts = {2: 0, 3: 0}
    for _ in range(20):
        for r in decode_records((await d.packet()).body):
            counts.setdefault(r.address, 0)
            counts[r.address] += 1
    assert counts[3] == 20 and counts[2] == 10
    await d.close()


async def test_client_sequence_gaps_are_reported_in_error_code(chassis):
    d = await RawDriver.connect(chassis.port)
    await d.ask(Msg.WAKE_UP)
    assert (await d.ask(Msg.GET_STATUS)).header.error_code == 0
    d.seq += 1  # one of our packets "lost"
    assert (await d.ask(Msg.GET_STATUS)).header.error_code == 1
    d.seq += 3
    assert (await d.ask(Msg.GET_STATUS)).header.error_code == 2
    d.seq -= 1  # the same number again
    assert (await d.ask(Msg.GET_STATUS)).header.error_code == 4
    await d.close()


@pytest.mark.parametrize("clock", ["start", "stream"])
async def test_script_clock_starts_with_the_simulator_or_with_each_stream(clock):
    # "stream": every client that starts the stream meets the visitor at the script's start
    # (the demo's servers, one per stop); "start": one clock since the simulator started.
    c = SimulatedChassis("still", rate_hz=80, script_clock=clock)
    await c.start()
    try:
        for _ in range(2):  # a second client (a new server) as well as the first
            await asyncio.sleep(0.3)
            d = await RawDriver.connect(c.port)
            await d.ask(Msg.WAKE_UP)
            await d.ask(Msg.RUN_CONTINUOUS, expect=Msg.RSP_RUN_CONTINUOUS)
            await d.packet()
            if clock == "stream":
                assert c.uptime < 0.25
            else:
                assert c.uptime >= 0.3
            await d.ask(Msg.SHUT_DOWN)
            await d.close()
    finally:
        await c.close()
    with pytest.raises(ValueError, match="script_clock"):
        SimulatedChassis("still", script_clock="later")
