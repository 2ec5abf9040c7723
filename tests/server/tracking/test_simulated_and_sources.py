"""The in-process simulated source, open_source, and the packet -> Sample conversion."""

import asyncio

import numpy as np
import pytest

from protocol.motionstar import Format, Msg, Packet, Record, TrackerToRoom, decode_header
from protocol.motionstar import encode_packet as pack
from protocol.motionstar.poses import pose_record
from server.tracking import Sample, SimulatedSource, TrackerClient, open_source
from server.tracking.sources import parse_host_port
from simulators.motion import make_script


def test_sample_at_is_the_script_pose_at_chassis_addresses():
    src = SimulatedSource("walk", seed=3)
    script = make_script("walk")
    s = src.sample_at(2.5, sequence=70000)
    assert isinstance(s, Sample) and s.sequence == 70000 & 0xFFFF and s.lost == 0
    want = script.poses(2.5)
    assert [p.address for p in s.sensors] == [2, 3, 4]
    for k, p in enumerate(s.sensors):
        assert np.array_equal(p.position_m, want.positions_m[k])
        assert np.array_equal(p.quaternion_wxyz, want.quaternions_wxyz[k])
    a = SimulatedSource("walk", seed=1, noise_m=0.01)
    b = SimulatedSource("walk", seed=1, noise_m=0.01)
    assert np.array_equal(a.sample_at(1.0).sensor(2).position_m,
                          b.sample_at(1.0).sensor(2).position_m)


async def test_samples_come_at_the_rate():
    src = SimulatedSource("orbit", rate_hz=80)
    got = []
    async for s in src.samples():
        got.append(s)
        if len(got) == 41:
            break
    span = got[-1].receive_time - got[0].receive_time
    assert span == pytest.approx(0.5, abs=0.03)
    assert [s.sequence for s in got] == list(range(41))
    assert src.counters.samples == 41


async def test_close_ends_the_stream():
    src = SimulatedSource("still", rate_hz=100)
    got = []

    async def consume():
        async for s in src.samples():
            got.append(s)

    task = asyncio.create_task(consume())
    await asyncio.sleep(0.1)
    await src.close()
    await asyncio.wait_for(task, 1)
    assert 5 <= len(got) <= 15


def test_open_source_and_host_port():
    assert isinstance(open_source("sim"), SimulatedSource)
    assert open_source("sim:orbit").script.name == "orbit"
    c = open_source("tcp://10.0.0.5:6001")
    assert isinstance(c, TrackerClient) and (c.host, c.port) == ("10.0.0.5", 6001)
    assert parse_host_port("chassis") == ("chassis", 6000)
    with pytest.raises(ValueError):
        open_source("udp://x")
    with pytest.raises(ValueError):
        parse_host_port(":12")


def configured_client():
    c = TrackerClient("127.0.0.1", 1)
    from protocol.motionstar import BirdStatus
    c.birds = {a: BirdStatus(fbb_address=a).configured(Format.POS_QUAT) for a in (2, 3)}
    c._full_scale = {2: 144.0, 3: 144.0}
    c._expected_seq = 10
    return c


def packet(records, seq=10):
    raw = pack(Msg.DATA_PACKET_MULTI, seq, b"".join(r.encode() for r in records),
               time=1_700_000_000, milliseconds=250)
    return Packet(decode_header(raw), raw[16:])


def test_sample_from_packet_units_feedthrough_bad_and_gaps():
    c = configured_client()
    t = TrackerToRoom()
    q = np.array([np.cos(0.3), 0, np.sin(0.3), 0])
    rec2 = pose_record(2, Format.POS_QUAT, np.array([0.5, 1.6, -1.2]), q, t, buttons=None)
    ft = Record(2, Format.FEEDTHROUGH, (0x0500,))
    bad = Record(3, Format.BAD_DATA, (0,) * 7)
    s = c.sample_from_packet(packet([rec2, ft, bad]), 42.0)
    assert s.receive_time == 42.0 and s.chassis_time == pytest.approx(1_700_000_000.25)
    assert s.sensor(3) is None and c.counters.bad_records == 1
    p = s.sensor(2)
    assert np.allclose(p.position_m, [0.5, 1.6, -1.2], atol=2e-4)
    assert abs(abs(float(p.quaternion_wxyz @ q)) - 1) < 1e-6
    assert p.buttons == 5
    s = c.sample_from_packet(packet([rec2], seq=14), 43.0)
    assert c.counters.lost == 3 and s.lost == 3
    # Address 3 was bad (not missing) in the first packet and absent from the second.
    assert c.counters.missing_records == 1


def test_sequence_wraps_without_loss_and_gaps_across_the_wrap_count():
    c = configured_client()
    t = TrackerToRoom()
    rec = pose_record(2, Format.POS_QUAT, np.array([0.0, 1.6, 0.0]), np.array([1.0, 0, 0, 0]), t)
    c._expected_seq = 65534
    for seq in (65534, 65535, 0, 1):
        c.sample_from_packet(packet([rec], seq=seq), 0.0)
    assert c.counters.lost == 0
    c.sample_from_packet(packet([rec], seq=4), 0.0)  # 2 and 3 missing
    assert c.counters.lost == 2
    c.sample_from_packet(packet([rec], seq=3), 0.0)  # a late or repeated one: not a loss
    assert c.counters.lost == 2 and c.counters.repeated == 1
