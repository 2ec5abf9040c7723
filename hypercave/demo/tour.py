"""Running the tour through the real pipeline: simulated walk -> server -> websocket -> viewer.

Each stop of the plan (`hypercave.demo.scenes.plan`) is served by its own `ServerThread` (the
server on its own event loop: the in-process simulated tracker on the `walk` script, mapping,
the 4D scene, the broadcaster) and drawn by a real client `Viewer` that connects to it over a
loopback websocket. Headless, the viewer renders into an EGL offscreen framebuffer and the tour
keeps a picture per scene (the contact sheet) and frames for an animated GIF; in a window, the
client's own glfw back end draws and the servers take turns on one port (the viewer reconnects
by itself, as it does when a real server restarts).
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hypercave.demo.pictures import animated_gif, contact_sheet, coverage, label
from hypercave.demo.scenes import DEMO_WALL, Stop, TourScene, plan, server_config

#: The first picture of a stop must come within this (shape builds are well under it).
FIRST_FRAME_TIMEOUT_S = 30.0


#: How long a scene's title shows on the window as the scene starts (s).
CAPTION_S = 4.0


class DemoError(RuntimeError):
    """The demo could not run (no EGL, a server that does not answer); says what to do."""


def demo_wall() -> Any:
    """The client Wall of the demo's virtual screen."""
    from client.offaxis import Wall

    return Wall("demo", DEMO_WALL["lower_left"], DEMO_WALL["lower_right"],
                DEMO_WALL["upper_left"])


@dataclass
class StopResult:
    """What one stop showed: pictures kept, frames, the figures of its server."""

    stop: Stop
    tile: Any = None  # PIL image for the contact sheet
    tile_coverage: float = 0.0
    coverages: list[float] = field(default_factory=list)
    presented: int = 0
    server_frames: int = 0
    samples: int = 0
    seconds: float = 0.0
    skipped_draws: int = 0


@dataclass
class TourResult:
    """The whole tour: the files written and the closing figures."""

    out_dir: Path
    sheet: Path | None
    gif: Path | None
    stops: list[StopResult]
    elapsed_s: float
    latencies_ms: list[float]

    @property
    def presented(self) -> int:
        """Frames the viewer presented, all stops together."""
        return sum(s.presented for s in self.stops)

    @property
    def server_frames(self) -> int:
        """Frames the servers published."""
        return sum(s.server_frames for s in self.stops)

    @property
    def tracker_rate_hz(self) -> float:
        """Tracker samples per second while the servers ran."""
        seconds = sum(s.seconds for s in self.stops)
        return sum(s.samples for s in self.stops) / seconds if seconds > 0 else 0.0

    def latency(self, q: float) -> float:
        """A percentile of the sensor-to-pixels latency in ms (nan when none)."""
        return float(np.percentile(self.latencies_ms, q)) if self.latencies_ms else math.nan

    def summary_lines(self) -> list[str]:
        """The closing summary, for the terminal."""
        scenes = len({s.stop.scene.key for s in self.stops})
        lines = [
            f"demo: {scenes} scenes in {self.elapsed_s:.1f} s; {self.presented} frames "
            f"presented by the viewer ({self.presented / max(self.elapsed_s, 1e-9):.1f}/s), "
            f"{self.server_frames} published by the server",
            f"tracker {self.tracker_rate_hz:.1f} Hz (simulated walk); latency sensor to pixels "
            f"p50 {self.latency(50):.1f} ms, p99 {self.latency(99):.1f} ms",
        ]
        skipped = sum(s.skipped_draws for s in self.stops)
        if skipped:
            lines.append(f"{skipped} draws skipped (the viewer could not draw an empty section)")
        if self.sheet is not None:
            lines.append(f"contact sheet: {self.sheet}")
        if self.gif is not None:
            lines.append(f"animation:     {self.gif}")
        return lines

    def as_dict(self) -> dict[str, Any]:
        """Plain data for summary.json (what scripts and tests read)."""
        return {
            "elapsed_s": self.elapsed_s, "presented": self.presented,
            "server_frames": self.server_frames, "tracker_rate_hz": self.tracker_rate_hz,
            "latency_p50_ms": self.latency(50), "latency_p99_ms": self.latency(99),
            "sheet": str(self.sheet) if self.sheet else None,
            "gif": str(self.gif) if self.gif else None,
            "stops": [{"scene": s.stop.scene.key, "label": s.stop.label,
                       "params": s.stop.params, "presented": s.presented,
                       "server_frames": s.server_frames, "tile_coverage": s.tile_coverage,
                       "min_coverage": min(s.coverages, default=0.0),
                       "max_coverage": max(s.coverages, default=0.0),
                       "skipped_draws": s.skipped_draws} for s in self.stops],
        }


class Progress:
    """A one-line progress bar on a terminal; one line per stop elsewhere (logs, CI)."""

    def __init__(self, total_s: float, stops: int, out: TextIO | None) -> None:
        self.total_s, self.stops, self.out = total_s, stops, out
        self.tty = bool(out is not None and out.isatty())
        self.done_s = 0.0
        self._last = 0.0

    def stop_started(self, index: int, stop: Stop) -> None:
        """A new stop; non-terminals get a line."""
        if self.out is not None and not self.tty:
            print(f"demo: [{index + 1}/{self.stops}] {stop.label}", file=self.out, flush=True)

    def update(self, index: int, stop: Stop, in_stop_s: float, force: bool = False) -> None:
        """Redraw the bar (at most 5 times a second)."""
        if not self.tty or self.out is None:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = min(1.0, (self.done_s + min(in_stop_s, stop.seconds)) / self.total_s)
        width = 28
        filled = int(round(frac * width))
        bar = "#" * filled + "-" * (width - filled)
        text = f"\r\x1b[2K[{bar}] {frac * 100:3.0f}% {index + 1}/{self.stops} {stop.label}"
        self.out.write(text[:160])
        self.out.flush()

    def stop_done(self, stop: Stop) -> None:
        """Account the stop's planned seconds."""
        self.done_s += stop.seconds

    def finish(self) -> None:
        """End the bar's line."""
        if self.tty and self.out is not None:
            self.out.write("\n")
            self.out.flush()


def _wait_first_frame(viewer: Any, off: Any, ctx: Any, server: Any) -> None:
    start = time.monotonic()
    while viewer.presented == 0 or not viewer.scene.objects:
        if time.monotonic() - start > FIRST_FRAME_TIMEOUT_S:
            problem = viewer.connection.last_problem or "no frames"
            raise DemoError(f"no picture from the server at {server.url} within "
                            f"{FIRST_FRAME_TIMEOUT_S:.0f} s ({problem})")
        if viewer.update() and viewer.has_pending_frame:
            _draw(viewer, off, ctx)
        else:
            time.sleep(0.002)


def _draw(viewer: Any, off: Any, ctx: Any) -> tuple[bool, bool]:
    """Draw and present one frame; (drawn, was a new server frame)."""
    import moderngl

    pending = viewer.has_pending_frame
    try:
        viewer.draw(off.fbo, off.size)
    except moderngl.Error:
        # The client cannot upload an empty mesh (a section that misses the object): skip it;
        # the next frame brings a new mesh that replaces it.
        return False, False
    ctx.finish()
    viewer.frame_presented()
    return True, pending


def run_stop(stop: Stop, ctx: Any, off: Any, *, index: int, progress: Progress,
             gif_frames: list, gif_fps: float, gif_size: tuple[int, int],
             latencies: list[float], max_fps: float = 30.0) -> StopResult:
    """Serve one stop, draw it through a real viewer, keep its pictures."""
    from PIL import Image

    from client.app import Viewer, ViewerSettings
    from server.app import ServerThread

    result = StopResult(stop)
    config = server_config(stop.scene, stop.params, size=off.size)
    progress.stop_started(index, stop)
    t_server = time.monotonic()
    server = ServerThread(config).start()
    viewer = None
    try:
        settings = ViewerSettings(server=server.url, wall=demo_wall(), size=off.size,
                                  name=f"demo-{stop.scene.key}")
        viewer = Viewer(ctx, settings).start()
        _wait_first_frame(viewer, off, ctx, server)
        start = time.monotonic()
        last_draw = last_grab = -math.inf
        best_dt = math.inf
        # Every stop gets at least a few pictures, however short the tour.
        while True:
            now = time.monotonic()
            t = now - start
            if t >= stop.seconds and len(result.coverages) >= 2:
                break
            progress.update(index, stop, t)
            if viewer.update() or now - last_draw > 0.1:
                if now - last_draw < 1.0 / max_fps:
                    time.sleep(max(0.0, 1.0 / max_fps - (now - last_draw)))
                drawn, fresh = _draw(viewer, off, ctx)
                last_draw = time.monotonic()
                if not drawn:
                    result.skipped_draws += 1
                    continue
                if fresh:
                    latency = (time.time() - viewer.scene.sensor_time) * 1e3
                    if 0 <= latency < 1e5:
                        latencies.append(latency)
                if last_draw - last_grab >= 1.0 / gif_fps:
                    last_grab = last_draw
                    pixels = off.read()
                    result.coverages.append(coverage(pixels))
                    picture = Image.fromarray(pixels)
                    gif_frames.append(label(picture.resize(gif_size, Image.Resampling.LANCZOS),
                                            stop.label, f"walk t = {t:4.1f} s"))
                    dt = abs(t - stop.scene.tile_at_s)
                    if dt < best_dt and result.coverages[-1] > 0.0:
                        best_dt = dt
                        result.tile, result.tile_coverage = picture, result.coverages[-1]
            else:
                time.sleep(0.001)
        result.presented = viewer.presented
    finally:
        if viewer is not None:
            viewer.close()
        app = server.app
        if app is not None:
            result.server_frames = app.counters.frames
            result.samples = app.counters.samples
        server.stop()
        result.seconds = time.monotonic() - t_server
        progress.stop_done(stop)
    return result


def _tile_for_scene(results: list[StopResult], size: tuple[int, int]) -> tuple[Any, float]:
    """One contact-sheet tile per scene: its picture, or a 2 x 2 strip of a sweep's steps."""
    from PIL import Image

    scene: TourScene = results[0].stop.scene
    pictures = [r.tile for r in results if r.tile is not None]
    if not pictures:
        return label(Image.new("RGB", size, (40, 0, 0)), scene.label, "no picture"), 0.0
    if len(results) == 1:
        r = results[0]
        return label(r.tile.resize(size), scene.label, scene.caption), r.tile_coverage
    w, h = size[0] // 2, size[1] // 2
    tile = Image.new("RGB", size)
    for i, r in enumerate(results[:4]):
        if r.tile is None:
            continue
        step = ", ".join(f"{k} = {v:g}" for k, v in scene.steps[r.stop.step].items())
        mini = label(r.tile.resize((w, h)), "", step)
        tile.paste(mini, ((i % 2) * w, (i // 2) * h))
    return (label(tile, scene.label, scene.caption),
            float(np.mean([r.tile_coverage for r in results])))


def run_headless_tour(scenes: list[TourScene], duration_s: float, out_dir: Path, *,
                      size: tuple[int, int] = (640, 360), gif_fps: float = 6.0,
                      gif_width: int = 320, progress_out: TextIO | None = sys.stderr,
                      sheet_name: str = "contact-sheet.png", gif_name: str = "walk.gif",
                      tiles_dir: Path | None = None) -> TourResult:
    """Tour `scenes` for about `duration_s` (plus shape builds), offscreen; write the pictures.

    `tiles_dir`: also write each scene's tile there as SCENE.png (the documentation's pictures).
    """
    from client.errors import ClientError
    from client.headless import Offscreen, create_headless_context

    stops = plan(scenes, duration_s)
    try:
        ctx = create_headless_context()
    except ClientError as exc:
        raise DemoError(str(exc)) from exc
    off = Offscreen(ctx, size, 4)
    progress = Progress(duration_s, len(stops), progress_out)
    gif_frames: list = []
    latencies: list[float] = []
    results: list[StopResult] = []
    t0 = time.monotonic()
    gif_size = (gif_width, int(round(gif_width * size[1] / size[0])))
    try:
        for i, stop in enumerate(stops):
            results.append(run_stop(stop, ctx, off, index=i, progress=progress,
                                    gif_frames=gif_frames, gif_fps=gif_fps, gif_size=gif_size,
                                    latencies=latencies))
            progress.update(i, stop, stop.seconds, force=True)
    finally:
        progress.finish()
        off.release()
        ctx.release()
    elapsed = time.monotonic() - t0
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tiles = []
    by_scene: dict[str, list[StopResult]] = {}
    for r in results:
        by_scene.setdefault(r.stop.scene.key, []).append(r)
    for key, rs in by_scene.items():
        tile, _ = _tile_for_scene(rs, size)
        tiles.append(tile)
        if tiles_dir is not None:
            Path(tiles_dir).mkdir(parents=True, exist_ok=True)
            tile.save(Path(tiles_dir) / f"{key}.png", optimize=True)
    sheet = contact_sheet(tiles, out_dir / sheet_name, columns=3 if len(tiles) > 4 else 2,
                          title="hypercave demo: the scenes of Murata & Hashimoto and "
                                "Hanson & Heng, seen through the server and a viewer")
    gif = animated_gif(gif_frames, out_dir / gif_name, gif_fps) if gif_frames else None
    result = TourResult(out_dir, sheet, gif, results, elapsed, latencies)
    (out_dir / "summary.json").write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result


def run_window_tour(scenes: list[TourScene], duration_s: float | None, *,
                    size: tuple[int, int] = (1280, 720), seconds_per_scene: float = 12.0,
                    out: TextIO = sys.stdout) -> int:
    """The tour in a glfw window (the client's window back end, keys and mouse included):
    the scenes' servers take turns on one loopback port, round and round, until the window
    closes (or `duration_s` passes). Returns the window's exit status."""
    from client.app import ViewerSettings
    from client.errors import ClientError
    from client.window import run_window
    from server.app import ServerThread

    per_scene = duration_s / len(scenes) if duration_s else seconds_per_scene
    stops = plan(scenes, per_scene * len(scenes))
    first = ServerThread(server_config(stops[0].scene, stops[0].params, size=size)).start()
    url = first.url
    listen = url.removeprefix("ws://")
    done = threading.Event()
    started = threading.Event()
    show: dict[str, Any] = {}  # the viewer's caption and the window's title, once it runs

    def on_viewer(viewer: Any, set_title: Any) -> None:
        show.update(viewer=viewer, set_title=set_title)
        started.set()

    def tour() -> None:
        server = first
        index = 0
        while not started.wait(0.05) and not done.is_set():
            pass  # the scenes' clock starts with the window
        while True:
            stop = stops[index % len(stops)]
            print(f"demo: {stop.label} ({stop.scene.caption})", file=out, flush=True)
            if show:  # the scene's title and its paper figure, as the contact sheet labels it
                show["viewer"].show_caption([stop.label, stop.scene.caption], CAPTION_S)
                show["set_title"](f"hypercave demo: {stop.label} ({stop.scene.source})")
            if done.wait(stop.seconds):
                break
            index += 1
            nxt = stops[index % len(stops)]
            server.stop()
            server = ServerThread(server_config(nxt.scene, nxt.params, listen=listen,
                                                size=size)).start()
        server.stop()

    thread = threading.Thread(target=tour, name="hypercave-demo-tour", daemon=True)
    thread.start()
    settings = ViewerSettings(server=url, wall=demo_wall(), size=size, name="demo-window")
    try:
        return run_window(settings, timeout_s=duration_s, out=out, on_viewer=on_viewer)
    except ClientError as exc:
        raise DemoError(f"{exc}; run `hypercave demo --headless` for pictures instead") from exc
    finally:
        done.set()
        thread.join(10.0)
