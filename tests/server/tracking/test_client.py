"""The tracker client against the simulated chassis over real TCP: every format, every fault."""

import asyncio
import time

import numpy as np
import pytest

from protocol.motionstar import FORMAT_NAMES, Format
from server.tracking.client import TrackerClient
from server.tracking.errors import ChassisTimeout, ChassisUnreachable, NoSensorsFound
from simulators.chassis import SimulatedChassis

POS_TOL_M = 144 * 0.0254 / 32768 * 1.01  # one word of position
ANG_TOL_RAD = 2e-3  # a few words of orientation


async def collect(client, n=None, seconds=None, on_sample=None):
    out = []
    start = time.monotonic()
    async for s in client.samples():
        out.append(s)
        if on_sample is not None:
            on_sample(len(out), s)
        if n is not None and len(out) >= n:
            break
        if seconds is not None and time.monotonic() - start >= seconds:
            break
    return out


def expected_poses(chassis, seq):
    for s, _sent, due in reversed(chassis.send_log):
        if s == seq:
            return chassis.script.poses(due - chassis.started)
    raise AssertionError(f"sequence {seq} was never sent")


def quat_angle(a, b):
    return 2 * np.arccos(np.clip(abs(float(a @ b)), 0, 1))


@pytest.mark.parametrize("name", sorted(FORMAT_NAMES))
async def test_every_format_at_80_hz_matches_the_script(chassis, name):
    fmt = FORMAT_NAMES[name]
    client = TrackerClient("127.0.0.1", chassis.port, rate_hz=80, data_format=fmt)
    samples = await asyncio.wait_for(collect(client, seconds=0.6), 5)
    assert len(samples) >= 40
    assert client.counters.lost == 0 and client.counters.protocol_errors == 0
    for s in samples[::7]:
        want = expected_poses(chassis, s.sequence)
        assert [p.address for p in s.sensors] == [2, 3, 4]
        for k, pose in enumerate(s.sensors):
            if fmt in (Format.POSITION, Format.POS_ANGLES, Format.POS_MATRIX, Format.POS_QUAT):
                assert np.allclose(pose.position_m, want.positions_m[k], atol=POS_TOL_M)
            else:
                assert np.all(np.isnan(pose.position_m))
            if fmt == Format.POSITION:
                assert np.array_equal(pose.quaternion_wxyz, [1, 0, 0, 0])
            else:
                assert quat_angle(pose.quaternion_wxyz, want.quaternions_wxyz[k]) < ANG_TOL_RAD
            assert pose.buttons == int(want.buttons[k])  # hands carry buttons, head none
    seqs = [s.sequence for s in samples]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


async def test_rate_is_configured_and_kept_for_seconds(chassis):
    client = TrackerClient("127.0.0.1", chassis.port, rate_hz=100)
    samples = await asyncio.wait_for(collect(client, seconds=2.0), 6)
    assert chassis.rate_hz == 100
    span = samples[-1].receive_time - samples[0].receive_time
    assert (len(samples) - 1) / span == pytest.approx(100, rel=0.03)
    assert samples[-1].chassis_time - samples[0].chassis_time == pytest.approx(span, abs=0.02)
    assert client.counters.lost == 0


@pytest.mark.parametrize("kind", ["garbage", "disconnect", "stall", "drop", "bad", "missing"])
async def test_every_fault_is_survived(chassis, kind):
    client = TrackerClient("127.0.0.1", chassis.port, rate_hz=80)
    marks = {}

    def on_sample(n, s):
        if n == 20:
            value = {"garbage": 64, "stall": 0.6, "drop": 3, "bad": 3, "missing": 4}.get(kind)
            chassis.inject(kind, value, 0.3 if kind == "missing" else None)
            marks["fault"] = s.receive_time

    samples = await asyncio.wait_for(collect(client, n=140, on_sample=on_sample), 8)
    c = client.counters
    after = [s for s in samples if s.receive_time > marks["fault"]]
    assert len(after) >= 100  # it kept going after the fault
    if kind == "garbage":
        assert c.protocol_errors >= 1 and c.skipped_bytes >= 1 and c.reconnects == 0
        assert c.lost == 0  # the next good packet was not lost
    elif kind in ("disconnect", "stall"):
        assert c.reconnects >= 1 and c.connects >= 2
        times = np.array([s.receive_time for s in samples])
        gap = np.diff(times).max()
        assert gap < (1.5 if kind == "stall" else 0.5)
    elif kind == "drop":
        assert c.lost == 3 and c.reconnects == 0
        assert samples[-1].lost == 3
    elif kind == "bad":
        assert c.bad_records == 1
        assert sum(1 for s in after if s.sensor(3) is None) == 1
    elif kind == "missing":
        gone = [s for s in after if s.sensor(4) is None]
        assert 15 <= len(gone) <= 30  # 0.3 s at 80 Hz
        assert c.missing_records == len(gone)
        assert samples[-1].sensor(4) is not None  # it came back


async def test_client_resumes_within_a_second_of_the_chassis_coming_back():
    chassis = SimulatedChassis("still", rate_hz=80)
    port = await chassis.start()
    client = TrackerClient("127.0.0.1", port, rate_hz=80, connect_timeout=0.5)
    back_at = {}

    async def outage():
        await chassis.close()
        await asyncio.sleep(2.0)
        again = SimulatedChassis("still", rate_hz=80)
        await again.start(port=port)
        back_at["t"] = time.monotonic()
        back_at["chassis"] = again

    task = None
    got = []
    async for s in client.samples():
        got.append(s)
        if len(got) == 10:
            task = asyncio.create_task(outage())
        if "t" in back_at and s.receive_time > back_at["t"]:
            break
    await task
    await back_at["chassis"].close()
    assert got[-1].receive_time - back_at["t"] < 1.2  # backoff capped at 1 s
    assert client.counters.reconnects >= 3  # 0.05, 0.1, 0.2, ... while the chassis was away


@pytest.mark.parametrize("illegal_wake", [False, True])
async def test_silent_shutdown_server_still_reconnects(illegal_wake):
    chassis = SimulatedChassis("still", rate_hz=80, answer_shutdown=False,
                               illegal_wake_when_awake=illegal_wake)
    await chassis.start()
    client = TrackerClient("127.0.0.1", chassis.port)

    def on_sample(n, s):
        if n == 5:
            chassis.inject("disconnect")

    samples = await asyncio.wait_for(collect(client, n=30, on_sample=on_sample), 6)
    assert client.counters.reconnects == 1 and len(samples) == 30
    await chassis.close()


async def test_refused_says_so():
    probe = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    port = probe.sockets[0].getsockname()[1]
    probe.close()
    await probe.wait_closed()
    client = TrackerClient("127.0.0.1", port)
    with pytest.raises(ChassisUnreachable, match="refused"):
        async for _ in client.samples(first_error_fatal=True):
            pass


async def test_silent_peer_times_out():
    async def mute(reader, writer):
        await asyncio.sleep(5)

    server = await asyncio.start_server(mute, "127.0.0.1", 0)
    client = TrackerClient("127.0.0.1", server.sockets[0].getsockname()[1], reply_timeout=0.2)
    with pytest.raises(ChassisTimeout, match="WAKE_UP"):
        async for _ in client.samples(first_error_fatal=True):
            pass
    server.close()


async def test_transmitter_off_means_no_sensors():
    chassis = SimulatedChassis("still", transmitter_on=False)
    await chassis.start()
    client = TrackerClient("127.0.0.1", chassis.port)
    with pytest.raises(NoSensorsFound, match="is the transmitter on"):
        async for _ in client.samples(first_error_fatal=True):
            pass
    await chassis.close()


async def test_record_from_unconfigured_address_reconfigures(chassis):
    client = TrackerClient("127.0.0.1", chassis.port)

    def on_sample(n, s):
        if n == 5:  # the chassis grows a sensor the client never configured
            from dataclasses import replace
            chassis.birds[5] = replace(chassis.birds[4], fbb_address=5)
            chassis.sensors = 4
            chassis.script.sensors = 4

    samples = await asyncio.wait_for(collect(client, n=40, on_sample=on_sample), 6)
    assert client.counters.unknown_addresses == 1 and client.counters.reconnects == 1
    assert [p.address for p in samples[-1].sensors] == [2, 3, 4, 5]


async def test_close_from_another_task_ends_the_stream(chassis):
    client = TrackerClient("127.0.0.1", chassis.port)
    got = []

    async def consume():
        async for s in client.samples():
            got.append(s)

    task = asyncio.create_task(consume())
    while len(got) < 10:
        await asyncio.sleep(0.01)
    await client.close()
    await asyncio.wait_for(task, 2)  # ends by itself, no error, no reconnect
    assert client.counters.reconnects == 0 and not client.counters.connected
