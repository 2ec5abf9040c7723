"""The whole server on real sockets: simulated chassis over TCP -> server -> websocket screens."""

from __future__ import annotations

import asyncio
import time

import msgpack
import numpy as np
import pytest

from protocol.display import Control, ErrorCode
from server.app import ServerApp
from server.config import ServerConfig
from server.fourd.normals import lit_part
from server.fourd.projection import project
from server.fourd.shapes import registry
from server.fourd.slicing import slice_mesh
from server.fourd.view import View4
from simulators.chassis import SimulatedChassis
from tests.display_probe import DisplayProbe
from tests.process_memory import rss_bytes
from tests.tracked_server import tracked_server

RATE = 80.0  # the rate of tracked_server's default chassis


def direct_geometry(frame, part: str) -> np.ndarray:
    """The geometry core called directly for the view a frame says it was computed for."""
    v = frame.view
    view = View4(frame=v.frame4, mode=v.mode, eye_distance=float(np.linalg.norm(v.eye_4d)),
                 slice_depth=v.slice_depth)
    shape = registry.build("tesseract")
    # the solid is sliced as 4D light sees it: each cube with its own (flat-lit) vertices
    mesh = lit_part(shape, part)[0] if part == "solid" else shape.meshes[part]
    if v.mode == "slice":
        return slice_mesh(mesh, view).vertices
    return project(mesh, view).mesh.vertices


async def test_three_screens_get_every_frame_and_the_cores_geometry():
    async with tracked_server() as (_, app):
        probes = [DisplayProbe(app.url, f"wall{i}", report=True) for i in range(3)]
        for p in probes:
            await p.connect()
        await asyncio.sleep(0.3)
        starts = [len(p.state.frame_ids) for p in probes]
        t0 = time.monotonic()
        await asyncio.sleep(2.5)
        elapsed = time.monotonic() - t0
        for p, start in zip(probes, starts, strict=True):
            ids = p.state.frame_ids
            assert all(b > a for a, b in zip(ids, ids[1:], strict=False)), "ids increase"
            rate = (len(ids) - start) / elapsed
            assert rate == pytest.approx(RATE, rel=0.1), rate
            assert p.state.mismatched == 0
            last = p.state.frames[-1].frame
            assert last.tracking == "ok" and last.tracker_sequence is not None
            for part in ("faces", "edges") if last.view.mode == "projection" else ("solid",):
                got = p.geometry(part)
                expected = direct_geometry(last, part)
                assert got.shape == expected.shape
                np.testing.assert_allclose(got, expected.astype(np.float32), atol=1e-6)
        # One frame per tracker sample; a sample is superseded only when the frame task is
        # busy, which on a shared 2-core box with the chassis and three screens in this same
        # process still happens now and then (the benchmark measures it on its own).
        assert app.counters.superseded <= 0.08 * app.counters.samples
        assert app.broadcaster.latency_ms() is not None
        for p in probes:
            await p.close()


async def test_a_stalled_screen_does_not_slow_the_others_and_memory_stays_flat():
    # A 3-sphere of 35k tetrahedra projected: ~100 KB a frame, far more than socket buffers
    # hold for 2 s (the walk's mode button is off: its slices are small enough to fit them)
    async with tracked_server(object_name="3-sphere", resolution=9,
                              mapping={"mode_button_mask": 0}) as (_, app):
        stalled = DisplayProbe(app.url, "stalled", keep_frames=2)
        live = [DisplayProbe(app.url, f"live{i}", keep_frames=2) for i in range(2)]
        for p in (stalled, *live):
            await p.connect()
        await stalled.wait_for(lambda s: s.frame_ids)
        stalled.pause_reading()
        await asyncio.sleep(1.2)  # past the first frames' one-time allocations
        before = rss_bytes()
        counts = [len(p.state.frame_ids) for p in live]
        await asyncio.sleep(2.0)
        grown = rss_bytes() - before
        for p, start in zip(live, counts, strict=True):
            assert len(p.state.frame_ids) - start >= 0.9 * 2.0 * RATE
        state = next(c for c in app.broadcaster.client_states() if c.hello.client == "stalled")
        assert state.frames_replaced > 30  # its slot absorbed the frames it could not take
        assert grown < 8_000_000, grown  # a queue per client would have grown by ~16 MB
        stalled.ws.transport.resume_reading()
        for p in (stalled, *live):
            await p.close()


async def test_garbage_gets_an_error_and_the_others_are_unaffected():
    async with tracked_server() as (_, app):
        good = DisplayProbe(app.url, "good")
        bad = DisplayProbe(app.url, "bad")
        for p in (good, bad):
            await p.connect()
        await asyncio.sleep(0.2)
        start = len(good.state.frame_ids)
        t0 = time.monotonic()
        for payload in (b"\x00\xff garbage", msgpack.packb({"type": "stats", "frame_id": -4}),
                        "text"):
            await bad.send_raw(payload)
        assert await bad.wait_for(lambda s: len(s.errors) == 3)
        assert [e.code for e in bad.state.errors] == [
            ErrorCode.BAD_MSGPACK, ErrorCode.BAD_FIELD, ErrorCode.NOT_BINARY]
        await asyncio.sleep(1.0)
        elapsed = time.monotonic() - t0
        assert len(good.state.frame_ids) - start >= 0.85 * elapsed * RATE
        assert not good.state.errors
        # The bad client is still connected and still served.
        n = len(bad.state.frame_ids)
        assert await bad.wait_for(lambda s: len(s.frame_ids) > n + 10)
        assert app.broadcaster.counters.malformed == 3
        for p in (good, bad):
            await p.close()


async def test_control_is_refused_without_the_token_and_applied_with_it():
    async with tracked_server(control_token="letmein-0123456789") as (_, app):
        screen = DisplayProbe(app.url, "screen")
        panel = DisplayProbe(app.url, "panel", role="control")
        for p in (screen, panel):
            await p.connect()
        await panel.send(Control(draw_mode="wireframe"))
        assert await panel.wait_for(lambda s: s.errors)
        assert panel.state.errors[0].code == ErrorCode.UNAUTHORIZED
        await asyncio.sleep(0.2)
        assert app.mapper.draw_mode == "polygon"
        assert any(o.draw_mode != "wireframe" for o in screen.state.frames[-1].frame.objects)
        await panel.send(Control(draw_mode="wireframe", token="letmein-0123456789"))
        assert await screen.wait_for(lambda s: s.frames and all(
            o.draw_mode == "wireframe" for o in s.frames[-1].frame.objects))
        assert app.broadcaster.counters.controls_refused == 1
        for p in (screen, panel):
            await p.close()


async def test_tracker_killed_and_restarted_lost_then_ok_without_a_server_restart():
    async with tracked_server() as (chassis, app):
        port = chassis.port
        screen = DisplayProbe(app.url, "screen")
        monitor = DisplayProbe(app.url, "monitor", role="monitor")
        for p in (screen, monitor):
            await p.connect()
        assert await screen.wait_for(lambda s: s.frames and s.frames[-1].frame.tracking == "ok")
        await chassis.close()  # the chassis goes away
        assert await screen.wait_for(
            lambda s: s.frames[-1].frame.tracking == "lost", timeout=3.0)
        lost_frame = screen.state.frames[-1].frame
        held = lost_frame.view.frame4.copy()
        n = len(screen.state.frame_ids)
        await asyncio.sleep(0.5)
        assert len(screen.state.frame_ids) > n  # frames keep coming, saying lost
        np.testing.assert_array_equal(screen.state.frames[-1].frame.view.frame4, held)
        assert await monitor.wait_for(lambda s: s.statuses and s.statuses[-1].tracking == "lost")
        revived = SimulatedChassis("walk", rate_hz=RATE)
        await revived.start("127.0.0.1", port)
        try:
            assert await screen.wait_for(
                lambda s: s.frames[-1].frame.tracking == "ok", timeout=5.0)
            ids = screen.state.frame_ids
            assert all(b > a for a, b in zip(ids, ids[1:], strict=False))
            assert app.source.counters.reconnects >= 1
            assert screen.ws.state.name == "OPEN"  # the same connection throughout
        finally:
            for p in (screen, monitor):
                await p.close()
            await revived.close()


async def test_no_chassis_at_start_screens_see_the_object_and_lost():
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        dead = s.getsockname()[1]
    app = ServerApp(ServerConfig(tracker=f"tcp://127.0.0.1:{dead}", listen="127.0.0.1:0"))
    await app.start()
    try:
        async with DisplayProbe(app.url, "screen") as screen:
            assert await screen.wait_for(lambda s: len(s.frames) >= 3, timeout=3.0)
            assert {f.frame.tracking for f in screen.state.frames} == {"lost"}
            assert set(screen.state.meshes) == {"faces", "edges"}
            assert screen.state.mismatched == 0
    finally:
        await app.stop()


def test_server_thread_starts_serves_and_stops():
    from server.app import ServerThread

    async def one_frame(url: str) -> int:
        async with DisplayProbe(url, "screen") as screen:
            assert await screen.wait_for(lambda s: len(s.frames) >= 5)
            return screen.state.frames[-1].frame.frame_id

    server = ServerThread(ServerConfig(listen="127.0.0.1:0")).start()
    try:
        assert asyncio.run(one_frame(server.url)) >= 4
    finally:
        server.stop()
    assert not server._thread.is_alive()
    with pytest.raises(Exception, match="cannot listen"):
        # the same port again while something holds it
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            s.listen()
            ServerThread(ServerConfig(listen=f"127.0.0.1:{s.getsockname()[1]}")).start()
