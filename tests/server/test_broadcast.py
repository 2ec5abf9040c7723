"""The display server on real sockets: fan-out, newest-wins slots, bad input, control, --sync."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time

import msgpack
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed

from protocol.display import (
    Control,
    ErrorCode,
    Frame,
    Head,
    Mesh,
    ObjectUpdate,
    Stats,
    Status,
    ViewState,
    decode,
    encode,
)
from server.broadcast import BroadcastConfig, Broadcaster, _is_loopback
from tests.display_probe import DisplayProbe
from tests.process_memory import rss_bytes

RATE = 80.0


def mesh_bytes(n: int, revision: int = 1, object_id: str = "obj") -> bytes:
    cells = np.arange(n - n % 3, dtype=np.uint32).reshape(-1, 3)
    positions = np.zeros((n, 3), np.float32)
    return encode(Mesh(object_id, revision, cells, positions))


def frame_bytes(frame_id: int, n: int, revision: int = 1, object_id: str = "obj") -> bytes:
    positions = np.full((n, 3), float(frame_id), np.float32)
    return encode(Frame(
        frame_id=frame_id, sensor_time=time.time(), sent_time=time.time(),
        head=Head(np.zeros(3), np.array([1.0, 0, 0, 0])),
        view=ViewState("projection", np.eye(4), np.array([0, 0, 0, 4.0])),
        objects=[ObjectUpdate(object_id, revision, positions=positions)],
    ))


async def publish_at_rate(b: Broadcaster, count: int, n: int, first: int = 0) -> None:
    """Publish `count` frames of n vertices at 80 Hz on a fixed schedule."""
    start = time.perf_counter()
    for i in range(count):
        frame_id = first + i
        b.publish_frame(frame_id, frame_bytes(frame_id, n), sensor_time=time.time())
        await asyncio.sleep(max(0.0, start + (i + 1) / RATE - time.perf_counter()))


@pytest.fixture
async def server():
    b = Broadcaster(BroadcastConfig(port=0, ping_interval_s=None))
    await b.start()
    yield b
    await b.stop()


async def test_hello_welcome_and_mesh_before_first_frame(server):
    server.publish_frame(0, frame_bytes(0, 30), meshes={"obj": mesh_bytes(30)})
    async with DisplayProbe(server.url, "front", wall="front", eye="left") as probe:
        w = probe.state.welcome
        assert (w.role, w.protocol, w.client_id, w.sync) == ("display", "hypercave.v1", 1, False)
        assert w.control_allowed  # loopback, no token configured
        assert await probe.wait_for(lambda s: s.frames)
        # The late joiner got the current mesh first, then the newest frame, which fits it.
        assert probe.state.meshes["obj"].revision == 1 and probe.state.mismatched == 0
        assert probe.state.frames[0].frame.frame_id == 0
        assert server.clients("display") == 1


async def test_connection_without_the_subprotocol_is_refused(server):
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    with pytest.raises(InvalidStatus):
        await connect(server.url, compression=None)


async def test_three_clients_get_every_frame_in_order_at_80hz(server):
    server.publish_frame(0, frame_bytes(0, 300), meshes={"obj": mesh_bytes(300)})
    probes = [DisplayProbe(server.url, f"wall{i}") for i in range(3)]
    for p in probes:
        await p.connect()
    t0 = time.perf_counter()
    await publish_at_rate(server, 120, 300, first=1)
    elapsed = time.perf_counter() - t0
    for p in probes:
        assert await p.wait_for(lambda s: s.frames and s.frames[-1].frame.frame_id == 120)
        ids = [f.frame.frame_id for f in p.state.frames]
        assert ids == sorted(set(ids)) and ids[-1] == 120
        assert len([i for i in ids if i >= 1]) == 120, "no frame skipped for a fast client"
        got = p.state.positions["obj"]
        assert got.shape == (300, 3) and np.all(got == 120.0)
        rate = (len(ids) - 1) / (p.state.frames[-1].received - p.state.frames[0].received)
        assert rate == pytest.approx(RATE, rel=0.15)
        await p.close()
    assert elapsed == pytest.approx(1.5, abs=0.3)
    assert server.counters.frames_published == 121


async def test_stalled_client_never_delays_others_and_memory_stays_flat(server):
    n = 25_000  # 300 KB per frame: a leak of one frame per tick would be 24 MB per second
    server.publish_frame(0, frame_bytes(0, n), meshes={"obj": mesh_bytes(n)})
    # keep_frames: the probes live in this process too; their history must not be the leak.
    stalled = DisplayProbe(server.url, "stalled", keep_frames=2)
    live = [DisplayProbe(server.url, f"live{i}", keep_frames=2) for i in range(2)]
    for p in (stalled, *live):
        await p.connect()
    await stalled.wait_for(lambda s: s.frames)
    stalled.pause_reading()
    await publish_at_rate(server, 40, n, first=1)  # fill every buffer first
    rss_before = rss_bytes()
    await publish_at_rate(server, 160, n, first=41)
    rss_after = rss_bytes()
    for p in live:
        assert await p.wait_for(lambda s: s.frame_ids[-1] == 200)
        ids = [i for i in p.state.frame_ids if i > 40]
        assert len(ids) >= 152, f"a live client missed {160 - len(ids)} of 160 frames"
        times = [t for i, t in zip(p.state.frame_ids, p.state.frame_times, strict=True)
                 if i > 40]
        # A live client blocked behind the stalled one would wait forever; allow for a busy box.
        assert np.max(np.diff(times)) < 0.25, "a live client waited on the stalled one"
    state = next(c for c in server.client_states() if c.hello.client == "stalled")
    assert state.frames_replaced >= 150
    assert state.ws.transport.get_write_buffer_size() <= server.config.write_limit + 400_000
    assert rss_after - rss_before < 12_000_000, (rss_after - rss_before) / 1e6
    stalled.ws.transport.resume_reading()
    for p in (stalled, *live):
        await p.close()


@pytest.mark.parametrize(
    ("payload", "code"),
    [
        (b"\xc1\xc1\xc1", ErrorCode.BAD_MSGPACK),
        ("text is not binary", ErrorCode.NOT_BINARY),
        (msgpack.packb({"type": "stats", "frame_id": "x"}), ErrorCode.BAD_FIELD),
        (msgpack.packb({"type": "stats", "frame_id": 1, "latency_ms": float("nan")}),
         ErrorCode.BAD_FIELD),
        (msgpack.packb([1, 2, 3]), ErrorCode.NOT_A_MAP),
        (msgpack.packb({"type": "stats", "pad": b"x" * 100_000}), ErrorCode.TOO_LARGE),
        (msgpack.packb({"type": "hello", "client": "again"}), ErrorCode.UNEXPECTED),
        (frame_bytes(5, 3), ErrorCode.UNEXPECTED),
        (b"\x91" * 3000, ErrorCode.TOO_DEEP),
    ],
)
async def test_garbage_gets_error_and_others_are_unaffected(server, payload, code):
    server.publish_frame(0, frame_bytes(0, 30), meshes={"obj": mesh_bytes(30)})
    async with DisplayProbe(server.url, "bad") as bad, DisplayProbe(server.url, "good") as good:
        await bad.send_raw(payload)
        assert await bad.wait_for(lambda s: s.errors)
        assert bad.state.errors[0].code == code
        await publish_at_rate(server, 16, 30, first=1)
        # Both still connected and served; the bad one can carry on talking.
        for p in (good, bad):
            assert await p.wait_for(lambda s: s.frames[-1].frame.frame_id == 16)
        await bad.send(Stats(frame_id=16, latency_ms=1.0))
        await bad.send_raw(msgpack.packb({"type": "teleport"}))  # unknown: ignored, no error
        await asyncio.sleep(0.05)
        assert len(bad.state.errors) == 1 and not good.state.errors
        assert server.counters.errors[code] == 1
        assert server.decode_stats.unknown_types == 1
        assert server.latency_ms() == (1.0, 1.0)


async def test_message_before_hello_is_refused():
    async with Broadcaster(BroadcastConfig(port=0)) as b:
        from websockets.asyncio.client import connect

        async with connect(b.url, subprotocols=["hypercave.v1"], compression=None) as ws:
            await ws.send(encode(Stats(frame_id=1)))
            reply = decode(await asyncio.wait_for(ws.recv(), 5))
            assert reply.code == ErrorCode.UNEXPECTED and "hello" in reply.message


async def test_control_needs_the_token_when_one_is_set():
    async with Broadcaster(BroadcastConfig(port=0, control_token="s3cret")) as b:
        async with DisplayProbe(b.url, "panel", role="control") as none_given:
            assert not none_given.state.welcome.control_allowed
            await none_given.send(Control(mode="slice"))
            await none_given.send(Control(mode="slice", token="s3cre"))
            assert await none_given.wait_for(lambda s: len(s.errors) == 2)
            assert {e.code for e in none_given.state.errors} == {ErrorCode.UNAUTHORIZED}
            await none_given.send(Control(mode="slice", token="s3cret"))  # per message
        async with DisplayProbe(b.url, "panel", role="control", token="s3cret") as good:
            assert good.state.welcome.control_allowed
            await good.send(Control(object="tesseract", scale=2.0))
            await asyncio.sleep(0.05)
            assert not good.state.errors
        controls = b.take_controls()
        assert [(c.mode, c.object) for _, c in controls] == [("slice", None), (None, "tesseract")]
        assert (b.counters.controls_refused, b.counters.controls_accepted) == (2, 2)
        assert b.take_controls() == []


def _non_loopback_address() -> str | None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))  # no packet is sent: this only picks a route
            address = s.getsockname()[0]
        except OSError:
            return None
    return None if _is_loopback(address) else address


async def test_without_token_control_only_from_loopback():
    assert _is_loopback("127.0.0.1") and _is_loopback("::1") and not _is_loopback("192.0.2.2")
    address = _non_loopback_address()
    if address is None:
        pytest.skip("this machine has no non-loopback address")
    async with Broadcaster(BroadcastConfig(host=address, port=0)) as b:
        async with DisplayProbe(b.url, "remote", role="control") as remote:
            assert not remote.state.welcome.control_allowed
            await remote.send(Control(mode="slice"))
            assert await remote.wait_for(lambda s: s.errors)
            assert remote.state.errors[0].code == ErrorCode.UNAUTHORIZED
        assert b.take_controls() == []


async def test_monitor_gets_status_and_no_frames(server):
    async with DisplayProbe(server.url, "mon", role="monitor") as mon:
        server.publish_frame(0, frame_bytes(0, 3), meshes={"obj": mesh_bytes(3)})
        server.publish_status(encode(Status(time=time.time(), clients=1, frames_per_s=80.0)))
        assert await mon.wait_for(lambda s: s.statuses)
        assert mon.state.statuses[0].frames_per_s == 80.0
        await asyncio.sleep(0.05)
        assert not mon.state.frames and not mon.state.meshes


class SyncDisplay(DisplayProbe):
    """A synchronised screen: renders (sleeps `delay`), reports ready, presents at swap."""

    def __init__(self, url: str, name: str) -> None:
        super().__init__(url, name)
        self.delay = 0.0
        self.log: list[tuple[str, int, float]] = []

    async def _apply(self, message, received, decoded):
        if isinstance(message, Frame):
            self.log.append(("frame", message.frame_id, received))
            self._pending = asyncio.create_task(self._ready(message.frame_id))
        elif message.TYPE == "swap":
            self.log.append(("swap", message.frame_id, received))
            await self.ws.send(encode(Stats(frame_id=message.frame_id, presented=True)))
        await super()._apply(message, received, decoded)

    async def _ready(self, frame_id: int) -> None:
        await asyncio.sleep(self.delay)
        with contextlib.suppress(ConnectionClosed):
            await self.ws.send(encode(Stats(frame_id=frame_id, presented=False)))


async def test_sync_barrier_releases_together_and_drops_a_late_screen():
    config = BroadcastConfig(port=0, sync=True, sync_timeout_s=0.3, ping_interval_s=None)
    async with Broadcaster(config) as b:
        screens = [SyncDisplay(b.url, f"s{i}") for i in range(3)]
        for s in screens:
            await s.connect()
        await publish_at_rate(b, 40, 30)
        for s in screens:  # every screen presents a frame only after its swap
            assert await s.wait_for(lambda st: len(st.swaps) >= 30)
        first = [[e for e in s.log if e[0] == "frame"] for s in screens]
        ids = [[e[1] for e in f] for f in first]
        assert ids[0] == ids[1] == ids[2]  # released together: the same frames to everyone
        for s in screens:
            order = [(k, i) for k, i, _ in s.log]
            for kind, frame_id in order:
                if kind == "swap":
                    assert order.index(("frame", frame_id)) < order.index(("swap", frame_id))
        assert b.counters.barrier_timeouts == 0

        slow = screens[2]
        slow.delay = 0.8  # misses the 0.3 s timeout: leaves the barrier
        n_before = len(screens[0].state.swaps)
        sent_before, rejoins_before = b.counters.swaps_sent, b.counters.barrier_rejoins
        await publish_at_rate(b, 80, 30, first=40)
        await screens[0].wait_for(
            lambda st: len(st.swaps) - n_before >= b.counters.swaps_sent - sent_before)
        # It leaves once and stays out while it is late: the others are held only that once,
        # and every swap released meanwhile reached them.
        assert b.counters.barrier_timeouts == 1
        assert b.counters.barrier_rejoins == rejoins_before
        assert len(screens[0].state.swaps) - n_before == b.counters.swaps_sent - sent_before
        # 80 frames in 1 s at 80 Hz; the one 0.3 s hold costs up to 24 of them (newest wins),
        # and 16 more (0.2 s) are allowed for the scheduling of a shared CI machine.
        assert len(screens[0].state.swaps) - n_before >= 40, "the others kept their rate"
        slow.delay = 0.0
        await asyncio.sleep(0.8)  # its late reports drain
        await publish_at_rate(b, 40, 30, first=120)
        assert b.counters.barrier_rejoins >= 1
        assert all(m.in_barrier for m in b.barrier.members.values())
        for s in screens:
            await s.close()


class PresentOnSwap(DisplayProbe):
    """A one-phase synchronised screen (as client/ does it): holds a frame until its swap,
    then takes `delay` to present and reports it presented."""

    def __init__(self, url: str, name: str, delay: float) -> None:
        super().__init__(url, name)
        self.delay = delay
        self.presented: list[tuple[int, float]] = []
        self.arrived: dict[int, float] = {}

    async def _apply(self, message, received, decoded):
        if isinstance(message, Frame):
            self.arrived[message.frame_id] = received
        elif message.TYPE == "swap" and message.frame_id in self.arrived:
            asyncio.get_running_loop().call_later(self.delay, self._present, message.frame_id)
        await super()._apply(message, received, decoded)

    def _present(self, frame_id: int) -> None:
        self.presented.append((frame_id, time.time()))
        asyncio.ensure_future(self.ws.send(encode(Stats(frame_id=frame_id, presented=True))))


async def test_sync_holds_the_next_frame_until_every_screen_presented():
    config = BroadcastConfig(port=0, sync=True, sync_timeout_s=0.3, ping_interval_s=None)
    async with Broadcaster(config) as b:
        fast = PresentOnSwap(b.url, "fast", 0.0)
        slow = PresentOnSwap(b.url, "slow", 0.03)  # 30 ms to present: under the timeout
        for s in (fast, slow):
            await s.connect()
        await publish_at_rate(b, 80, 30)  # 1 s at 80 Hz
        await asyncio.sleep(0.1)
        assert b.counters.barrier_timeouts == 0
        # The barrier paces everyone to the slow screen: ~1 / 30 ms, not 80 Hz.
        assert 15 <= len(fast.presented) <= 40
        assert fast.state.frame_ids == slow.state.frame_ids
        slow_presented = dict(slow.presented)
        ids = fast.state.frame_ids
        for prev, nxt in zip(ids, ids[1:], strict=False):
            # frame `nxt` reached the fast screen only after the slow one presented `prev`
            assert fast.arrived[nxt] >= slow_presented[prev] - 0.002
        for s in (fast, slow):
            await s.close()
