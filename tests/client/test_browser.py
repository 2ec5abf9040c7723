"""The web client in a real browser: Debian's Chromium, headless with software WebGL, driven
over the DevTools protocol (`hypercave.chromium`), against a whole server on 127.0.0.1 port 0.

One browser serves the whole module (each test opens its own windows and server).
Skipped, with the reason, only where no Chromium is installed (`.ci/run` installs it) or the
bundle was never built (`make venv` builds it).
"""

from __future__ import annotations

import asyncio
import io
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path

import numpy as np
import pytest
import pytest_asyncio
from PIL import Image

from hypercave.chromium import Chromium, Page, find_chromium
from server.app import ServerApp
from server.config import ServerConfig
from server.webclient import is_built

pytestmark = [
    pytest.mark.skipif(find_chromium() is None,
                       reason="no Chromium: apt-get install chromium (.ci/run does)"),
    pytest.mark.skipif(not is_built(), reason="web client not built: run make venv"),
    pytest.mark.asyncio(loop_scope="module"),
]
BACKGROUND = np.array([0.05, 0.05, 0.08]) * 255
OpenPage = Callable[..., Awaitable[Page]]
Serve = Callable[..., Awaitable[ServerApp]]


@pytest_asyncio.fixture(scope="module", loop_scope="module")
async def browser() -> AsyncIterator[Chromium]:
    """One headless Chromium for the module's tests."""
    # the https test's throw-away CA is in no store: a headset needs a certificate it trusts
    # (docs/operator-guide.md), this browser is told to take any
    chromium = await Chromium.launch(extra_flags=("--ignore-certificate-errors",))
    yield chromium
    await chromium.close()


@pytest_asyncio.fixture(loop_scope="module")
async def open_page(browser: Chromium) -> AsyncIterator[OpenPage]:
    """Opens windows in the shared browser; closes them after the test."""
    opened: list[Page] = []

    async def open_(url: str, **options) -> Page:
        page = await browser.new_page(url, **options)
        opened.append(page)
        return page

    yield open_
    for page in opened:
        await page.close()


@pytest_asyncio.fixture(loop_scope="module")
async def serve() -> AsyncIterator[Serve]:
    """Starts servers on 127.0.0.1 port 0; stops them after the test."""
    started: list[ServerApp] = []

    async def serve_(**settings) -> ServerApp:
        app = ServerApp(ServerConfig(listen="127.0.0.1:0", **settings))
        await app.start()
        started.append(app)
        return app

    yield serve_
    for app in started:
        await app.stop()


def picture(png: bytes) -> np.ndarray:
    """The screenshot as an (H, W, 3) float array."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)


def drawn(img: np.ndarray) -> np.ndarray:
    """Pixels that are neither background nor grey overlay (the object's own colours)."""
    off = np.abs(img - BACKGROUND).max(axis=2) > 30
    saturated = img.max(axis=2) - img.min(axis=2) > 60
    return off & saturated


async def key(page: Page, code: str, text: str) -> None:
    """One key press as the browser delivers it to the page."""
    for kind in ("keyDown", "keyUp"):
        await page.send("Input.dispatchKeyEvent", type=kind, code=code, key=text)


async def shown(page: Page, frames: int = 3, timeout: float = 60) -> None:
    """Wait until the page has presented `frames` server frames."""
    await page.wait_for(f"window.hypercave && window.hypercave.state.presented >= {frames}",
                        timeout)


async def test_the_page_draws_the_scene_reports_stats_and_follows_the_view(serve, open_page):
    app = await serve(tracker="sim:still", status_interval_s=0.25)
    page = await open_page(f"http://127.0.0.1:{app.port}/?name=test-browser", size=(480, 320))
    await shown(page)
    state = await page.evaluate("window.hypercave.state")
    assert state["connected"] and state["errors"] == []
    img = picture(await page.screenshot())
    mask = drawn(img)
    assert mask.mean() > 0.03, f"only {mask.mean():.1%} of the picture is the object"
    # the default colouring is the hue of 4D depth: blue at one end, green to red on
    # the way (protocol/display/colormaps.py), so both hue families show
    colours = img[mask]
    blue = (colours[:, 2] > colours[:, 0] + 60).mean()
    warm = (colours[:, 1] > colours[:, 2] + 60).mean() + (colours[:, 0] > colours[:, 2] +
                                                         60).mean()
    assert blue > 0.05 and warm > 0.05, (blue, warm)

    # one more display: in the status figures, and its stats (render_ms too) arrive
    await asyncio.sleep(0.5)
    browsers = [c for c in app.broadcaster.client_states()
                if c.hello and c.hello.client == "test-browser"]
    assert len(browsers) == 1 and browsers[0].role == "display"
    assert app.read_figures().displays == 1
    assert app.broadcaster.counters.stats_received >= 3
    assert state["statsSent"] >= 3 and min(state["renderMs"]) >= 0

    # a key of the Python viewer, forwarded as the same control: M toggles the 4D view
    assert state["mode"] == "projection"
    await key(page, "KeyM", "m")
    await page.wait_for("window.hypercave.state.mode === 'slice'", 30)
    after = picture(await page.screenshot())
    changed = (np.abs(after - img).max(axis=2) > 30).mean()
    assert changed > 0.01, f"the picture hardly changed ({changed:.2%})"
    assert app.broadcaster.counters.controls_accepted >= 1


async def test_a_page_slower_than_its_period_draws_fewer_pixels_and_says_so(serve, open_page):
    """The welcome's display_hz is the period to hold (5000 Hz: no frame is that fast): the
    page draws its canvas at a lower scale, which the browser scales up, says `adapting` in
    its stats (the server's budget leaves those frames out) and still shows the object;
    ?hold_rate=0 keeps the full scale."""
    app = await serve(tracker="sim:still", display_hz=5000.0)
    page = await open_page(f"http://127.0.0.1:{app.port}/?name=slow-page", size=(960, 600))
    # fewer pixels drawn than the page shows (a step that bought nothing is taken back after
    # a few frames: where the pixels are not the cost, the scale returns to 1)
    await page.wait_for("window.hypercave && window.hypercave.state.scale < 1 && "
                        "document.getElementById('view').width < 0.8 * "
                        "document.getElementById('view').clientWidth * "
                        "(window.devicePixelRatio || 1)", 60, interval=0.02)
    await page.wait_for("window.hypercave.state.adaptingSent >= 1", 30)
    state = await page.evaluate("window.hypercave.state")
    assert state["errors"] == [] and app.broadcaster.counters.malformed == 0
    mask = drawn(picture(await page.screenshot()))
    assert mask.mean() > 0.03, f"only {mask.mean():.1%} of the picture is the object"
    full = await open_page(f"http://127.0.0.1:{app.port}/?name=full-page&hold_rate=0",
                           size=(480, 320))
    await shown(full, 10)
    state = await full.evaluate("window.hypercave.state")
    assert state["scale"] == 1 and state["adaptingSent"] == 0


async def test_over_https_the_page_connects_with_wss(tmp_path, serve, open_page):
    import trustme

    ca = trustme.CA()
    cert = ca.issue_cert("127.0.0.1", "localhost")
    cert.private_key_pem.write_to_path(str(tmp_path / "key.pem"))
    cert.cert_chain_pems[0].write_to_path(str(tmp_path / "cert.pem"))
    app = await serve(tracker="sim:still", tls_cert=str(tmp_path / "cert.pem"),
                      tls_key=str(tmp_path / "key.pem"))
    page = await open_page(f"https://127.0.0.1:{app.port}/", size=(320, 240))
    await shown(page, 1)
    assert await page.evaluate("window.isSecureContext && window.hypercave.ws.url") == \
        f"wss://127.0.0.1:{app.port}/"
    assert app.broadcaster.clients("display") == 1


FAKE_XR = (Path(__file__).with_name("fake_xr.js")).read_text()


def server_eye(app: ServerApp) -> np.ndarray:
    """The 4D eye of the server's newest frame."""
    return np.asarray(app._last_out.view.eye_4d, dtype=np.float64)


async def enter_vr(open_page: OpenPage, app: ServerApp, size: tuple[int, int]) -> Page:
    """A page with the scripted XR device, in VR, its poses reaching the server."""
    page = await open_page(f"http://127.0.0.1:{app.port}/?name=headset", init_script=FAKE_XR,
                           size=size)
    await page.wait_for("window.hypercave && window.hypercave.state.controlAllowed && "
                        "!document.getElementById('enter-vr').hidden", 60)
    await page.evaluate("document.getElementById('enter-vr').click()")
    await page.wait_for("window.hypercave.state.posesSent >= 10 && "
                        "window.hypercave.state.presented >= 3", 60)
    await asyncio.sleep(0.5)
    assert app.broadcaster.counters.poses_accepted >= 10
    assert app.source.driver is not None
    return page


async def test_in_vr_the_headset_walks_the_4d_eye_and_both_eyes_are_drawn(serve, open_page):
    app = await serve(tracker="browser")
    watcher = await open_page(f"http://127.0.0.1:{app.port}/?name=watcher", size=(320, 240))
    page = await enter_vr(open_page, app, (480, 240))
    state = await page.evaluate("window.hypercave.state")
    assert state["xrEyes"] == ["left", "right"]
    assert state["errors"] == []
    # both eyes drawn (before the walk takes the object aside): on each half of the canvas
    img = picture(await page.screenshot())
    half = img.shape[1] // 2
    for side in (img[:, :half], img[:, half:]):
        assert drawn(side).mean() > 0.01
    start = server_eye(app)
    # walk the scripted headset sideways for a while: the 4D eye moves on S^3
    await page.evaluate("window.__fakeXr.velocity = [0.25, 0, 0]")
    await asyncio.sleep(1.5)
    await page.evaluate("window.__fakeXr.velocity = [0, 0, 0]")
    await asyncio.sleep(0.5)
    moved = float(np.linalg.norm(server_eye(app) - start))
    assert moved > 0.05 * float(np.linalg.norm(start)), (start, server_eye(app))
    # the page that did not enter VR watches the same view
    await shown(watcher)


# A left drag sideways, a right drag up and a Shift + left drag up, in moves of (dx, dy) pixels:
# each stays in one plane (or only scales), so the sum does not depend on how the browser
# coalesces the moves into pointer events.
DRAGS = (("left", False, ((24, 0),) * 3), ("right", False, ((0, -16),) * 3),
         ("left", True, ((0, -30),) * 2))
NOTCHES = (1, 1, -1)  # the wheel: up, up, down
BUTTON_BITS = {"left": 1, "right": 2}
SHIFT = 8  # DevTools' modifier bit


def viewer_controls() -> list:
    """What `hypercave view` sends for DRAGS and NOTCHES (client.window's mouse callbacks)."""
    from client.controls import ControlState

    viewer = ControlState()
    sent = [viewer.drag(dx, dy, four_d=button == "right", shift=shift)
            for button, shift, moves in DRAGS for dx, dy in moves]
    return sent + [viewer.wheel(n) for n in NOTCHES]


async def mouse(page: Page, kind: str, x: float, y: float, **fields) -> None:
    """One mouse event as the browser delivers it to the page."""
    await page.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, **fields)


async def test_mouse_drags_and_the_wheel_send_the_python_viewers_controls(serve, open_page):
    from server.app import mapping_config
    from server.mapping import Mapper, controls_from_display

    app = await serve(tracker="sim:still")
    page = await open_page(f"http://127.0.0.1:{app.port}/", size=(320, 240))
    await page.wait_for("window.hypercave && window.hypercave.state.controlAllowed", 60)
    await shown(page, 1)
    x0, y0 = 160, 80
    for button, shift, moves in DRAGS:
        held = {"button": button, "buttons": BUTTON_BITS[button],
                "modifiers": SHIFT if shift else 0}
        x, y = x0, y0
        await mouse(page, "mousePressed", x, y, clickCount=1, **held)
        for dx, dy in moves:
            x, y = x + dx, y + dy
            await mouse(page, "mouseMoved", x, y, **held)
        await mouse(page, "mouseReleased", x, y, clickCount=1, button=button)
    for notches in NOTCHES:
        # a notch up is a negative deltaY in a browser, a positive offset in glfw
        await mouse(page, "mouseWheel", x0, y0, deltaX=0, deltaY=-100 * notches)

    expected = Mapper(mapping_config(app.config))
    for control in viewer_controls():
        for command in controls_from_display(control):
            expected.apply(command)
    want = expected.object
    assert not np.allclose(want.rotation, np.eye(4)) and want.scale != 1.0

    def same() -> bool:
        got = app.mapper.object
        return bool(np.allclose(got.rotation, want.rotation, atol=1e-9) and
                    np.isclose(got.scale, want.scale, rtol=1e-9))

    for _ in range(100):
        if same():
            break
        await asyncio.sleep(0.05)
    got = app.mapper.object
    assert same(), (got.rotation, got.scale, want.rotation, want.scale)
    assert app.counters.control_errors == 0


def column_shift(image: np.ndarray, reference: np.ndarray, most: int = 30) -> int:
    """The horizontal shift (pixels, + right) that best lays `reference` over `image`."""
    inner = slice(most, -most)
    error = {s: np.abs(image[:, inner] - np.roll(reference, s, axis=1)[:, inner]).mean()
             for s in range(-most, most + 1)}
    return min(error, key=error.get)


async def test_anaglyph_draws_the_left_eye_red_and_the_right_eye_cyan(serve, open_page):
    # the object's centre behind the desk wall, so each eye sees it apart from the other (at
    # the wall's own depth the two images would coincide)
    app = await serve(tracker="sim:still", center_m=(0.0, 1.17, -1.2))
    url = f"http://127.0.0.1:{app.port}/"
    pages = [await open_page(url + query, size=(320, 320))
             for query in ("?name=mono", "?name=anaglyph&stereo=anaglyph")]
    for page in pages:
        await shown(page)
        await key(page, "KeyC", "c")  # no legend: its colour bar is red and cyan too
    await asyncio.sleep(0.3)
    mono, anaglyph = [picture(await page.screenshot()) for page in pages]

    off = anaglyph - BACKGROUND
    red_only = (off[..., 0] > 60) & (off[..., 1:] < 25).all(axis=2)
    cyan_only = (off[..., 1:] > 60).any(axis=2) & (off[..., 0] < 25)
    assert red_only.mean() > 0.0005 and cyan_only.mean() > 0.0005, \
        (red_only.mean(), cyan_only.mean())
    # each eye's channels are the mono picture moved sideways, in opposite senses: the left eye
    # (red) sees an object behind the wall to the left, the right eye (green, blue) to the right
    red = column_shift(anaglyph[..., 0], mono[..., 0])
    cyan = column_shift(anaglyph[..., 1:].sum(axis=2), mono[..., 1:].sum(axis=2))
    assert red < 0 < cyan, (red, cyan)
    assert column_shift(mono[..., 0], mono[..., 0]) == 0


async def test_with_sync_the_page_joins_the_barrier_and_presents_on_swap(serve, open_page):
    from tests.display_probe import DisplayProbe

    # a software renderer on a loaded machine may take a while: the test is about taking part,
    # so the timeout is long enough that neither display leaves the barrier
    app = await serve(tracker="sim:still", sync=True, sync_timeout_s=2.0)
    page = await open_page(f"http://127.0.0.1:{app.port}/?name=synced", size=(320, 240))
    await shown(page)
    probe = DisplayProbe(f"ws://127.0.0.1:{app.port}/", name="probe", report=True)
    await probe.connect()
    try:
        assert probe.state.welcome.sync
        assert await probe.wait_for(lambda s: any(w.members == 2 for w in s.swaps), 20)
        ids = [await page.evaluate("window.hypercave.state.clientId"),
               probe.state.welcome.client_id]
        before = (await page.evaluate("window.hypercave.state.presented"),
                  len(probe.state.frame_ids))
        await asyncio.sleep(1.5)
        state = await page.evaluate("window.hypercave.state")
        barrier = app.broadcaster.barrier
        assert all(barrier.members[i].in_barrier for i in ids), barrier.members
        assert app.broadcaster.counters.barrier_timeouts == 0
        # both keep getting frames, and the page shows none its swap has not released
        assert state["presented"] >= before[0] + 3, (before, state["presented"])
        assert len(probe.state.frame_ids) >= before[1] + 3
        assert state["frameId"] <= await page.evaluate("window.hypercave.swapId")
        assert barrier.members[ids[0]].presented_id >= state["frameId"] - 1
    finally:
        await probe.close()


async def test_in_vr_the_controllers_mode_and_freeze_buttons_switch_the_server(serve,
                                                                              open_page):
    app = await serve(tracker="browser")
    page = await enter_vr(open_page, app, (320, 240))
    fake_xr = "window.__fakeXr"

    async def press(bits: int) -> None:
        # held for a few XR frames: the mapping toggles on the press, not while held
        await page.evaluate(f"{fake_xr}.buttons = {bits}")
        await page.wait_for(f"{fake_xr}.frames > {await page.evaluate(fake_xr + '.frames')} + 5")
        await page.evaluate(f"{fake_xr}.buttons = 0")
        await asyncio.sleep(0.3)

    mode_bit, freeze_bit = app.mapper.config.mode_button_mask, \
        app.mapper.config.freeze_button_mask
    assert app.mapper.mode == "projection"
    await press(mode_bit)  # the trigger: xr-standard button 0
    assert app.mapper.mode == "slice"
    await page.wait_for("window.hypercave.state.mode === 'slice'", 30)
    await press(mode_bit)
    assert app.mapper.mode == "projection"

    await press(freeze_bit)  # the squeeze: button 1
    assert app.mapper.frozen
    held = server_eye(app)
    await page.evaluate(f"{fake_xr}.velocity = [0.25, 0, 0]")
    await asyncio.sleep(0.8)
    await page.evaluate(f"{fake_xr}.velocity = [0, 0, 0]")
    assert np.allclose(server_eye(app), held), "a frozen view moved with the headset"
    await press(freeze_bit)
    assert not app.mapper.frozen
