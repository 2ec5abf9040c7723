"""The websocket link to the server: connects, waits, reconnects by itself, keeps the newest frame.

It runs an asyncio loop in a background thread so that the render loop (which glfw wants on
the main thread) never blocks on the network. The render loop calls `take()` once per frame:
every `mesh` in order, and only the newest `frame` (older unseen ones are merged into it so no
positions are lost). `send()` queues a message (stats, control) from any thread.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import websockets
from websockets.asyncio.client import connect

from client.messages import merge_frames
from protocol.display import (
    MAX_MESSAGE_BYTES,
    SUBPROTOCOL,
    DecodeStats,
    DisplayProtocolError,
    Error,
    Frame,
    Hello,
    Mesh,
    Session,
    Swap,
    Welcome,
    encode,
)

log = logging.getLogger(__name__)


@dataclass
class Inbox:
    """What arrived since the last `take()`."""

    connected: bool = False
    session: int = 0  # increases on every new connection
    welcome: Any = None
    meshes: list = field(default_factory=list)
    frame: Any = None
    frame_arrival: float = 0.0  # perf_counter() when the newest frame's bytes arrived
    frame_decode_ms: float = 0.0
    frames_merged: int = 0  # frames replaced by a newer one before they were drawn
    swap_id: int = -1


class Connection:
    """A display client's websocket connection to `url`, kept up until `stop()`."""

    def __init__(self, url: str, hello: Hello, retry_min_s: float = 0.1,
                 retry_max_s: float = 2.0, open_timeout_s: float = 3.0,
                 ssl_context: Any = None) -> None:
        self.url = url
        self.hello = hello
        # wss:// only: the context that checks the server's certificate (None: the system's)
        self.ssl_context = ssl_context
        self.retry_min_s, self.retry_max_s = retry_min_s, retry_max_s
        self.open_timeout_s = open_timeout_s
        self.stats = DecodeStats()
        self.connects = 0
        self.failures = 0
        self.server_errors = 0
        self.last_problem = ""
        self._lock = threading.Lock()
        self._inbox = Inbox()
        self._swap_id = -1
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task | None = None
        self._outbox: asyncio.Queue | None = None
        self._session: Session | None = None  # the open link's handshake (protocol/display)
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._started = threading.Event()

    # -- render-loop side ------------------------------------------------------------------
    def start(self) -> Connection:
        """Start the background thread (returns at once; the link comes up by itself)."""
        self._thread = threading.Thread(target=self._thread_main, name="hypercave-link",
                                        daemon=True)
        self._thread.start()
        self._started.wait(5.0)
        return self

    def take(self) -> Inbox:
        """Everything that arrived since the last call (meshes in order, the newest frame)."""
        with self._lock:
            box = self._inbox
            self._inbox = Inbox(connected=box.connected, session=box.session,
                                swap_id=self._swap_id)
        return box

    @property
    def connected(self) -> bool:
        """True while a websocket is open."""
        return self._inbox.connected

    def send(self, message: Any) -> bool:
        """Queue a message for the server; False when there is no link (it is dropped)."""
        loop, box = self._loop, self._outbox
        if loop is None or box is None or not self._inbox.connected:
            return False
        session = self._session
        try:
            data = session.send(message) if session is not None else encode(message)
        except DisplayProtocolError as exc:
            log.warning("not sent: %s", exc)
            return False
        loop.call_soon_threadsafe(box.put_nowait, data)
        return True

    def stop(self, timeout: float = 3.0) -> None:
        """Close the link and end the thread."""
        self._stopping = True
        loop, task = self._loop, self._task
        if loop is not None and task is not None and not loop.is_closed():
            loop.call_soon_threadsafe(task.cancel)
        if self._thread is not None:
            self._thread.join(timeout)

    # -- network side ----------------------------------------------------------------------
    def _thread_main(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            self._task = loop.create_task(self._run())
            loop.call_soon(self._started.set)
            loop.run_until_complete(self._task)
        except asyncio.CancelledError:
            pass
        finally:
            loop.close()

    def _set_connected(self, value: bool) -> None:
        with self._lock:
            if value:
                self._inbox.session += 1
                self._inbox.meshes.clear()
                self._inbox.frame = None
            self._inbox.connected = value

    async def _run(self) -> None:
        delay = self.retry_min_s
        while not self._stopping:
            try:
                tls = {"ssl": self.ssl_context} if self.url.startswith("wss://") and \
                    self.ssl_context is not None else {}
                async with connect(self.url, subprotocols=[SUBPROTOCOL], compression=None,
                                   max_size=MAX_MESSAGE_BYTES, open_timeout=self.open_timeout_s,
                                   ping_interval=5, ping_timeout=10, max_queue=64,
                                   **tls) as ws:
                    self._session = Session("client", stats=self.stats)
                    await ws.send(self._session.send(self.hello))
                    self._outbox = asyncio.Queue(maxsize=256)
                    self.connects += 1
                    self._set_connected(True)
                    log.info("connected to %s", self.url)
                    delay = self.retry_min_s
                    sender = asyncio.create_task(self._send_loop(ws, self._outbox))
                    try:
                        async for data in ws:
                            self._receive(data)
                    finally:
                        sender.cancel()
                    self.last_problem = "server closed the connection"
            except asyncio.CancelledError:
                raise
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as exc:
                self.failures += 1
                problem = f"{type(exc).__name__}: {exc}"
                if problem != self.last_problem:  # one line per change, not per retry
                    log.info("no server at %s (%s); retrying", self.url, problem)
                self.last_problem = problem
            finally:
                self._outbox = None
                self._session = None
                self._set_connected(False)
            await asyncio.sleep(delay)
            delay = min(delay * 2, self.retry_max_s)

    async def _send_loop(self, ws: Any, box: asyncio.Queue) -> None:
        while True:
            await ws.send(await box.get())

    def _receive(self, data: Any) -> None:
        arrival = time.perf_counter()
        try:
            msg = self._session.receive(data)
        except DisplayProtocolError as exc:
            bad = self.stats.rejected
            if bad <= 10 or bad % 100 == 0:  # one line each, but a flood cannot fill the log
                log.warning("bad message from server ignored (%s, %d so far): %s", exc.code,
                            bad, exc)
            return
        decode_ms = (time.perf_counter() - arrival) * 1e3
        with self._lock:
            box = self._inbox
            if isinstance(msg, Frame):
                if box.frame is not None:
                    msg = merge_frames(box.frame, msg)
                    box.frames_merged += 1
                box.frame, box.frame_arrival, box.frame_decode_ms = msg, arrival, decode_ms
            elif isinstance(msg, Mesh):
                box.meshes.append(msg)
            elif isinstance(msg, Welcome):
                box.welcome = msg
                box.meshes.clear()  # meshes of an earlier session would be stale
            elif isinstance(msg, Swap):
                self._swap_id = max(self._swap_id, int(msg.frame_id))
                box.swap_id = self._swap_id
            elif isinstance(msg, Error):
                self.server_errors += 1
                log.warning("server error %s: %s", msg.code, msg.message)
