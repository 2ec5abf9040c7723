"""The viewer: connection, scene, renderer and stereo composed into one step per frame, and the
headless loop (EGL, N frames or until stopped, PNG screenshots, frame timing printed)."""

from __future__ import annotations

import logging
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import moderngl
import numpy as np

from client.connection import Connection
from client.controls import HELP_LINES
from client.errors import ClientError
from client.messages import SceneUpdater, merge_frames, walls_from_room
from client.offaxis import Wall
from client.quality import MeshProbe, RenderQuality, Rung, ScaledTarget, ladder
from client.renderer import Renderer, RenderOptions
from client.scene import ClientScene
from client.stereo import compose_frame
from protocol.display import Hello, Stats

log = logging.getLogger(__name__)

HELLO_EYE = {"mono": "mono", "left": "left", "right": "right"}


@dataclass
class ViewerSettings:
    """What one viewer shows and how: the server, the wall, the stereo mode, the look."""

    server: str
    wall: Wall
    wall_from_config: bool = True
    stereo: str = "mono"
    stereo_fallback: str = "side-by-side"
    eye_separation: float | None = None
    size: tuple[int, int] = (1280, 720)
    samples: int = 4
    hold_rate: bool = True  # the render quality steps down to hold the display period
    render: RenderOptions = field(default_factory=RenderOptions)
    name: str = ""
    control_token: str | None = None
    tls_ca: str | None = None  # wss://: the CA (or self-signed certificate) to trust, PEM

    def ssl_context(self) -> Any:
        """For a wss:// server: a context that checks its certificate against `tls_ca` (or
        the system's CAs); None for ws://. ClientError when the file cannot be loaded."""
        if not self.server.startswith("wss://"):
            return None
        import ssl

        try:
            return ssl.create_default_context(cafile=self.tls_ca)
        except (OSError, ssl.SSLError) as exc:
            raise ClientError(f"cannot load the CA file {self.tls_ca}: "
                              f"{getattr(exc, 'strerror', None) or exc}") from None

    def hello(self) -> Hello:
        """The hello this viewer sends on every (re)connection."""
        caps = ["mesh", "transform", "float16", "swap"]
        return Hello(client=self.name or f"{socket.gethostname()}-{self.wall.name}",
                     role="display", wall=self.wall.name,
                     eye=HELLO_EYE.get(self.stereo, "stereo"), capabilities=caps,
                     token=self.control_token)


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile of values (nan when empty)."""
    return float(np.percentile(values, q)) if values else float("nan")


class Viewer:
    """One screen's client: takes what arrived, updates the scene, draws a frame, reports it."""

    def __init__(self, ctx: moderngl.Context, settings: ViewerSettings,
                 connection: Connection | None = None) -> None:
        self.ctx = ctx
        self.settings = settings
        self.scene = ClientScene()
        self.updater = SceneUpdater(self.scene, legend=settings.render.legend)
        self.renderer = Renderer(ctx, settings.render)
        self.connection = connection or Connection(settings.server, settings.hello(),
                                                   ssl_context=settings.ssl_context())
        self.wall = settings.wall
        self.mode = settings.stereo
        self.show_help = False
        self.set_draw_buffer = None
        self.render_ms: list[float] = []
        self.arrival_to_pixels_ms: list[float] = []
        self.presented = 0
        self.dropped = 0
        self._held = None  # a frame waiting for its swap (--sync servers)
        self._pending: tuple[int, float, float] | None = None  # frame id, arrival, decode ms
        self._last_status: tuple | None = None  # so the first update draws the status
        self._caption: tuple[list[str], float] | None = None  # lines, shown until (perf s)
        self.quality = RenderQuality(ladder(settings.samples))
        self._target: ScaledTarget | None = None  # the eyes' framebuffer below the best rung
        self.probe = MeshProbe()
        self._probe_target: ScaledTarget | None = None
        self._size: tuple[int, int] = settings.size  # of the last frame drawn
        self._sync_ms = 0.0  # its upload

    def show_caption(self, lines: list[str], seconds: float = 4.0) -> None:
        """Show these lines at the top left of the picture for `seconds` (a scene's title and
        where it comes from, as it starts). Safe to call from another thread."""
        self._caption = (list(lines), time.perf_counter() + seconds)

    @property
    def caption(self) -> list[str] | None:
        """The caption's lines while it shows, else None."""
        c = self._caption
        return c[0] if c is not None and time.perf_counter() < c[1] else None

    def start(self) -> Viewer:
        """Start the connection thread."""
        self.connection.start()
        return self

    def update(self) -> bool:
        """Apply what arrived; True when there is something new to draw."""
        box = self.connection.take()
        changed = False
        if box.welcome is not None:
            self.updater.welcome(box.welcome)
            hz = float(box.welcome.display_hz)
            # the period the server's level of detail is sized for: this display holds it
            self.quality.period_ms = 1000.0 / hz if hz > 0 and self.settings.hold_rate \
                else None
            if not self.settings.wall_from_config:
                walls = walls_from_room(box.welcome.room)
                if self.wall.name in walls:
                    self.wall = walls[self.wall.name]
            changed = True
        for mesh in box.meshes:
            self.updater.mesh(mesh)
            changed = True
        self.dropped += box.frames_merged
        frame, arrival, decode_ms = box.frame, box.frame_arrival, box.frame_decode_ms
        if self.scene.server_info.get("sync"):
            if frame is not None:
                if self._held is not None:
                    frame = merge_frames(self._held[0], frame)
                    self.dropped += 1
                self._held = (frame, arrival, decode_ms)
            frame = None
            if self._held is not None and box.swap_id >= self._held[0].frame_id:
                frame, arrival, decode_ms = self._held
                self._held = None
        if frame is not None:
            self.updater.frame(frame)
            self._pending = (int(frame.frame_id), arrival, decode_ms)
            changed = True
        self.scene.connected = box.connected
        status = (box.connected, self.scene.tracking)
        if status != self._last_status:
            self._last_status = status
            changed = True
        return changed

    @property
    def has_pending_frame(self) -> bool:
        """True when the next draw shows a server frame not yet presented."""
        return self._pending is not None

    def draw(self, fbo: moderngl.Framebuffer, size: tuple[int, int]) -> None:
        """Upload what changed and draw the whole frame (every eye pass) into `fbo`."""
        t0 = time.perf_counter()
        self.renderer.sync(self.scene)
        self._sync_ms = (time.perf_counter() - t0) * 1e3
        self._size = size
        compose_frame(self.renderer, self.scene, self.wall, self.mode, fbo, size,
                      self.settings.eye_separation, HELP_LINES if self.show_help else None,
                      self.set_draw_buffer, self._eyes_target(size))
        caption = self.caption
        if caption and not self.show_help:
            self.renderer.draw_text(fbo, (0, 0, size[0], size[1]), caption, "top-left", 22)
        self._draw_start = t0

    def _eyes_target(self, size: tuple[int, int]) -> ScaledTarget | None:
        """Where the eyes are drawn at the quality's rung: None (the window itself) at the best
        one, and always in quad-buffer stereo (the window's own back buffers)."""
        if self.quality.index == 0 or self.mode == "quad-buffer":
            if self._target is not None:
                self._target.release()
            self._target = None
        else:
            self._target = self._fitted(self._target, size, self.quality.rung)
        return self._target

    def _fitted(self, target: ScaledTarget | None, size: tuple[int, int], rung: Rung
                ) -> ScaledTarget:
        """`target` where it is the one for `size` at `rung`, else a new one (the old freed)."""
        if target is not None and target.fits(size, rung):
            return target
        if target is not None:
            target.release()
        return ScaledTarget(self.ctx, size, rung)

    def frame_presented(self) -> None:
        """Call once the frame's pixels are done (after finish/read or swap): timing and stats."""
        now = time.perf_counter()
        render_ms = (now - self._draw_start) * 1e3
        self.render_ms.append(render_ms)
        stepped = self.quality.frame(render_ms, now)
        if stepped:
            log.info("render quality: %s (frames of %.1f ms against a %.1f ms period)",
                     self.quality.rung.label(), render_ms, self.quality.period_ms or 0.0)
        adapting = stepped or self.quality.adapting(now)
        if self._pending is None:
            return
        frame_id, arrival, decode_ms = self._pending
        self._pending = None
        self.presented += 1
        self.arrival_to_pixels_ms.append((now - arrival) * 1e3)
        latency = (time.time() - self.scene.sensor_time) * 1e3
        self.connection.send(Stats(frame_id=frame_id, presented=True,
                                   latency_ms=latency if 0 <= latency < 1e6 else None,
                                   decode_ms=decode_ms, render_ms=render_ms,
                                   dropped=self.dropped, adapting=adapting,
                                   mesh_ms=self.probe.mesh_ms(now)))
        if self.probe.due(self.quality, now):
            self._probe(now)

    def _probe(self, now: float) -> None:
        """Draw the eyes once more into next to no pixels, timed: with the upload, the part of
        a frame its pixels do not cost (`MeshProbe`)."""
        tiny = self._probe_target = self._fitted(self._probe_target, self._size,
                                                 Rung(0, 1.0 / self.probe.shrink))
        # the same passes as the frame's (quad-buffer's two eyes side by side)
        mode = "side-by-side" if self.mode == "quad-buffer" else self.mode
        t0 = time.perf_counter()
        compose_frame(self.renderer, self.scene, self.wall, mode, tiny.fbo, tiny.size,
                      self.settings.eye_separation)
        self.ctx.finish()
        self.probe.measured((time.perf_counter() - t0) * 1e3 + self._sync_ms, now)

    def timing_line(self) -> str:
        """One line of frame timing for the terminal."""
        return (f"frames {self.presented}  render p50 {percentile(self.render_ms, 50):.2f} ms "
                f"p99 {percentile(self.render_ms, 99):.2f} ms  arrival->pixels p50 "
                f"{percentile(self.arrival_to_pixels_ms, 50):.2f} ms p99 "
                f"{percentile(self.arrival_to_pixels_ms, 99):.2f} ms  skipped {self.dropped}  "
                f"{self.quality.rung.label()}  "
                f"{'connected' if self.scene.connected else 'waiting for server'}"
                f"  tracking {self.scene.tracking}")

    def close(self) -> None:
        """Stop the connection and free GL objects."""
        self.connection.stop()
        for target in (self._target, self._probe_target):
            if target is not None:
                target.release()
        self._target = self._probe_target = None
        self.renderer.release()


def run_headless(settings: ViewerSettings, frames: int = 0, screenshot: str | None = None,
                 timeout_s: float | None = None, status_every_s: float = 1.0,
                 out=None) -> int:
    """Render server frames offscreen until `frames` were presented (0: until interrupted).

    Returns 0 when the frames were presented, 1 when `timeout_s` passed first. The screenshot
    (the last picture) is written either way, so a run without a server shows why.
    """
    from client.headless import Offscreen, create_headless_context
    from client.stereo import resolve_mode

    out = out or sys.stdout

    ctx = create_headless_context()
    mode, message = resolve_mode(settings.stereo, settings.stereo_fallback, False)
    if message:
        print(message, file=sys.stderr)
    off = Offscreen(ctx, settings.size, settings.samples)
    viewer = Viewer(ctx, settings).start()
    viewer.mode = mode
    start = last_status = time.perf_counter()
    last_draw = 0.0
    try:
        while frames <= 0 or viewer.presented < frames:
            now = time.perf_counter()
            if timeout_s is not None and now - start > timeout_s:
                break
            new = viewer.update()
            if new or now - last_draw > 0.1:  # idle screens still show their status
                viewer.draw(off.fbo, off.size)
                ctx.finish()
                viewer.frame_presented()
                last_draw = time.perf_counter()
            else:
                time.sleep(0.0005)
            if status_every_s and now - last_status >= status_every_s:
                print(viewer.timing_line(), file=out, flush=True)
                last_status = now
        if screenshot:
            path = off.save_png(screenshot)
            print(f"screenshot: {path}", file=out)
        print(viewer.timing_line(), file=out, flush=True)
        return 0 if frames <= 0 or viewer.presented >= frames else 1
    finally:
        viewer.close()
        off.release()
        ctx.release()

