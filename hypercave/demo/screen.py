"""The demo's screen: a real viewer in a process of its own, driven by the tour over stdin.

`python -m hypercave.demo.screen --headless` draws the tour's stops offscreen (EGL), one after
the other as the tour names them (a JSON line per stop on stdin: the server's URL, the stop's
seconds, the moment its tile shows), and answers in JSON lines on stdout: "ready", the stop's
"first_frame", then "stop_done" with its figures (frames presented, the sensor-to-pixels
latencies measured here, against the sample time each frame carries) and its tile (a PNG in
--out); "finish" writes the walk's GIF. `--bare` takes the same frames over the same socket and
presents each without drawing it: the pipeline's own share, beside the renderer's.

Without --headless it is the client's window back end (keys, mouse, reconnecting by itself as
the tour's servers take turns on one port), with the captions and titles the tour sends; what
the window prints comes back as "say" events. This is not `hypercave view`: the pictures, the
captions and the per-stop figures are the tour's, not an installation screen's.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from hypercave.demo.pictures import animated_gif, coverage, label
from hypercave.demo.processes import DemoError, die_with_parent
from hypercave.demo.scenes import DEMO_REFRESH_HZ, DEMO_WALL

#: The first picture of a stop must come within this (shape builds are well under it).
FIRST_FRAME_TIMEOUT_S = 30.0
#: How long a scene's title shows on the window as the scene starts (s).
CAPTION_S = 4.0
#: A contact sheet tile whose object covers this share of it shows a wall of colour, not the
#: object: another moment of the stop is taken where there is one.
TILE_FULL_COVERAGE = 0.8


def emit(event: str, **fields: Any) -> None:
    """One event line on stdout for the tour."""
    print(json.dumps({"event": event, **fields}), flush=True)


def demo_wall() -> Any:
    """The client Wall of the demo's virtual screen."""
    from client.offaxis import Wall

    return Wall("demo", DEMO_WALL["lower_left"], DEMO_WALL["lower_right"],
                DEMO_WALL["upper_left"])


def bare_viewer_class() -> type:
    """A Viewer that takes every frame (decode, scene update, stats) and draws none of it."""
    from client.app import Viewer

    class BareViewer(Viewer):
        def draw(self, fbo: Any, size: tuple[int, int]) -> None:
            self._draw_start = time.perf_counter()

    return BareViewer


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


def _wait_first_frame(viewer: Any, off: Any, ctx: Any, url: str) -> None:
    start = time.monotonic()
    while viewer.presented == 0 or not viewer.scene.objects:
        if time.monotonic() - start > FIRST_FRAME_TIMEOUT_S:
            problem = viewer.connection.last_problem or "no frames"
            raise DemoError(f"no picture from the server at {url} within "
                            f"{FIRST_FRAME_TIMEOUT_S:.0f} s ({problem})")
        if viewer.update() and viewer.has_pending_frame:
            _draw(viewer, off, ctx)
        else:
            time.sleep(0.002)


class HeadlessScreen:
    """The offscreen viewer of the headless tour: one stop at a time, pictures kept."""

    def __init__(self, size: tuple[int, int], out_dir: Path, *, bare: bool = False,
                 max_fps: float = DEMO_REFRESH_HZ, gif_fps: float = 6.0,
                 gif_width: int = 320) -> None:
        from client.app import Viewer
        from client.errors import ClientError
        from client.headless import Offscreen, create_headless_context

        try:
            self.ctx = create_headless_context()
        except ClientError as exc:
            raise DemoError(str(exc)) from exc
        self.off = Offscreen(self.ctx, size, 4)
        self.out_dir = out_dir
        self.bare = bare
        self.viewer_class = bare_viewer_class() if bare else Viewer
        self.max_fps = max_fps
        self.gif_fps = gif_fps
        self.gif_size = (gif_width, int(round(gif_width * size[1] / size[0])))
        self.gif_frames: list = []

    def run_stop(self, stop: dict[str, Any]) -> dict[str, Any]:
        """Draw one stop through a real viewer against its server; its figures and tile."""
        from PIL import Image

        from client.app import ViewerSettings

        index, seconds = int(stop["index"]), float(stop["seconds"])
        settings = ViewerSettings(server=stop["url"], wall=demo_wall(), size=self.off.size,
                                  name=f"demo-{stop['name']}")
        viewer = self.viewer_class(self.ctx, settings).start()
        latencies: list[float] = []
        coverages: list[float] = []
        skipped = triangles = 0
        tile = None
        tile_coverage = 0.0
        try:
            _wait_first_frame(viewer, self.off, self.ctx, stop["url"])
            emit("first_frame", index=index)
            start = time.monotonic()
            last_draw = last_grab = -math.inf
            best = (True, math.inf)
            while True:
                now = time.monotonic()
                t = now - start
                # every stop gets at least a few pictures, however short the tour
                if t >= seconds and (self.bare or len(coverages) >= 2):
                    break
                # as a display's refresh: the newest frame at the next slot, never one taken
                # early and held while the slot comes
                slot = last_draw + 1.0 / self.max_fps - now
                if slot > 0:
                    time.sleep(min(slot, 0.001))
                    continue
                if viewer.update() or now - last_draw > 0.1:
                    last_draw = now
                    drawn, fresh = _draw(viewer, self.off, self.ctx)
                    if not drawn:
                        skipped += 1
                        continue
                    if fresh:
                        latency = (time.time() - viewer.scene.sensor_time) * 1e3
                        if 0 <= latency < 1e5:
                            latencies.append(latency)
                    # pictures of server frames only: a new mesh drawn before the frame that
                    # brings its colours (they come apart) is not what the server showed
                    if self.bare or not fresh or now - last_grab < 1.0 / self.gif_fps:
                        continue
                    last_grab = now
                    pixels = self.off.read()
                    coverages.append(coverage(pixels))
                    picture = Image.fromarray(pixels)
                    self.gif_frames.append(label(
                        picture.resize(self.gif_size, Image.Resampling.LANCZOS),
                        stop["label"], f"walk t = {t:4.1f} s"))
                    # the picture nearest the stop's moment that shows the object, preferring
                    # one where it does not fill the frame (1/z's pole passing the eye)
                    shown = coverages[-1]
                    rank = (shown >= TILE_FULL_COVERAGE, abs(t - float(stop["tile_at_s"])))
                    if shown > 0.0 and rank < best:
                        best, tile, tile_coverage = rank, picture, shown
                        triangles = _triangles(viewer)
                else:
                    time.sleep(0.001)
            elapsed = time.monotonic() - start
            presented = viewer.presented
        finally:
            viewer.close()
        tile_path = None
        if tile is not None:
            tile_path = self.out_dir / f"tile-{index}.png"
            tile.save(tile_path)
        return {"index": index, "presented": presented, "seconds": elapsed,
                "latencies_ms": latencies, "coverages": coverages, "skipped_draws": skipped,
                "tile": str(tile_path) if tile_path else None, "tile_coverage": tile_coverage,
                "triangles": triangles, "pid": os.getpid()}

    def finish(self, gif_path: str | None) -> str | None:
        """Write the walk's GIF (when asked and there are frames); free the GL objects."""
        path = None
        if gif_path and self.gif_frames:
            path = str(animated_gif(self.gif_frames, Path(gif_path), self.gif_fps))
        self.off.release()
        self.ctx.release()
        return path


def _triangles(viewer: Any) -> int:
    """Triangles the viewer's scene holds now, every visible object together."""
    return sum(len(obj.triangles) for obj in viewer.scene.objects.values() if obj.visible)


def run_headless(args: argparse.Namespace) -> int:
    """Take stops from stdin until "finish" (or the end of stdin)."""
    screen = HeadlessScreen(args.size, Path(args.out), bare=args.bare, max_fps=args.max_fps,
                            gif_fps=args.gif_fps, gif_width=args.gif_width)
    emit("ready", pid=os.getpid())
    gif = None
    try:
        for line in sys.stdin:
            command = json.loads(line)
            if command.get("cmd") == "stop":
                emit("stop_done", **screen.run_stop(command))
            elif command.get("cmd") == "finish":
                gif = command.get("gif")
                break
    finally:
        written = screen.finish(gif)
    emit("finished", gif=written)
    return 0


class _SayLines(io.TextIOBase):
    """A text stream whose lines go to the tour as "say" events (the window's timing lines)."""

    def __init__(self) -> None:
        self._buffer = ""

    def write(self, text: str) -> int:
        self._buffer += text
        *lines, self._buffer = self._buffer.split("\n")
        for line in lines:
            emit("say", text=line)
        return len(text)


def run_window_screen(args: argparse.Namespace) -> int:
    """The window back end, captions and titles from stdin; 0 when the window was closed or
    --timeout passed."""
    import _thread

    from client.app import ViewerSettings
    from client.errors import ClientError
    from client.window import run_window

    show: dict[str, Any] = {}
    started = threading.Event()

    def on_viewer(viewer: Any, set_title: Any) -> None:
        show.update(viewer=viewer, set_title=set_title)
        started.set()
        emit("ready", pid=os.getpid())

    def commands() -> None:
        for line in sys.stdin:
            command = json.loads(line)
            if command.get("cmd") == "caption" and started.wait(30.0):
                show["viewer"].show_caption(command["lines"], CAPTION_S)
                show["set_title"](command["title"])
        _thread.interrupt_main()  # stdin closed: the tour has ended

    threading.Thread(target=commands, name="hypercave-screen-commands", daemon=True).start()
    settings = ViewerSettings(server=args.server, wall=demo_wall(), size=args.size,
                              name="demo-window")
    try:
        return run_window(settings, timeout_s=args.timeout, out=_SayLines(),
                          on_viewer=on_viewer)
    except ClientError as exc:
        print(f"{exc}; run `hypercave demo --headless` for pictures instead", file=sys.stderr)
        return 2


def _size(text: str) -> tuple[int, int]:
    w, h = (int(v) for v in text.lower().split("x"))
    return w, h


def main(argv: list[str] | None = None) -> int:
    """The screen process's command line (the tour writes it)."""
    parser = argparse.ArgumentParser(prog="python -m hypercave.demo.screen",
                                     description="the demo's viewer process")
    parser.add_argument("--headless", action="store_true")
    parser.add_argument("--size", type=_size, default=(640, 360))
    parser.add_argument("--out", default=".", help="headless: where the tiles go")
    parser.add_argument("--bare", action="store_true", help="headless: take frames, draw none")
    parser.add_argument("--max-fps", type=float, default=DEMO_REFRESH_HZ,
                        help="headless: at most this many presents a second (a display's "
                        "refresh)")
    parser.add_argument("--gif-fps", type=float, default=6.0)
    parser.add_argument("--gif-width", type=int, default=320)
    parser.add_argument("--server", help="window: the server's ws:// address")
    parser.add_argument("--timeout", type=float, default=None, help="window: close after S s")
    args = parser.parse_args(argv)
    die_with_parent()

    def interrupt(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, interrupt)  # the tour's stop: the finally blocks run
    try:
        return run_headless(args) if args.headless else run_window_screen(args)
    except DemoError as exc:
        print(exc, file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
