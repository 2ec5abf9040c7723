"""Headless Chromium driven over the DevTools protocol (a websocket, the `websockets` library):
what the browser tests and `hypercave bench browser` use to open the web client.

`Chromium.launch()` starts the browser with software WebGL (SwiftShader through ANGLE, so no
GPU or display is needed) and a throw-away profile; `new_page(url)` opens a tab and returns a
`Page` with `evaluate(js)` (the value of an expression, awaiting promises) and `screenshot()`
(PNG bytes). `find_chromium()` says where the browser is, or None.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import itertools
import json
import os
import re
import shutil
import tempfile
from typing import Any

#: Flags for headless WebGL without a GPU: ANGLE over SwiftShader (Chromium's CPU renderer).
HEADLESS_FLAGS = (
    "--headless=new", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist", "--no-first-run", "--no-default-browser-check",
    "--disable-background-networking", "--disable-extensions", "--disable-sync",
    "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows", "--mute-audio", "--no-sandbox",
)
CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class ChromiumError(RuntimeError):
    """The browser could not be started, or a DevTools call failed."""


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable: $CHROMIUM, else the first on PATH."""
    explicit = os.environ.get("CHROMIUM")
    if explicit:
        return explicit if shutil.which(explicit) else None
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Page:
    """One tab, attached through the browser's DevTools connection (flat sessions)."""

    def __init__(self, browser: Chromium, session_id: str, target_id: str) -> None:
        self.browser = browser
        self.session_id = session_id
        self.target_id = target_id
        self.console: list[str] = []

    async def send(self, method: str, **params: Any) -> dict:
        """One DevTools command in this tab; its result."""
        return await self.browser.send(method, session_id=self.session_id, **params)

    async def evaluate(self, expression: str, timeout: float = 30.0) -> Any:
        """The JSON value of a JavaScript expression in the page (promises awaited)."""
        reply = await asyncio.wait_for(self.send(
            "Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True),
            timeout)
        if "exceptionDetails" in reply:
            details = reply["exceptionDetails"]
            text = details.get("exception", {}).get("description") or details.get("text")
            raise ChromiumError(f"page script failed: {text}")
        return reply.get("result", {}).get("value")

    async def wait_for(self, expression: str, timeout: float = 30.0,
                       interval: float = 0.1) -> Any:
        """Poll a JavaScript expression until it is truthy; its value (TimeoutError else)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            value = await self.evaluate(expression)
            if value:
                return value
            if loop.time() > deadline:
                raise TimeoutError(f"page never satisfied {expression!r}; console: "
                                   f"{self.console[-10:]}")
            await asyncio.sleep(interval)

    async def screenshot(self) -> bytes:
        """The tab's picture as PNG bytes."""
        reply = await self.send("Page.captureScreenshot", format="png")
        return base64.b64decode(reply["data"])

    async def close(self) -> None:
        """Close the tab."""
        with contextlib.suppress(Exception):
            await self.browser.send("Target.closeTarget", targetId=self.target_id)


class Chromium:
    """A headless Chromium process and its DevTools websocket."""

    def __init__(self, process: asyncio.subprocess.Process, ws: Any, profile: str) -> None:
        self.process = process
        self.ws = ws
        self.profile = profile
        self._ids = itertools.count(1)
        self._waiting: dict[int, asyncio.Future] = {}
        self._pages: dict[str, Page] = {}
        self._reader = asyncio.create_task(self._read())

    @classmethod
    async def launch(cls, executable: str | None = None, *, size: tuple[int, int] = (640, 400),
                     extra_flags: tuple[str, ...] = (), timeout: float = 30.0) -> Chromium:
        """Start a headless browser; ChromiumError when it is absent or does not come up."""
        from websockets.asyncio.client import connect

        exe = executable or find_chromium()
        if exe is None:
            raise ChromiumError("no Chromium found: apt-get install chromium (or set $CHROMIUM)")
        profile = tempfile.mkdtemp(prefix="hypercave-chromium-")
        process = await asyncio.create_subprocess_exec(
            exe, *HEADLESS_FLAGS, *extra_flags, f"--window-size={size[0]},{size[1]}",
            f"--user-data-dir={profile}", "--remote-debugging-port=0", "about:blank",
            stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
        try:
            url = await asyncio.wait_for(cls._devtools_url(process), timeout)
            ws = await connect(url, max_size=64 << 20, ping_interval=None)
        except BaseException as exc:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
            await process.wait()
            shutil.rmtree(profile, ignore_errors=True)
            if isinstance(exc, TimeoutError | OSError | ChromiumError):
                raise ChromiumError(f"{exe} did not start: {exc}") from exc
            raise
        return cls(process, ws, profile)

    @staticmethod
    async def _devtools_url(process: asyncio.subprocess.Process) -> str:
        seen = []
        while True:
            line = await process.stderr.readline()
            if not line:
                raise ChromiumError("exited before DevTools listened: " + " | ".join(seen[-5:]))
            text = line.decode(errors="replace").strip()
            seen.append(text)
            match = re.search(r"DevTools listening on (ws://\S+)", text)
            if match:
                # the rest of stderr must keep draining, or a chatty browser blocks on it
                asyncio.get_running_loop().create_task(process.stderr.read())
                return match.group(1)

    async def _read(self) -> None:
        with contextlib.suppress(Exception):
            async for raw in self.ws:
                message = json.loads(raw)
                future = self._waiting.pop(message.get("id", -1), None)
                if future is not None and not future.done():
                    future.set_result(message)
                elif message.get("method") == "Runtime.consoleAPICalled":
                    page = self._pages.get(message.get("sessionId", ""))
                    if page is not None:
                        args = message["params"].get("args", [])
                        page.console.append(" ".join(str(a.get("value", a.get("description")))
                                                     for a in args))
        for future in self._waiting.values():
            if not future.done():
                future.set_exception(ChromiumError("the browser closed its DevTools socket"))

    async def send(self, method: str, session_id: str | None = None, **params: Any) -> dict:
        """One DevTools command (in a tab's session when given); its result."""
        ident = next(self._ids)
        future = asyncio.get_running_loop().create_future()
        self._waiting[ident] = future
        message: dict[str, Any] = {"id": ident, "method": method, "params": params}
        if session_id:
            message["sessionId"] = session_id
        await self.ws.send(json.dumps(message))
        reply = await future
        if "error" in reply:
            raise ChromiumError(f"{method}: {reply['error'].get('message')}")
        return reply.get("result", {})

    async def new_page(self, url: str, *, init_script: str | None = None,
                       size: tuple[int, int] | None = None) -> Page:
        """Open `url` in a new tab (running `init_script` before any of the page's own), in a
        window of `size` (CSS pixels; the launch's window size when None)."""
        # a window each: a background tab gets no animation frames
        window = {"width": size[0], "height": size[1]} if size else {}
        target = await self.send("Target.createTarget", url="about:blank", newWindow=True,
                                 **window)
        attached = await self.send("Target.attachToTarget", targetId=target["targetId"],
                                   flatten=True)
        page = Page(self, attached["sessionId"], target["targetId"])
        self._pages[page.session_id] = page
        await page.send("Page.enable")
        await page.send("Runtime.enable")
        # a tab in front with focus: headless Chromium paces a background one's animation frames
        await page.send("Page.bringToFront")
        await page.send("Emulation.setFocusEmulationEnabled", enabled=True)
        if init_script:
            await page.send("Page.addScriptToEvaluateOnNewDocument", source=init_script)
        await page.send("Page.navigate", url=url)
        return page

    async def close(self) -> None:
        """Quit the browser and remove its profile."""
        self._reader.cancel()
        with contextlib.suppress(Exception):
            await self.ws.close()
        with contextlib.suppress(ProcessLookupError):
            self.process.terminate()
        try:
            await asyncio.wait_for(self.process.wait(), 5.0)
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                self.process.kill()
            await self.process.wait()
        shutil.rmtree(self.profile, ignore_errors=True)

    async def __aenter__(self) -> Chromium:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
