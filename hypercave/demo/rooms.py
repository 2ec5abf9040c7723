"""The shipped rooms on the simulated walk: the server staged by each room's files, the
simulated visitor on its floor, and every wall rendered headless by the real viewer at chosen
moments of the walk (for the documentation's pictures and the visitor's-view tests).

The walk is held at each moment (the script's clock stops there) until every wall has drawn
the frame of that moment, then resumes: the pictures are of exactly that moment, on any
machine, however slow its renderer.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simulators.motion import MotionScript, Poses, make_script

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


@dataclass(frozen=True)
class Room:
    """A shipped room: its server file (None: the built-in desk) and its viewers' file."""

    name: str
    server_file: Path | None
    client_file: Path


ROOMS = {
    "desk": Room("desk", None, DEPLOY / "desk.toml"),
    "murata": Room("murata", DEPLOY / "murata-server.toml", DEPLOY / "murata-screen.toml"),
    "cave": Room("cave", DEPLOY / "cave-server.toml", DEPLOY / "cave-4wall.toml"),
}


def room_server_config(room: Room, **overrides: Any) -> Any:
    """The room's server file on loopback with the simulated tracker (its own token and
    chassis are the installation's, not a test's)."""
    from server.config import ServerConfig, load_config

    cfg = load_config(room.server_file) if room.server_file else ServerConfig()
    return dataclasses.replace(cfg, listen="127.0.0.1:0", tracker="sim", control_token=None,
                               control_token_file=None, tracker_to_room={}, sync=False,
                               **overrides)


class HeldScript(MotionScript):
    """Another script whose clock stops at each of `stops` (script seconds) until `resume()`:
    the visitor stands still there, and the view settles on that moment's."""

    def __init__(self, inner: MotionScript, stops: list[float]) -> None:
        super().__init__(inner.sensors)
        self.inner, self.name = inner, inner.name
        self.stops = sorted(stops)
        self._lost = 0.0  # script seconds spent held
        self._lock = threading.Lock()
        self.held = threading.Event()  # set while the clock stands at a stop
        self._resume = False

    def poses(self, t: float) -> Poses:
        with self._lock:
            s = t - self._lost
            if self.stops and s >= self.stops[0]:
                stop = self.stops[0]
                if self._resume:
                    self._resume = False
                    self.held.clear()
                    self.stops.pop(0)
                    self._lost = t - stop
                else:
                    self.held.set()
                s = stop
            return self.inner.poses(s)

    def resume(self) -> None:
        """Walk on from the stop where the clock stands."""
        with self._lock:
            self._resume = True


def render_walk(room: Room, moments_s: list[float], *, width: int = 480,
                script: str | None = None, time_scale: float = 4.0, settle_s: float = 0.6,
                samples: int = 4, timeout_s: float = 60.0,
                **scene: Any) -> dict[float, dict[str, np.ndarray]]:
    """Every wall of `room` as the real viewer draws it headless (RGB arrays, `width` pixels
    wide and as high as the wall's shape asks) at each moment of the simulated walk (script
    seconds); `scene` overrides server settings (object_name, ...)."""
    from client.app import Viewer, ViewerSettings
    from client.config import load_config as load_client_config
    from client.headless import Offscreen, create_headless_context
    from server.app import ServerThread
    from server.tracking.simulated import SimulatedSource

    cfg = room_server_config(room, **scene)
    floor = cfg.staging().floor()
    held = HeldScript(make_script(script or ("seated" if floor.seated else "walk"),
                                  floor=floor), moments_s)
    source = SimulatedSource(held, rate_hz=cfg.rate_hz, time_scale=time_scale)
    client_cfg = load_client_config(room.client_file)
    server = ServerThread(cfg, source=source).start()
    ctx = create_headless_context()
    viewers, offs = {}, {}
    try:
        for name in client_cfg.walls:
            ws = client_cfg.wall(name)
            w = ws.wall
            size = (width, max(16, round(width * np.linalg.norm(np.subtract(w.upper_left,
                                                                             w.lower_left))
                                         / np.linalg.norm(np.subtract(w.lower_right,
                                                                      w.lower_left)))))
            settings = ViewerSettings(server=server.url, wall=ws.wall, stereo="mono",
                                      size=size, samples=samples, render=client_cfg.render,
                                      name=f"pictures-{name}")
            viewers[name] = Viewer(ctx, settings).start()
            offs[name] = Offscreen(ctx, size, samples)
        shots: dict[float, dict[str, np.ndarray]] = {}
        deadline = time.monotonic() + timeout_s
        for moment in sorted(moments_s):
            if not held.held.wait(max(0.0, deadline - time.monotonic())):
                raise TimeoutError(f"{room.name}: the walk did not reach {moment} s")
            settled = time.monotonic() + settle_s
            while time.monotonic() < settled:  # every wall takes the held moment's frames
                for v in viewers.values():
                    v.update()
                time.sleep(0.01)
            shots[moment] = {}
            for name, v in viewers.items():
                v.update()
                v.draw(offs[name].fbo, offs[name].size)
                ctx.finish()
                v.frame_presented()
                shots[moment][name] = offs[name].read().copy()
            held.resume()
            time.sleep(2.0 / cfg.rate_hz)
        return shots
    finally:
        for name, v in viewers.items():
            v.close()
            offs[name].release()
        ctx.release()
        server.stop()


def unfold(images: dict[str, np.ndarray], walls: dict[str, Any],
           background: tuple[int, int, int] = (24, 24, 28)) -> np.ndarray:
    """The walls' pictures laid out as the room unfolded into a cross: the wall the visitor
    faces (normal +z) in the middle, the side walls left and right of it, the floor below and a
    ceiling above (placed by each wall's normal). One wall: its picture."""
    from server.room import wall_normal

    if len(images) == 1:
        return next(iter(images.values()))
    cells = {}
    for name, image in images.items():
        n = wall_normal(walls[name])
        axis = int(np.argmax(np.abs(n)))
        cells[{(2, True): (1, 1), (0, True): (0, 1), (0, False): (2, 1), (1, True): (1, 2),
               (1, False): (1, 0), (2, False): (3, 1)}[(axis, bool(n[axis] > 0))]] = image
    h, w = max(i.shape[0] for i in images.values()), max(i.shape[1] for i in images.values())
    cols = 1 + max(c for c, _ in cells)
    out = np.empty((3 * h, cols * w, 3), np.uint8)
    out[...] = background
    for (c, r), image in cells.items():
        out[r * h:r * h + image.shape[0], c * w:c * w + image.shape[1]] = image
    rows = [r for _, r in cells]
    return out[min(rows) * h:(max(rows) + 1) * h]
