"""The client against a real websocket server on 127.0.0.1: frames, stats, status text, garbage,
and reconnecting by itself after the server restarts."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from client.app import Viewer, ViewerSettings
from client.headless import Offscreen
from client.renderer import RenderOptions
from tests.client.conftest import FRONT
from tests.client.displayserver import TinyDisplayServer

SIZE = (120, 120)


async def pump(viewer: Viewer, off: Offscreen, until, timeout: float = 5.0) -> np.ndarray:
    """Run the viewer's loop (update, draw, present) until `until(viewer)` or the timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if viewer.update():
            viewer.draw(off.fbo, off.size)
            viewer.ctx.finish()
            viewer.frame_presented()
        if until(viewer):
            return off.read().astype(int)
        await asyncio.sleep(0.005)
    raise AssertionError("condition not reached in time")


def settings_for(url: str) -> ViewerSettings:
    return ViewerSettings(server=url, wall=FRONT, size=SIZE, samples=0, name="test-front",
                          render=RenderOptions(background=(0, 0, 0), legend=False))


def centre_lit(img: np.ndarray) -> bool:
    return bool((img[50:70, 50:70].min(axis=2) > 200).all())


def white_text_near_centre(img: np.ndarray) -> int:
    """White text pixels (the status panel) in a band around the middle, square excluded."""
    band = np.concatenate([img[50:70, :18], img[50:70, 102:]], axis=1)
    return int((band.min(axis=2) > 200).sum())


@pytest.fixture
def viewer(gl):
    created = []

    def make(url: str) -> tuple[Viewer, Offscreen]:
        v = Viewer(gl, settings_for(url)).start()
        off = Offscreen(gl, SIZE, samples=0)
        created.append((v, off))
        return v, off

    yield make
    for v, off in created:
        v.close()
        off.release()


async def test_frames_arrive_are_drawn_and_reported(viewer):
    server = TinyDisplayServer(rate_hz=100)
    await server.start()
    try:
        v, off = viewer(server.url)
        img = await pump(v, off, lambda v: v.presented >= 5)
        # The 1 m square at the wall centre covers the middle third of the picture.
        assert centre_lit(img)
        assert (img[:30].max(axis=2) == 0).all() and (img[90:].max(axis=2) == 0).all()
        assert white_text_near_centre(img) == 0
        hello = server.hellos[0]
        assert (hello.role, hello.wall, hello.client, hello.eye) == (
            "display", "front", "test-front", "mono")
        for _ in range(100):
            if server.stats:
                break
            await asyncio.sleep(0.01)
        assert server.stats and server.stats[-1].presented
        assert server.stats[-1].frame_id >= 1 and server.stats[-1].render_ms >= 0
        ids = [s.frame_id for s in server.stats]
        assert ids == sorted(ids)
        assert v.arrival_to_pixels_ms and min(v.arrival_to_pixels_ms) > 0
    finally:
        await server.stop()


async def test_a_display_slower_than_the_server_s_period_lowers_its_quality(viewer):
    """The welcome's display_hz is the period to hold: frames past it step the render quality
    down (client.quality), the stats say the display is adapting and, once probed, which part
    of a frame its pixels do not cost; the picture stays."""
    server = TinyDisplayServer(rate_hz=100, display_hz=5000.0)  # 0.2 ms: no frame is that fast
    await server.start()
    try:
        v, off = viewer(server.url)
        assert v.quality.period_ms is None  # no welcome yet: nothing to hold
        await pump(v, off, lambda v: v.quality.index > 0)
        assert v.quality.period_ms == pytest.approx(0.2)
        stepped = v.presented
        img = await pump(v, off, lambda v: v.presented > stepped)  # drawn at the lower rung
        assert centre_lit(img)
        assert any(s.adapting for s in server.stats)
        assert v.quality.rung.label() in v.timing_line()
        # short of its period, it measured its mesh's part of a frame and says it
        await pump(v, off, lambda v: any(s.mesh_ms for s in server.stats))
        told = [s for s in server.stats if s.mesh_ms]
        assert all(0 < s.mesh_ms < 1000 for s in told)
    finally:
        await server.stop()


async def test_tracking_lost_is_shown(viewer):
    server = TinyDisplayServer(rate_hz=100, tracking="lost")
    await server.start()
    try:
        v, off = viewer(server.url)
        img = await pump(v, off, lambda v: v.presented >= 2 and v.scene.tracking == "lost")
        assert white_text_near_centre(img) > 10
    finally:
        await server.stop()


async def test_garbage_from_the_server_is_counted_and_the_link_stays(viewer):
    server = TinyDisplayServer(rate_hz=100)
    server.extra_before_mesh = [b"\xc1 not msgpack", b"\x81\xa4type\xa7unknown"]
    await server.start()
    try:
        v, off = viewer(server.url)
        img = await pump(v, off, lambda v: v.presented >= 3)
        assert centre_lit(img)
        assert v.connection.stats.rejected == 1 and v.connection.stats.unknown_types == 1
        assert v.connection.connects == 1
    finally:
        await server.stop()


async def test_waits_for_the_server_and_reconnects_after_a_restart(viewer):
    # Find a free port, then start with no server listening on it.
    probe = TinyDisplayServer()
    port = await probe.start()
    await probe.stop()
    v, off = viewer(f"ws://127.0.0.1:{port}")
    img = await pump(v, off, lambda v: v.connection.failures >= 2)
    assert white_text_near_centre(img) > 10, "'waiting for server' is shown"
    assert not centre_lit(img)

    first = TinyDisplayServer(rate_hz=100, x=0.0)
    await first.start(port)
    img = await pump(v, off, lambda v: v.presented >= 3)
    assert centre_lit(img) and white_text_near_centre(img) == 0
    await first.stop()
    img = await pump(v, off, lambda v: not v.scene.connected)
    assert white_text_near_centre(img) > 10

    # The restarted server puts the square 1 m to the right: the client must show the new one.
    second = TinyDisplayServer(rate_hz=100, x=1.0, colour=(0, 255, 0))
    await second.start(port)
    try:
        presented = v.presented
        img = await pump(v, off, lambda v: v.presented >= presented + 3)
        assert v.connection.connects == 2 and len(second.hellos) == 1
        assert not centre_lit(img)
        right = img[50:70, 90:110]
        assert (right[..., 1] > 200).all() and (right[..., 0] < 30).all()
    finally:
        await second.stop()


async def test_sync_server_frames_are_presented_on_their_swap(viewer):
    server = TinyDisplayServer(rate_hz=100, sync=True)
    server.swaps = False
    await server.start()
    try:
        v, off = viewer(server.url)
        await pump(v, off, lambda v: v.scene.server_info.get("sync") and server.frames_sent > 10)
        assert v.presented == 0, "without a swap no frame may be presented"
        server.swaps = True
        img = await pump(v, off, lambda v: v.presented >= 3)
        assert centre_lit(img)
        assert v.scene.frame_id <= max(s.frame_id for s in server.stats) + 5
    finally:
        await server.stop()


async def test_a_caption_shows_for_its_seconds_then_goes(viewer):
    server = TinyDisplayServer(rate_hz=100)
    await server.start()
    try:
        v, off = viewer(server.url)
        await pump(v, off, lambda v: v.presented >= 2)
        v.show_caption(["Tesseract", "Murata Fig. 7"], seconds=0.4)
        shown = await pump(v, off, lambda v: v.presented >= 4)
        # white letters on a panel at the top left, where the picture is black without it
        assert (shown[:30, :60].min(axis=2) > 200).sum() > 10
        assert v.caption == ["Tesseract", "Murata Fig. 7"]
        await asyncio.sleep(0.45)
        gone = await pump(v, off, lambda v: v.presented >= 7)
        assert v.caption is None
        assert (gone[:30].max(axis=2) == 0).all()
    finally:
        await server.stop()
