"""`hypercave demo`: the simulated walk, the server and a viewer touring both papers' scenes.

The chassis, each scene's server and the viewer run as processes of their own, as on an
installation (`hypercave.demo.tour`, `hypercave.demo.processes`); Ctrl-C, the window closing
or any of them dying stops them all. Where there is a display (DISPLAY set and glfw opens a
window) the tour runs in a window; elsewhere (or with --headless) offscreen through EGL,
writing a labelled contact sheet and an animated GIF of the walk to --out. --tracker-only
runs the simulated chassis and the tracker client alone, with a live status line.
"""

from __future__ import annotations

import argparse

HELP = ("the main job: simulated walk -> server -> viewer touring the scenes of both papers "
        "(a window, or headless pictures)")
ORDER = 10
DEFAULT_HEADLESS_S = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the demo options."""
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="seconds for the whole tour, split across the scenes (headless "
                        f"default {DEFAULT_HEADLESS_S:g}; in a window: until it is closed)")
    parser.add_argument("--headless", action="store_true",
                        help="no window even where there is a display: write pictures")
    parser.add_argument("--out", default="demo-output", metavar="DIR",
                        help="where the headless tour writes contact-sheet.png, walk.gif and "
                        "summary.json (default ./demo-output)")
    parser.add_argument("--scenes", default=None, metavar="A,B,...",
                        help="only these scenes, in this order (default: all; see --list)")
    parser.add_argument("--list", action="store_true", help="list the scenes and exit")
    parser.add_argument("--display-hz", type=float, default=None, metavar="HZ",
                        help="the frame rate the viewer is to keep: each server coarsens its "
                        "level of detail until the viewer draws inside 1/HZ (default 30, what "
                        "a CPU-drawn viewer holds; a GPU holds the tracker's 80)")
    parser.add_argument("--size", default=None, metavar="WxH",
                        help="picture size (headless default 640x360, window 1280x720)")
    parser.add_argument("--docs", metavar="DIR", default=None,
                        help="also write each scene's labelled picture to DIR/SCENE.png")
    parser.add_argument("--tracker-only", action="store_true",
                        help="only the simulated chassis over TCP and the tracker client, "
                        "with a live status line")
    parser.add_argument("--script", default="walk",
                        help="--tracker-only motion script: still, walk, orbit")
    parser.add_argument("--rate", type=float, default=80.0, help="--tracker-only rate in Hz")
    parser.add_argument("--faults", default="", metavar="SPEC",
                        help="--tracker-only simulator faults, e.g. "
                        "'garbage=40@3~10,disconnect@7~10'")


async def run_tracker_demo(duration: float | None, *, script: str = "walk", rate: float = 80.0,
                           faults: str = "", out=None) -> int:  # noqa: ANN001 - a text stream
    """Simulator on a free loopback port + client, printing a status line; samples seen."""
    import asyncio
    import sys

    from server.tracking.client import TrackerClient
    from simulators.chassis import SimulatedChassis
    from simulators.faults import FaultSchedule, parse_faults

    out = out or sys.stdout
    # No final spin: in one process with the client (and later server and viewer) the event
    # loop is shared, and sub-millisecond send times buy nothing here.
    chassis = SimulatedChassis(script, rate_hz=rate, faults=FaultSchedule(parse_faults(faults)),
                               spin_s=0.0)
    port = await chassis.start("127.0.0.1", 0)
    client = TrackerClient("127.0.0.1", port, rate_hz=rate)
    tty = out.isatty()
    loop = asyncio.get_running_loop()
    end = None if duration is None else loop.time() + duration
    last = 0.0
    head = None

    def line() -> str:
        c = client.counters
        pos = "-" if head is None else " ".join(f"{v:+.2f}" for v in head)
        return (f"demo: {c.rate_hz:5.1f} Hz  lost {c.lost}  seq {c.last_sequence}  head {pos} m"
                f"  bad {c.bad_records}  resync {c.protocol_errors}  reconnects {c.reconnects}")

    try:
        stream = client.samples()
        while end is None or loop.time() < end:
            timeout = None if end is None else max(0.0, end - loop.time())
            try:
                sample = await asyncio.wait_for(anext(stream), timeout)
            except TimeoutError:
                break
            pose = sample.sensor(2)
            if pose is not None:
                head = pose.position_m
            if loop.time() - last >= (0.2 if tty else 1.0):
                last = loop.time()
                print(("\r" if tty else "") + line(), end="" if tty else "\n", flush=True,
                      file=out)
        await stream.aclose()
    finally:
        await client.close()
        await chassis.close()
    print(("\n" if tty else "") + line(), file=out)
    return client.counters.samples


def parse_size(text: str | None, default: tuple[int, int]) -> tuple[int, int]:
    """'WxH' -> (W, H); ValueError with what is expected."""
    if text is None:
        return default
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 640x360") from None
    if not (64 <= w <= 8192 and 64 <= h <= 8192):
        raise ValueError(f"--size {text!r}: width and height must be 64..8192")
    return w, h


def run(args: argparse.Namespace) -> int:
    """Run the tour (or the tracker alone); 0 when it showed every scene."""
    import asyncio
    import sys
    from pathlib import Path

    if args.tracker_only:
        samples = asyncio.run(run_tracker_demo(args.duration, script=args.script,
                                               rate=args.rate, faults=args.faults))
        return 0 if samples > 0 else 1

    from client.window import window_available
    from hypercave.demo.scenes import SCENES, select

    if args.list:
        for scene in SCENES:
            print(f"{scene.key:22s} {scene.label}  ({scene.source})")
        return 0
    try:
        scenes = select(args.scenes.split(",") if args.scenes else None)
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration must be > 0, got {args.duration}")
        if args.display_hz is not None and not args.display_hz > 0:
            raise ValueError(f"--display-hz must be > 0, got {args.display_hz}")
        windowed = not args.headless and window_available()
        size = parse_size(args.size, (1280, 720) if windowed else (640, 360))
    except ValueError as exc:
        print(f"hypercave demo: {exc}", file=sys.stderr)
        return 2

    from hypercave.demo.tour import DemoError, run_headless_tour, run_window_tour

    scene_keys = {} if args.display_hz is None else {"display_hz": args.display_hz}

    try:
        if windowed:
            print("demo: a window on this display (close it or press Esc to end; "
                  "--headless for pictures instead)", flush=True)
            return run_window_tour(scenes, args.duration, size=size, scene_keys=scene_keys)
        duration = args.duration if args.duration is not None else DEFAULT_HEADLESS_S
        out_dir = Path(args.out)
        print(f"demo: headless tour of {len(scenes)} scenes, about {duration:g} s "
              f"(plus shape builds); pictures go to {out_dir}/", flush=True)
        result = run_headless_tour(scenes, duration, out_dir, size=size,
                                   tiles_dir=Path(args.docs) if args.docs else None,
                                   scene_keys=scene_keys)
    except DemoError as exc:
        print(f"hypercave demo: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("hypercave demo: interrupted; the chassis, the servers and the viewer were "
              "stopped", file=sys.stderr)
        return 130
    for line in result.summary_lines():
        print(line)
    blank = [s.stop.label for s in result.stops if s.tile is None]
    if blank:
        print(f"hypercave demo: no picture for {', '.join(blank)}", file=sys.stderr)
        return 1
    return 0
