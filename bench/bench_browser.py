"""The browser client against the Python viewer on the same scene, in one run: frames presented
per second and the time from a frame's arrival to its pixels (headless Chromium with software
WebGL, headless EGL for the viewer; one after the other against one server)."""

from __future__ import annotations

import asyncio
import threading
import time

import numpy as np

from bench.results import write_results

SIZE = (960, 540)


def python_viewer(url: str, seconds: float) -> tuple[int, list[float]]:
    """Frames presented and arrival->pixels (ms) of the headless Python viewer for `seconds`."""
    from client.app import Viewer, ViewerSettings
    from client.config import DESK_WALL
    from client.headless import Offscreen, create_headless_context

    ctx = create_headless_context()
    off = Offscreen(ctx, SIZE, samples=0)
    # at full quality throughout, as the browser draws: the same pixels on both sides
    viewer = Viewer(ctx, ViewerSettings(server=url, wall=DESK_WALL, size=SIZE, samples=0,
                                        hold_rate=False, name="bench-python")).start()
    try:
        deadline = time.perf_counter() + seconds
        while time.perf_counter() < deadline:
            if viewer.update():
                viewer.draw(off.fbo, off.size)
                ctx.finish()
                viewer.frame_presented()
            else:
                time.sleep(0.0005)
        return viewer.presented, list(viewer.arrival_to_pixels_ms)
    finally:
        viewer.close()
        off.release()
        ctx.release()


async def browser_client(http_url: str, seconds: float) -> tuple[int, list[float]]:
    """Frames presented and arrival->pixels (ms) of the page in headless Chromium."""
    from hypercave.chromium import Chromium

    async with await Chromium.launch(size=SIZE) as browser:
        page = await browser.new_page(f"{http_url}/?name=bench-browser&antialias=0&hold_rate=0")
        await page.wait_for("window.hypercave && window.hypercave.state.presented >= 5", 60)
        start = await page.evaluate("window.hypercave.state.presented")
        await page.evaluate("window.hypercave.state.arrivalToPixelsMs.length = 0")
        await asyncio.sleep(seconds)
        state = await page.evaluate("window.hypercave.state")
        return state["presented"] - start, list(state["arrivalToPixelsMs"])


def run(quick: bool) -> None:
    """One server, the Python viewer then the browser on the same scene: fps and latency."""
    from hypercave.chromium import find_chromium
    from server.app import ServerThread
    from server.config import ServerConfig
    from server.webclient import is_built

    if find_chromium() is None or not is_built():
        print("bench browser: needs Chromium (apt-get install chromium) and the built web "
              "client (make venv); skipped")
        return
    seconds = 4.0 if quick else 12.0
    server = ServerThread(ServerConfig(tracker="sim", listen="127.0.0.1:0")).start()
    rows = []
    try:
        http_url = "http" + server.url[2:]
        results = {"python viewer (moderngl, EGL)": None, "browser (three.js, Chromium)": None}
        box: dict = {}
        thread = threading.Thread(target=lambda: box.update(r=python_viewer(server.url,
                                                                            seconds)))
        thread.start()
        thread.join()
        results["python viewer (moderngl, EGL)"] = box["r"]
        results["browser (three.js, Chromium)"] = asyncio.run(browser_client(http_url, seconds))
        for name, (presented, latency) in results.items():
            lat = np.asarray(latency) if latency else np.array([np.nan])
            rows.append([name, presented, presented / seconds, float(np.percentile(lat, 50)),
                         float(np.percentile(lat, 99))])
    finally:
        server.stop()
    write_results("browser_vs_python_client",
                  ["client", "frames presented", "frames per s", "arrival->pixels p50 ms",
                   "arrival->pixels p99 ms"], rows,
                  title=f"browser vs Python client, {SIZE[0]}x{SIZE[1]} mono, the default scene "
                        f"from one server (simulated walk, 80 Hz), {seconds:g} s each",
                  notes=["arrival = the websocket message handed to the client's code; pixels "
                         "= after glFinish / gl.finish() of the frame's draw",
                         "the browser draws on its animation frames (headless Chromium paces "
                         "them itself, below a display's rate on a busy machine), the Python "
                         "viewer as soon as a frame arrives",
                         "no multisampling on either (Offscreen samples=0, ?antialias=0)",
                         "software rendering on both: llvmpipe (EGL) and SwiftShader (Chromium) "
                         "unless a GPU is present"])
