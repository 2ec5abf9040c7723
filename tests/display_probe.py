"""`DisplayProbe`: a minimal display-protocol client (asyncio websockets) for tests, benchmarks
and monitors. It keeps what a screen would keep (the meshes and the newest positions of every
object) without drawing anything; the real renderer is `client/`.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol.display import (
    MAX_MESSAGE_BYTES,
    SUBPROTOCOL,
    DecodeStats,
    Error,
    Frame,
    Hello,
    Mesh,
    Session,
    Stats,
    Status,
    Swap,
    Welcome,
)


@dataclass
class ReceivedFrame:
    """One frame as the probe saw it: when it arrived and was decoded (wall clock, seconds)."""

    frame: Frame
    received: float
    decoded: float

    @property
    def latency_ms(self) -> float:
        """Sensor packet arrival at the server to decoded here, in ms (same machine's clock)."""
        return (self.decoded - self.frame.sensor_time) * 1000.0


@dataclass
class ProbeState:
    """Everything the probe has received."""

    welcome: Welcome | None = None
    meshes: dict[str, Mesh] = field(default_factory=dict)
    positions: dict[str, np.ndarray] = field(default_factory=dict)
    transforms: dict[str, np.ndarray] = field(default_factory=dict)
    frames: list[ReceivedFrame] = field(default_factory=list)  # the newest `keep_frames`
    frame_ids: list[int] = field(default_factory=list)  # every frame received, in order
    frame_times: list[float] = field(default_factory=list)  # when each arrived (wall clock)
    errors: list[Error] = field(default_factory=list)
    swaps: list[Swap] = field(default_factory=list)
    statuses: list[Status] = field(default_factory=list)
    mismatched: int = 0  # frames whose revision or vertex count did not fit the mesh held
    decode_stats: DecodeStats = field(default_factory=DecodeStats)


class DisplayProbe:
    """Connects, says hello, and records what arrives; `report` sends `stats` per frame."""

    def __init__(
        self,
        url: str,
        name: str = "probe",
        role: str = "display",
        *,
        token: str | None = None,
        capabilities: Sequence[str] = (),
        wall: str | None = None,
        eye: str = "mono",
        report: bool = False,
        render_ms: float | None = None,
        adapting: bool = False,
        keep_frames: int = 100_000,
        ssl: Any = None,
    ) -> None:
        self.url = url
        self.ssl = ssl  # wss://: the context checking the server's certificate
        self.hello = Hello(client=name, role=role, wall=wall, eye=eye,
                           capabilities=list(capabilities), token=token)
        self.report = report
        self.render_ms = render_ms  # what its `stats` say each draw took (a slow display)
        self.adapting = adapting  # and whether it is lowering its own render quality
        self.keep_frames = keep_frames
        self.state = ProbeState()
        self.session = Session("client", stats=self.state.decode_stats)
        self.ws: Any = None
        self._reader: asyncio.Task | None = None
        self._new = asyncio.Condition()

    async def connect(self, timeout: float = 5.0) -> Welcome:
        """Open the websocket (hypercave.v1, no compression), send hello, wait for welcome."""
        from websockets.asyncio.client import connect

        tls = {"ssl": self.ssl} if self.ssl is not None else {}
        self.ws = await connect(self.url, subprotocols=[SUBPROTOCOL], compression=None,
                                max_size=MAX_MESSAGE_BYTES, open_timeout=timeout, **tls)
        self.session = Session("client", stats=self.state.decode_stats)  # one per connection
        await self.ws.send(self.session.send(self.hello))
        self._reader = asyncio.create_task(self._read_loop())
        await self.wait_for(lambda s: s.welcome is not None or s.errors, timeout)
        if self.state.welcome is None:
            raise ConnectionError(f"no welcome from {self.url}: {self.state.errors}")
        return self.state.welcome

    async def close(self) -> None:
        """Close the connection and stop reading."""
        if self.ws is not None:
            await self.ws.close()
        if self._reader is not None:
            self._reader.cancel()
            try:
                await self._reader
            except (asyncio.CancelledError, Exception):
                pass

    async def __aenter__(self) -> DisplayProbe:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def send(self, message: Any) -> None:
        """Send one message (the session checks it may go now)."""
        await self.ws.send(self.session.send(message))

    async def send_raw(self, data: bytes | str) -> None:
        """Send arbitrary bytes (or text): for tests of malformed input."""
        await self.ws.send(data)

    async def wait_for(self, predicate, timeout: float = 5.0) -> bool:
        """Wait until predicate(state) is true; False on timeout."""
        async def waiter() -> None:
            async with self._new:
                await self._new.wait_for(lambda: predicate(self.state))

        try:
            await asyncio.wait_for(waiter(), timeout)
            return True
        except TimeoutError:
            return False

    def pause_reading(self) -> None:
        """Stop reading the socket (a stalled screen): the server's slot must absorb it."""
        self.ws.transport.pause_reading()

    def geometry(self, object_id: str) -> np.ndarray | None:
        """The newest positions of an object, as a screen would draw them."""
        return self.state.positions.get(object_id)

    async def _read_loop(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            async for data in self.ws:
                received = time.time()
                message = self.session.receive(data)
                decoded = time.time()
                await self._apply(message, received, decoded)
        except ConnectionClosed:
            pass

    async def _apply(self, message: Any, received: float, decoded: float) -> None:
        s = self.state
        if isinstance(message, Welcome):
            s.welcome = message
        elif isinstance(message, Mesh):
            s.meshes[message.object_id] = message
            s.positions[message.object_id] = message.positions
        elif isinstance(message, Frame):
            for obj in message.objects:
                mesh = s.meshes.get(obj.object_id)
                if mesh is None or mesh.revision != obj.revision:
                    s.mismatched += 1
                    continue
                if obj.positions is not None:
                    if len(obj.positions) != len(mesh.positions):
                        s.mismatched += 1
                        continue
                    s.positions[obj.object_id] = obj.positions
                if obj.transform is not None:
                    s.transforms[obj.object_id] = obj.transform
            s.frames.append(ReceivedFrame(message, received, decoded))
            s.frame_ids.append(message.frame_id)
            s.frame_times.append(received)
            if len(s.frames) > self.keep_frames:
                del s.frames[: len(s.frames) - self.keep_frames]
            if self.report:
                await self.ws.send(self.session.send(Stats(
                    frame_id=message.frame_id, presented=True,
                    latency_ms=max(0.0, (decoded - message.sensor_time) * 1000.0),
                    decode_ms=(decoded - received) * 1000.0, render_ms=self.render_ms,
                    adapting=self.adapting,
                )))
        elif isinstance(message, Swap):
            s.swaps.append(message)
        elif isinstance(message, Status):
            s.statuses.append(message)
        elif isinstance(message, Error):
            s.errors.append(message)
        async with self._new:
            self._new.notify_all()
