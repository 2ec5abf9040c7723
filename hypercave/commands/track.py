"""`hypercave track`: connect to a chassis (real or simulated) and print decoded samples."""

from __future__ import annotations

import argparse

from hypercave.commands._transmitter import transmitter_transform

HELP = "connect to a MotionStar chassis (real or simulated) and print decoded samples"
ORDER = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the track options."""
    parser.add_argument("--connect", default="127.0.0.1:6000", metavar="HOST:PORT",
                        help="the chassis address (default 127.0.0.1:6000)")
    parser.add_argument("--count", type=int, default=0, metavar="N",
                        help="stop after N samples (default: run until interrupted)")
    parser.add_argument("--rate", type=float, default=80.0, metavar="HZ",
                        help="measurement rate to configure (20..144 Hz)")
    parser.add_argument("--format", default="pos-quat",
                        choices=["pos-quat", "pos-angles", "pos-matrix", "pos", "quat",
                                 "matrix", "angles"],
                        help="record format to configure on every sensor")
    parser.add_argument("--json", action="store_true",
                        help="one JSON object per line per sample")
    parser.add_argument("--csv", metavar="FILE",
                        help="also record the poses as CSV (playable with simulate --script)")
    parser.add_argument("--timeout", type=float, default=2.0, metavar="S",
                        help="connect / answer timeout in seconds")
    parser.add_argument("--transmitter", metavar="X,Y,Z",
                        help="transmitter position in the room, metres (default 0,1.5,-1)")


def _json_line(sample) -> str:  # noqa: ANN001 - Sample, imported lazily
    import json
    import math

    def num(v: float) -> float | None:
        return round(float(v), 6) if math.isfinite(v) else None

    return json.dumps({
        "seq": sample.sequence, "t": round(sample.chassis_time, 3), "lost": sample.lost,
        "sensors": [{"address": s.address, "position_m": [num(v) for v in s.position_m],
                     "quaternion_wxyz": [num(v) for v in s.quaternion_wxyz],
                     "buttons": s.buttons} for s in sample.sensors]})


def _table_line(sample) -> str:  # noqa: ANN001
    parts = [f"{sample.sequence:5d} lost {sample.lost:<4d}"]
    for s in sample.sensors:
        x, y, z = s.position_m
        w, qx, qy, qz = s.quaternion_wxyz
        parts.append(f"#{s.address} {x:+6.3f} {y:+6.3f} {z:+6.3f} m "
                     f"q {w:+.3f} {qx:+.3f} {qy:+.3f} {qz:+.3f} b{s.buttons}")
    return " | ".join(parts)


def run(args: argparse.Namespace) -> int:
    """Print samples until --count or interrupted; an operator-friendly error when it fails."""
    import asyncio
    import sys
    import time

    from protocol.motionstar import FORMAT_NAMES
    from server.tracking.client import TrackerClient
    from server.tracking.errors import TrackerError
    from server.tracking.sources import parse_host_port

    try:
        host, port = parse_host_port(args.connect)
        transform = transmitter_transform(args.transmitter)
    except ValueError as exc:
        print(f"track: {exc}", file=sys.stderr)
        return 2
    client = TrackerClient(host, port, rate_hz=args.rate, data_format=FORMAT_NAMES[args.format],
                           transform=transform, connect_timeout=args.timeout,
                           reply_timeout=args.timeout)
    csv_file = open(args.csv, "w") if args.csv else None  # noqa: SIM115 - closed below
    if csv_file:
        csv_file.write("t,address,x,y,z,qw,qx,qy,qz,buttons\n")

    async def main() -> int:
        n = 0
        last_print = 0.0
        t0 = None
        if not args.json:
            print(f"connecting to {client.address} ...", file=sys.stderr, flush=True)
        async for sample in client.samples(first_error_fatal=True):
            n += 1
            if t0 is None:
                t0 = sample.receive_time
                if not args.json:
                    print(f"streaming: sensors {sorted(client.birds)} at {client.rate_hz:g} Hz,"
                          f" format {args.format}", file=sys.stderr, flush=True)
            if csv_file:
                for s in sample.sensors:
                    csv_file.write(",".join(str(round(float(v), 6)) for v in (
                        sample.receive_time - t0, s.address, *s.position_m,
                        *s.quaternion_wxyz, s.buttons)) + "\n")
            if args.json:
                print(_json_line(sample), flush=True)
            elif time.monotonic() - last_print >= 0.1 or n == args.count:
                last_print = time.monotonic()
                print(_table_line(sample), flush=True)
            if args.count and n >= args.count:
                break
        if not args.json:
            print(client.counters.status_line(), file=sys.stderr)
        return 0

    try:
        return asyncio.run(main())
    except TrackerError as exc:
        print(f"track: {exc}", file=sys.stderr)
        return 1
    finally:
        if csv_file:
            csv_file.close()
