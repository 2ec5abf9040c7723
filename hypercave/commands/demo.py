"""`hypercave demo`: the simulated chassis and the tracker client in one process, live status."""

from __future__ import annotations

import argparse

HELP = "the main job on the embedded default: simulated tracker (and, later, server and viewer)"
ORDER = 10


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the demo options."""
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (default: run until interrupted)")
    parser.add_argument("--headless", action="store_true",
                        help="no window: status line only")
    parser.add_argument("--script", default="walk", help="motion script: still, walk, orbit")
    parser.add_argument("--rate", type=float, default=80.0, help="tracker rate in Hz")
    parser.add_argument("--faults", default="", metavar="SPEC",
                        help="simulator faults, e.g. 'garbage=40@3~10,disconnect@7~10'")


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


def run(args: argparse.Namespace) -> int:
    """Run the tracker demo; 0 when samples flowed."""
    import asyncio

    samples = asyncio.run(run_tracker_demo(args.duration, script=args.script, rate=args.rate,
                                           faults=args.faults))
    return 0 if samples > 0 else 1
