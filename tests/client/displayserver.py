"""A tiny real websocket server speaking the display protocol (built with protocol/display's
encoders), for the client's connection and window tests."""

from __future__ import annotations

import asyncio
import time

import numpy as np
from websockets.asyncio.server import serve

from protocol.display import (
    SUBPROTOCOL,
    DecodeStats,
    Frame,
    Head,
    Hello,
    Mesh,
    ObjectUpdate,
    Stats,
    Swap,
    ViewState,
    Welcome,
    decode,
    encode,
)

HEAD = np.array([0.0, 1.5, 1.0])
# A square facing the viewer on the front wall (z = -1.5), 1 m wide, centred at y = 1.5.
SQUARE = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], np.float32)


def square_mesh(revision: int = 1, colour=(255, 255, 255)) -> Mesh:
    """The square as a `mesh` message (uint8 colours, object-local positions)."""
    colors = np.tile(np.array([*colour, 255], np.uint8), (4, 1))
    return Mesh(object_id="square", revision=revision, cells=np.array([[0, 1, 2], [0, 2, 3]],
                np.uint32), positions=SQUARE, colors=colors, name="square")


def square_frame(frame_id: int, x: float = 0.0, revision: int = 1, tracking: str = "ok",
                 positions: np.ndarray | None = None) -> Frame:
    """A frame placing the square at (x, 1.5, -1.5) by a transform."""
    m = np.eye(4)
    m[:3, 3] = (x, 1.5, -1.5)
    now = time.time()
    view = ViewState(mode="projection", frame4=np.eye(4), eye_4d=np.array([0, 0, 0, 3.0]))
    return Frame(frame_id=frame_id, sensor_time=now, sent_time=now,
                 head=Head(position_m=HEAD, quaternion_wxyz=np.array([1.0, 0, 0, 0])),
                 view=view, eyes={"left": HEAD - [0.032, 0, 0], "right": HEAD + [0.032, 0, 0]},
                 objects=[ObjectUpdate(object_id="square", revision=revision, transform=m,
                                       positions=positions)],
                 tracking=tracking)


class TinyDisplayServer:
    """Answers hello with welcome and the square's mesh, then streams frames at `rate_hz`."""

    def __init__(self, rate_hz: float = 60.0, x: float = 0.0, tracking: str = "ok",
                 colour=(255, 255, 255), sync: bool = False, display_hz: float = 0.0) -> None:
        self.rate_hz = rate_hz
        self.sync = sync
        self.display_hz = display_hz  # what the welcome says each display is to hold
        self.swaps = True  # with sync: send a swap after each frame while this is True
        self.x = x
        self.tracking = tracking
        self.colour = colour
        self.port = 0
        self.hellos: list[Hello] = []
        self.stats: list[Stats] = []
        self.controls: list = []
        self.decode_stats = DecodeStats()
        self.frames_sent = 0
        self._server = None
        self.extra_before_mesh: list[bytes] = []

    async def start(self, port: int = 0) -> int:
        """Listen on 127.0.0.1 (port 0: any free one); return the port."""
        self._server = await serve(self._handler, "127.0.0.1", port, subprotocols=[SUBPROTOCOL],
                                   compression=None, max_size=2**25)
        self.port = self._server.sockets[0].getsockname()[1]
        return self.port

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    async def stop(self) -> None:
        """Close every connection and stop listening."""
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def _handler(self, ws) -> None:
        hello = decode(await ws.recv(), self.decode_stats)
        self.hellos.append(hello)
        await ws.send(encode(Welcome(server_version="test", client_id=len(self.hellos),
                                     role="display", scene="square",
                                     sync=self.sync, display_hz=self.display_hz)))
        for raw in self.extra_before_mesh:
            await ws.send(raw)
        await ws.send(encode(square_mesh(colour=self.colour)))
        reader = asyncio.create_task(self._read(ws))
        try:
            while True:
                self.frames_sent += 1
                await ws.send(encode(square_frame(self.frames_sent, self.x,
                                                  tracking=self.tracking)))
                if self.sync and self.swaps:
                    await ws.send(encode(Swap(frame_id=self.frames_sent, members=1)))
                await asyncio.sleep(1.0 / self.rate_hz)
        except Exception:  # the client went away or the server is stopping
            pass
        finally:
            reader.cancel()

    async def _read(self, ws) -> None:
        async for data in ws:
            msg = decode(data, self.decode_stats)
            if isinstance(msg, Stats):
                self.stats.append(msg)
            elif msg is not None:
                self.controls.append(msg)
