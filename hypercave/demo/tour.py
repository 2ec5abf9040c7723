"""Running the tour through the real pipeline, each part in a process of its own, as an
installation runs it: the simulated chassis (`hypercave simulate`, TCP), one server per stop
(`hypercave serve`, the tracker client, mapping, the 4D scene, the websocket), and the viewer
(`hypercave.demo.screen`, a real client `Viewer` over a loopback websocket).

The chassis runs the whole tour on the `walk` script, which starts over each time a server
starts its stream, so every stop begins at the walk's home point. Each stop of the plan
(`hypercave.demo.scenes.plan`) is a server process of its own, configured by a TOML file the
tour writes (a stop's object parameters, as the superquadric's g, are fixed while a server
runs); the next stop's server starts as the previous one stops. Headless, the viewer draws
offscreen (EGL) and keeps a picture per stop (the contact sheet) and frames for an animated
GIF; in a window, the client's own glfw back end draws and the servers take turns on one port
(the viewer reconnects by itself, as it does when a real server restarts). A child that dies
ends the tour (`processes.ChildDied`): the others are stopped, none is left behind.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hypercave.demo.pictures import contact_sheet, label
from hypercave.demo.processes import (
    Child,
    ChildDied,
    DemoError,
    Processes,
    command_argv,
    interrupted_by_signals,
)
from hypercave.demo.scenes import (
    DEMO_REFRESH_HZ,
    DEMO_WALL,
    Stop,
    TourScene,
    plan,
    server_tables,
    toml_text,
)

__all__ = ["DemoError", "TourResult", "run_headless_tour", "run_window_tour"]

#: A server must listen within this (its shapes are built after it listens).
LISTEN_TIMEOUT_S = 60.0
#: A stop's first picture must come within this (the screen gives up after 30 s itself).
FIRST_FRAME_TIMEOUT_S = 40.0
#: With `level_first`, a stop's server must have its level of detail within this (else the
#: stop starts anyway).
LEVEL_TIMEOUT_S = 60.0
#: The viewer must have its GL context (or window) within this.
READY_TIMEOUT_S = 30.0
TRACKER_RATE_HZ = 80.0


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
    seconds: float = 0.0  # the server's lifetime (tracker rate: samples / seconds)
    skipped_draws: int = 0
    latencies_ms: list[float] = field(default_factory=list)  # sensor -> pixels, per frame
    shown_s: float = 0.0  # from the stop's first picture to its end
    resolution: int | None = None  # the server's level of detail at the end of the stop
    error_px: float | None = None  # and its on-screen error
    lod_bound: str | None = None  # and why that level (server.lod.LevelPolicy.bound)
    triangles: int = 0  # what the viewer held when it kept the tile
    server_pid: int = 0

    @property
    def frames_per_s(self) -> float:
        """Frames presented per second while the stop showed."""
        return self.presented / self.shown_s if self.shown_s > 0 else 0.0

    def latency(self, q: float) -> float:
        """A percentile of this stop's sensor-to-pixels latency in ms (nan when none)."""
        return _percentile(self.latencies_ms, q)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


@dataclass
class TourResult:
    """The whole tour: the files written and the closing figures."""

    out_dir: Path
    sheet: Path | None
    gif: Path | None
    stops: list[StopResult]
    elapsed_s: float
    processes: dict[str, Any] = field(default_factory=dict)  # who ran, by pid

    @property
    def latencies_ms(self) -> list[float]:
        """Every presented frame's sensor-to-pixels latency, all stops together."""
        return [v for s in self.stops for v in s.latencies_ms]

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
        return _percentile(self.latencies_ms, q)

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
            "processes": self.processes,
            "stops": [{"scene": s.stop.scene.key, "label": s.stop.label,
                       "params": s.stop.params, "presented": s.presented,
                       "server_frames": s.server_frames, "tile_coverage": s.tile_coverage,
                       "min_coverage": min(s.coverages, default=0.0),
                       "max_coverage": max(s.coverages, default=0.0),
                       "skipped_draws": s.skipped_draws, "frames_per_s": s.frames_per_s,
                       "latency_p50_ms": s.latency(50), "latency_p99_ms": s.latency(99),
                       "resolution": s.resolution, "error_px": s.error_px,
                       "lod_bound": s.lod_bound,
                       "triangles": s.triangles, "server_pid": s.server_pid}
                      for s in self.stops],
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


def _tile_for_scene(results: list[StopResult], size: tuple[int, int]) -> tuple[Any, float]:
    """One contact-sheet tile per scene: its picture, or a 2 x 2 strip of a sweep's steps."""
    from PIL import Image

    scene: TourScene = results[0].stop.scene
    caption = scene.caption + _level_note(results)
    pictures = [r.tile for r in results if r.tile is not None]
    if not pictures:
        return label(Image.new("RGB", size, (40, 0, 0)), scene.label, "no picture"), 0.0
    if len(results) == 1:
        r = results[0]
        return label(r.tile.resize(size), scene.label, caption), r.tile_coverage
    w, h = size[0] // 2, size[1] // 2
    tile = Image.new("RGB", size)
    for i, r in enumerate(results[:4]):
        if r.tile is None:
            continue
        step = ", ".join(f"{k} = {v:g}" for k, v in scene.steps[r.stop.step].items())
        mini = label(r.tile.resize((w, h)), "", step)
        tile.paste(mini, ((i % 2) * w, (i // 2) * h))
    return (label(tile, scene.label, caption),
            float(np.mean([r.tile_coverage for r in results])))


def _level_note(results: list[StopResult]) -> str:
    """What the caption adds when a stop's mesh is coarser than the error bound asks: why
    (the viewer's frame budget, or max_cells) and the worst on-screen error."""
    bounds = {r.lod_bound for r in results}
    worst = max((r.error_px or 0.0 for r in results), default=0.0)
    if "budget" in bounds:
        return f"; budget-bound, {worst:.0f} px"
    if "cells" in bounds:
        return f"; max_cells-bound, {worst:.0f} px"
    return ""


class Installation:
    """The tour's processes: the chassis, the viewer, and one server per stop, with the files
    that configure them in `folder`."""

    def __init__(self, procs: Processes, folder: Path, size: tuple[int, int],
                 scene_keys: dict[str, Any] | None = None) -> None:
        self.procs, self.folder, self.size = procs, folder, size
        self.scene_keys = scene_keys
        room = folder / "room.toml"  # the walls the chassis' visitor walks in front of
        room.write_text(toml_text({"walls": {"demo": {**DEMO_WALL, "size": list(size)}}}))
        self.chassis = procs.start("chassis", command_argv(
            "simulate", "--host", "127.0.0.1", "--port", "0", "--config", str(room),
            "--script", "walk", "--script-clock", "stream", "--rate", f"{TRACKER_RATE_HZ:g}",
            "--announce"))
        ready = procs.wait_event(self.chassis, "listening", READY_TIMEOUT_S)
        self.tracker = f"tcp://127.0.0.1:{ready['port']}"
        # who ran, each by the pid it reports itself
        self.pids: dict[str, Any] = {"chassis": ready["pid"], "servers": []}

    def start_server(self, index: int, stop: Stop, listen: str = "127.0.0.1:0") -> Child:
        """Start the server of one stop (it says when it listens: `listening`)."""
        path = self.folder / f"stop-{index}.toml"
        path.write_text(toml_text(server_tables(
            stop.scene, stop.params, tracker=self.tracker, listen=listen, size=self.size,
            rate_hz=TRACKER_RATE_HZ, scene_keys=self.scene_keys)))
        return self.procs.start("server", command_argv(
            "serve", "--config", str(path), "--light", stop.scene.lighting, "--log-json",
            "--announce"))

    def listening(self, server: Child) -> str:
        """The server's ws:// address, once it listens."""
        ready = self.procs.wait_event(server, "listening", LISTEN_TIMEOUT_S)
        self.pids["servers"].append(ready["pid"])
        return ready["url"]

    def at_level(self, server: Child) -> None:
        """Wait until the server has computed a frame after its first (that one comes from
        the walk's first sample, while the new process builds its shapes) and is building no
        level of detail (a quick mesh counts as building: its level is on the way)."""
        deadline = time.monotonic() + LEVEL_TIMEOUT_S
        while time.monotonic() < deadline:
            figures = server.figures or {}
            if figures.get("frame_id", -1) >= 1 and not figures.get("building", True):
                return
            self.procs.next_event(server, 0.05)

    def stop_server(self, server: Child, result: StopResult) -> None:
        """Stop a stop's server and keep its figures (frames, samples, level of detail)."""
        self.procs.stop(server)
        for event in server.take_events():
            if event.get("event") == "stopped":
                result.server_frames = int(event["frames"])
                result.samples = int(event["samples"])
                result.seconds = float(event["seconds"])
        figures = server.figures or {}
        result.resolution = figures.get("resolution")
        result.error_px = figures.get("error_px")
        result.lod_bound = figures.get("lod_bound")
        result.server_pid = server.pid

    def viewer_ready(self, viewer: Child) -> None:
        """Wait until the viewer has its GL context (or window)."""
        self.pids["viewer"] = self.procs.wait_event(viewer, "ready", READY_TIMEOUT_S)["pid"]

    def processes(self) -> dict[str, Any]:
        """Who ran (the demo, the chassis, the viewer, every server), by pid."""
        import os

        return {"demo": os.getpid(), **self.pids}


def run_headless_tour(scenes: list[TourScene], duration_s: float, out_dir: Path, *,
                      size: tuple[int, int] = (640, 360), gif_fps: float = 6.0,
                      gif_width: int = 320, progress_out: TextIO | None = sys.stderr,
                      sheet_name: str = "contact-sheet.png", gif_name: str = "walk.gif",
                      tiles_dir: Path | None = None, bare: bool = False,
                      max_fps: float = DEMO_REFRESH_HZ, level_first: bool = False,
                      scene_keys: dict[str, Any] | None = None) -> TourResult:
    """Tour `scenes` for about `duration_s` (plus shape builds), offscreen; write the pictures.

    `tiles_dir`: also write each scene's tile there as SCENE.png (the documentation's pictures).
    `bare`: the viewer takes every frame and draws none (no pictures): the pipeline alone.
    `max_fps`: the viewer presents at most this often; `scene_keys`: [scene] keys for every
    server (a bench forces a level of detail). `level_first`: each stop waits for its server's
    level of detail before the viewer comes (the documentation's pictures, of the level and
    not of the quick mesh; a demo does not wait: the viewer's reports choose the level).
    """
    stops = plan(scenes, duration_s)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    progress = Progress(duration_s, len(stops), progress_out)
    results: list[StopResult] = []
    gif = None
    with (tempfile.TemporaryDirectory(prefix="hypercave-demo-") as tmp,
          interrupted_by_signals(), Processes(Path(tmp)) as procs):
        folder = Path(tmp)
        place = Installation(procs, folder, size, scene_keys)
        argv = [sys.executable, "-m", "hypercave.demo.screen", "--headless",
                "--size", f"{size[0]}x{size[1]}", "--out", str(folder), "--max-fps",
                f"{max_fps:g}", "--gif-fps", f"{gif_fps:g}", "--gif-width", str(gif_width)]
        screen = procs.start("viewer", argv + (["--bare"] if bare else []), stdin=True)
        place.viewer_ready(screen)
        t0 = time.monotonic()
        try:
            server = place.start_server(0, stops[0])
            for i, stop in enumerate(stops):
                result = StopResult(stop)
                progress.stop_started(i, stop)
                url = place.listening(server)
                if level_first:
                    place.at_level(server)
                screen.send({"cmd": "stop", "index": i, "url": url,
                             "name": stop.scene.key, "label": stop.label,
                             "seconds": stop.seconds, "tile_at_s": stop.scene.tile_at_s})
                procs.wait_event(screen, "first_frame", FIRST_FRAME_TIMEOUT_S)
                shown = time.monotonic()
                done = None
                while done is None:
                    event = procs.next_event(screen, 0.1)
                    if event is not None and event.get("event") == "stop_done":
                        done = event
                    progress.update(i, stop, time.monotonic() - shown)
                # the next stop's server starts (imports, shapes) while this one stops
                following = place.start_server(i + 1, stops[i + 1]) \
                    if i + 1 < len(stops) else None
                place.stop_server(server, result)
                _viewer_figures(result, done)
                results.append(result)
                progress.stop_done(stop)
                progress.update(i, stop, stop.seconds, force=True)
                server = following
        finally:
            progress.finish()
        elapsed = time.monotonic() - t0
        screen.stopping = True  # it ends by itself once the GIF is written
        screen.send({"cmd": "finish", "gif": None if bare else str(out_dir / gif_name)})
        written = procs.wait_event(screen, "finished", 120.0)["gif"]
        gif = Path(written) if written else None
        processes = place.processes()
        for r in results:  # the tiles live in the run's folder: read before it goes
            if r.tile is not None:
                with _open_image(r.tile) as picture:
                    r.tile = picture.convert("RGB")
    sheet = None if bare else _write_pictures(results, size, out_dir / sheet_name, tiles_dir)
    result = TourResult(out_dir, sheet, gif, results, elapsed, processes)
    (out_dir / "summary.json").write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result


def _open_image(path: str) -> Any:
    from PIL import Image

    return Image.open(path)


def _viewer_figures(result: StopResult, done: dict[str, Any]) -> None:
    """What the viewer reported for the stop, onto its result."""
    result.presented = int(done["presented"])
    result.latencies_ms = [float(v) for v in done["latencies_ms"]]
    result.coverages = [float(v) for v in done["coverages"]]
    result.skipped_draws = int(done["skipped_draws"])
    result.shown_s = float(done["seconds"])
    result.tile = done["tile"]  # a path until the tour reads it
    result.tile_coverage = float(done["tile_coverage"])
    result.triangles = int(done["triangles"])


def _write_pictures(results: list[StopResult], size: tuple[int, int], sheet_path: Path,
                    tiles_dir: Path | None) -> Path:
    """The contact sheet (a tile per scene), and each tile in `tiles_dir` when given."""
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
    return contact_sheet(tiles, sheet_path, columns=3 if len(tiles) > 4 else 2,
                         title="hypercave demo: the scenes of Murata & Hashimoto and "
                               "Hanson & Heng, seen through the server and a viewer")


def run_window_tour(scenes: list[TourScene], duration_s: float | None, *,
                    size: tuple[int, int] = (1280, 720), seconds_per_scene: float = 12.0,
                    out: TextIO = sys.stdout, scene_keys: dict[str, Any] | None = None) -> int:
    """The tour in a glfw window (the client's window back end, keys and mouse included):
    the scenes' servers take turns on one loopback port, round and round, until the window
    closes (or `duration_s` passes); `scene_keys`: [scene] keys for every server. Returns 0
    once the window has closed."""
    per_scene = duration_s / len(scenes) if duration_s else seconds_per_scene
    stops = plan(scenes, per_scene * len(scenes))
    with (tempfile.TemporaryDirectory(prefix="hypercave-demo-") as tmp,
          interrupted_by_signals(), Processes(Path(tmp)) as procs):
        place = Installation(procs, Path(tmp), size, scene_keys)
        server = place.start_server(0, stops[0])
        url = place.listening(server)
        argv = [sys.executable, "-m", "hypercave.demo.screen", "--server", url,
                "--size", f"{size[0]}x{size[1]}"]
        screen = procs.start("viewer", argv + (["--timeout", f"{duration_s:g}"]
                                               if duration_s else []), stdin=True)

        def relay(seconds: float) -> None:
            """Print what the window says for `seconds` (ChildDied when a child ends)."""
            deadline = time.monotonic() + seconds
            while (left := deadline - time.monotonic()) > 0:
                event = procs.next_event(screen, left)
                if event is not None and event.get("event") == "say":
                    print(event["text"], file=out, flush=True)

        try:
            place.viewer_ready(screen)  # the scenes' clock starts with the window
            index = 0
            while True:
                stop = stops[index % len(stops)]
                print(f"demo: {stop.label} ({stop.scene.caption})", file=out, flush=True)
                # the scene's title and its paper figure, as the contact sheet labels it
                screen.send({"cmd": "caption", "lines": [stop.label, stop.scene.caption],
                             "title": f"hypercave demo: {stop.label} ({stop.scene.source})"})
                relay(stop.seconds)
                index += 1
                procs.stop(server)  # the port is free again before the next one listens
                server = place.start_server(index, stops[index % len(stops)],
                                            listen=url.removeprefix("ws://"))
                place.listening(server)
        except ChildDied as died:
            if died.child is not screen or died.status != 0:
                raise
            for event in screen.take_events():  # its last words: the closing timing line
                if event.get("event") == "say":
                    print(event["text"], file=out, flush=True)
            return 0
