"""`hypercave simulate`: a simulated MotionStar chassis on TCP, with scripted motion and faults."""

from __future__ import annotations

import argparse

from hypercave.commands._announce import add_announce_argument, announce
from hypercave.commands._transmitter import transmitter_transform

HELP = "a simulated MotionStar chassis on TCP (scripted motion, noise, faults on demand)"
ORDER = 20


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the simulate options."""
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on")
    parser.add_argument("--port", type=int, default=6000, help="TCP port (MotionStar: 6000)")
    parser.add_argument("--rate", type=float, default=80.0,
                        help="measurement rate in Hz (20..144; the client may set it)")
    parser.add_argument("--script", default=None,
                        help="motion: still, walk, orbit, seated, or a CSV file "
                             "(t,address,x,y,z,qw,qx,qy,qz[,buttons], room frame, metres); "
                             "default: seated at a desk, else walk")
    parser.add_argument("--config", metavar="FILE",
                        help="a server or client file: the visitor walks on its room's floor "
                             "(default: the desk monitor, as `hypercave serve`)")
    parser.add_argument("--sensors", type=int, default=3,
                        help="sensors at FBB addresses 2.. (head, left hand, right hand, ...)")
    parser.add_argument("--seed", type=int, default=0, help="seed of noise and garbage bytes")
    parser.add_argument("--noise", type=float, default=0.0, metavar="M",
                        help="position noise, standard deviation in metres")
    parser.add_argument("--noise-deg", type=float, default=0.0, metavar="D",
                        help="orientation noise, standard deviation in degrees")
    parser.add_argument("--faults", default="", metavar="SPEC",
                        help="e.g. 'garbage=40@3~10,disconnect@7~10,stall=2@12,drop=5@4,"
                             "bad=3@5,missing=4:2@6' (KIND[=VALUE][@AT][~EVERY], seconds)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (default: run until interrupted)")
    parser.add_argument("--no-shutdown-reply", action="store_true",
                        help="never answer MSG_SHUT_DOWN, like some real servers")
    parser.add_argument("--wireless", action="store_true", help="report wireless birds (id 7)")
    parser.add_argument("--transmitter", metavar="X,Y,Z",
                        help="transmitter position in the room, metres (default 0,1.5,-1); "
                             "give `track` the same")
    parser.add_argument("--script-clock", choices=("start", "stream"), default="start",
                        help="when the script's t = 0 is: the simulator's start (default), or "
                             "each time a client starts the stream (every server meets the "
                             "visitor at the start of the walk)")
    add_announce_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Serve the simulated chassis until interrupted or --duration has passed."""
    import asyncio
    import sys

    from server.config import ConfigError, ServerConfig, load_config
    from simulators.chassis import SimulatedChassis
    from simulators.faults import FaultSchedule, parse_faults
    from simulators.motion import ScriptError, make_script

    try:
        staging = (load_config(args.config) if args.config else ServerConfig()).staging()
        floor = staging.floor()
        args.script = args.script or ("seated" if floor.seated else "walk")
        script = make_script(args.script, sensors=args.sensors, seed=args.seed,
                             noise_m=args.noise, noise_deg=args.noise_deg, floor=floor)
        faults = FaultSchedule(parse_faults(args.faults))
        transform = transmitter_transform(args.transmitter)
    except (ScriptError, ConfigError, ValueError) as exc:  # FaultSpecError: a ValueError
        print(f"simulate: {exc}", file=sys.stderr)
        return 2
    chassis = SimulatedChassis(script, rate_hz=args.rate, seed=args.seed, faults=faults,
                               transform=transform,
                               answer_shutdown=not args.no_shutdown_reply,
                               wireless=args.wireless, script_clock=args.script_clock)

    async def serve() -> int:
        try:
            port = await chassis.start(args.host, args.port)
        except OSError as exc:
            print(f"simulate: cannot listen on {args.host}:{args.port}: {exc.strerror}"
                  f" (another simulator running? try --port 0 for any free port)",
                  file=sys.stderr)
            return 1
        print(f"simulated MotionStar on {args.host}:{port}: {chassis.sensors} sensors at "
              f"addresses 2..{chassis.sensors + 1}, script {args.script}, {chassis.rate_hz:g} Hz"
              f"; connect with: hypercave track --connect {args.host}:{port}", flush=True)
        print(f"room: {staging.why}", flush=True)
        if args.announce:
            announce("listening", host=args.host, port=port)
        loop = asyncio.get_running_loop()
        end = None if args.duration is None else loop.time() + args.duration
        tty = sys.stderr.isatty()
        try:
            while end is None or loop.time() < end:
                await asyncio.sleep((1.0 if tty else 10.0) if end is None
                                    else min(1.0, end - loop.time()))
                c = chassis.counters
                line = (f"connections {c.connections} packets {c.data_packets} rate "
                        f"{chassis.rate_hz:g} Hz dropped {c.dropped} garbage {c.garbage_bytes} B")
                print(f"\r{line}" if tty else line, end="" if tty else "\n", flush=True,
                      file=sys.stderr)
        finally:
            if tty:
                print(file=sys.stderr)
            await chassis.close()
        return 0

    return asyncio.run(serve())
