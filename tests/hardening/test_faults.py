"""Faults survived, end to end on real sockets: what the screens see while the tracker or the
connections misbehave, and that everything recovers by itself."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import time

from websockets.asyncio.client import connect

from client.connection import Connection
from protocol.display import SUBPROTOCOL, Hello, encode
from server.app import ServerApp
from server.config import ServerConfig
from simulators.chassis import SimulatedChassis
from tests.display_probe import DisplayProbe
from tests.process_memory import rss_bytes
from tests.tracked_server import tracked_server


def tracking_timeline(probe: DisplayProbe, since: float) -> list[tuple[float, str]]:
    """(arrival, tracking) of the frames received after `since` (wall clock)."""
    return [(f.received, f.frame.tracking) for f in probe.state.frames if f.received >= since]


def max_gap(times: list[float]) -> float:
    """Longest silence between frames."""
    return max((b - a for a, b in zip(times, times[1:], strict=False)), default=0.0)


async def _wait_ok_after_lost(probe: DisplayProbe, since: float, timeout: float,
                              need_lost: bool) -> tuple[bool, float]:
    """Wait until frames say 'ok' again (after 'lost' when `need_lost`); (saw lost, seconds)."""
    def done(_s) -> bool:
        line = tracking_timeline(probe, since)
        lost_at = next((i for i, (_, t) in enumerate(line) if t == "lost"), None)
        if need_lost and lost_at is None:
            return False
        tail = line[(lost_at or 0):]
        return sum(1 for _, t in tail[-20:] if t == "ok") >= 20

    assert await probe.wait_for(done, timeout), tracking_timeline(probe, since)[-5:]
    line = tracking_timeline(probe, since)
    saw_lost = any(t == "lost" for _, t in line)
    last_lost = max((w for w, t in line if t == "lost"), default=since)
    return saw_lost, last_lost - since


async def test_tracker_faults_screens_see_lost_then_ok(rec):
    async with tracked_server() as (chassis, app):
        async with DisplayProbe(app.url, "wall", keep_frames=5000) as probe:
            assert await probe.wait_for(lambda s: len(s.frame_ids) > 40, 10)
            results = {}
            for kind, value, lost in (("disconnect", None, False), ("stall", 1.0, True),
                                      ("garbage", 300, False), ("drop", 20, False)):
                since = time.time()
                chassis.inject(kind, value)
                saw_lost, lost_s = await _wait_ok_after_lost(probe, since, 10, need_lost=lost)
                times = [w for w, _ in tracking_timeline(probe, since)]
                results[kind] = (saw_lost, lost_s, max_gap(times))
                assert max_gap(times) < 0.6, (kind, max_gap(times))  # frames never stop
            assert app.counters.frame_errors == 0
    for kind, (saw_lost, lost_s, gap) in results.items():
        what = (f"frames carried tracking 'lost' for {lost_s:.2f} s, then 'ok'" if saw_lost
                else "tracking stayed 'ok' (reconnect/resync under lost_after_s)")
        rec("fault", f"tracker: {kind} mid-stream", 1,
            f"{what}; longest frame gap {gap * 1000:.0f} ms; recovered by itself")


class SilentChassis:
    """Accepts TCP connections and never answers."""

    async def start(self, port: int = 0) -> int:
        self.conns = 0
        self.writers = []

        async def accept(_r, w):
            self.conns += 1
            self.writers.append(w)

        self.server = await asyncio.start_server(accept, "127.0.0.1", port)
        return self.server.sockets[0].getsockname()[1]

    async def close(self) -> None:
        for w in self.writers:
            w.close()
        self.server.close()
        await self.server.wait_closed()


async def test_chassis_that_answers_nothing_then_a_real_one(rec):
    silent = SilentChassis()
    port = await silent.start()
    app = ServerApp(ServerConfig(tracker=f"tcp://127.0.0.1:{port}", listen="127.0.0.1:0"))
    await app.start()
    try:
        async with DisplayProbe(app.url, "wall", keep_frames=5000) as probe:
            assert await probe.wait_for(lambda s: len(s.frame_ids) >= 15, 10)
            assert {f.frame.tracking for f in probe.state.frames} == {"lost"}
            assert probe.state.meshes  # the object is shown while waiting
            await asyncio.sleep(1.5)
            tries = silent.conns
            assert tries >= 1
            await silent.close()
            chassis = SimulatedChassis("walk", rate_hz=80)
            await chassis.start("127.0.0.1", port)
            try:
                since = time.time()
                _, lost_s = await _wait_ok_after_lost(probe, since, 15, need_lost=False)
                came_back = next(w for w, t in tracking_timeline(probe, since) if t == "ok")
            finally:
                await chassis.close()
    finally:
        await app.stop()
    rec("fault", "tracker: a chassis that answers nothing", tries,
        f"frames at 10 Hz with tracking 'lost' and the object shown; the client timed out "
        f"and retried ({tries} connections in 1.5 s); a real chassis on that port gave 'ok' "
        f"{came_back - since:.2f} s after it started")


async def test_chassis_restart_lost_then_ok(rec):
    chassis = SimulatedChassis("walk", rate_hz=80)
    async with tracked_server(chassis) as (_, app):
        port = chassis.port
        async with DisplayProbe(app.url, "wall", keep_frames=5000) as probe:
            downs = []
            for _ in range(2):
                assert await probe.wait_for(
                    lambda s: s.frames and s.frames[-1].frame.tracking == "ok", 10)
                since = time.time()
                await chassis.close()
                await asyncio.sleep(1.0)
                chassis = SimulatedChassis("walk", rate_hz=80)
                await chassis.start("127.0.0.1", port)
                t_up = time.time()
                saw_lost, _ = await _wait_ok_after_lost(probe, since, 10, need_lost=True)
                ok_at = next(w for w, t in tracking_timeline(probe, t_up) if t == "ok")
                downs.append(ok_at - t_up)
                assert saw_lost
                times = [w for w, _ in tracking_timeline(probe, since)]
                assert max_gap(times) < 0.6
        await chassis.close()
    assert max(downs) < 3.0
    rec("fault", "tracker: chassis restarted (down 1 s)", len(downs),
        f"frames kept coming with tracking 'lost' while it was down; 'ok' again "
        f"{max(downs):.2f} s at most after it came back; no server restart")


async def test_screens_that_vanish_never_read_or_churn_1000_times(rec):
    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0")
    app = ServerApp(cfg)
    # Keepalive short enough for a test: a peer that answers no ping is dropped.
    app.broadcaster.config.ping_interval_s = 0.3
    app.broadcaster.config.ping_timeout_s = 0.6
    await app.start()
    b = app.broadcaster
    try:
        async with DisplayProbe(app.url, "watcher", keep_frames=20000) as good:
            assert await good.wait_for(lambda s: len(s.frame_ids) > 20, 10)
            # 1. vanished without a close frame (connection reset)
            for k in range(20):
                p = DisplayProbe(app.url, f"gone{k}")
                await p.connect()
                p.ws.transport.abort()
                with contextlib.suppress(Exception):
                    await p.close()
            await asyncio.sleep(0.3)
            assert b.clients() == 1
            # 2. alive but never reads and never answers pings: dropped by the keepalive
            silent = DisplayProbe(app.url, "silent")
            await silent.connect()
            silent.pause_reading()
            t_silent = time.monotonic()
            deadline = t_silent + 10
            while b.clients() > 1 and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            dropped_after = time.monotonic() - t_silent
            assert b.clients() == 1, "the silent client was never dropped"
            silent.ws.transport.abort()
            with contextlib.suppress(Exception):
                await silent.close()
            # 3. connect and leave 1000 times (half politely, half by reset)
            gc.collect()
            rss0 = rss_bytes()
            t0 = time.perf_counter()
            n = 1000
            frames0 = len(good.state.frame_ids)
            published0 = b.counters.frames_published
            for k in range(n):
                ws = await connect(app.url, subprotocols=[SUBPROTOCOL], compression=None)
                await ws.send(encode(Hello(client=f"churn{k}")))
                await ws.recv()
                if k % 2:
                    await ws.close()
                else:
                    ws.transport.abort()
                    await ws.wait_closed()
            churn_s = time.perf_counter() - t0
            await asyncio.sleep(0.5)
            gc.collect()
            rss1 = rss_bytes()
            got = len(good.state.frame_ids) - frames0
            published = b.counters.frames_published - published0
            assert b.clients() == 1 and len(b._clients) == 1
            assert b._per_address == {"127.0.0.1": 1}
            assert got >= 0.9 * published
            assert rss1 - rss0 < 20_000_000, (rss1 - rss0) / 1e6
            assert not good.state.errors
    finally:
        await app.stop()
    rec("fault", "screens that vanish without closing (connection reset)", 20,
        "dropped at once; the other screen unaffected")
    rec("fault", "a screen that never reads nor answers pings", 1,
        f"its slot absorbed the frames (newest wins); dropped by the keepalive after "
        f"{dropped_after:.1f} s (ping 0.3 s + timeout 0.6 s here; 20 + 20 s by default)")
    rec("fault", "screens connect and leave (half by reset)", n,
        f"{churn_s:.1f} s for all; no state left behind; process memory {(rss1 - rss0) / 1e6:+.1f}"
        f" MB; the watching screen got {got}/{published} frames meanwhile")


async def test_server_restarted_under_connected_screens(rec):
    first = ServerApp(ServerConfig(tracker="sim", listen="127.0.0.1:0"))
    await first.start()
    port = first.port
    links = [Connection(first.url, Hello(client=f"wall{i}"), retry_max_s=0.5).start()
             for i in range(3)]

    async def until(pred, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            await asyncio.sleep(0.05)
        return False

    try:
        assert await until(lambda: all(c.connected for c in links), 10)
        for c in links:
            c.take()
        assert await until(lambda: all(c.take().frame is not None for c in links), 5)
        await first.stop()
        t_down = time.monotonic()
        assert await until(lambda: not any(c.connected for c in links), 5)
        seen_down = time.monotonic() - t_down
        await asyncio.sleep(1.0)
        second = ServerApp(ServerConfig(tracker="sim", listen=f"127.0.0.1:{port}"))
        await second.start()
        t_up = time.monotonic()
        try:
            assert await until(lambda: all(c.connected for c in links), 10)
            for c in links:
                c.take()
            assert await until(lambda: all(c.take().frame is not None for c in links), 5)
            back = time.monotonic() - t_up
            assert all(c.connects == 2 for c in links)
            assert second.broadcaster.clients("display") == 3
        finally:
            await second.stop()
    finally:
        for c in links:
            c.stop()
    rec("fault", "server restarted under 3 connected screens (down 1 s)", 1,
        f"screens noticed in {seen_down:.2f} s and showed 'waiting for server' (not connected); "
        f"all reconnected and drew frames {back:.2f} s after the server was back")
