"""`hypercave map`: replay tracker samples (JSON lines on stdin) through the mapping."""

from __future__ import annotations

import argparse

HELP = "map tracker samples (JSON lines of `track --json` on stdin) to the 4D view, one line each"
ORDER = 40


def _triple(text: str) -> tuple[float, float, float]:
    import math

    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected three numbers x,y,z, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the map options."""
    parser.add_argument("--radius", type=_positive, default=None, metavar="R",
                        help="sphere radius in metres (default 3/pi: 3 m walks to the antipode)")
    parser.add_argument("--home", type=_triple, default=None, metavar="X,Y,Z",
                        help="room point that maps to (0,0,0,R) (default 0,1.6,0)")
    parser.add_argument("--mode", choices=("projection", "slice"), default="projection")
    parser.add_argument("--head", type=int, default=2, metavar="ADDR", help="head sensor (2)")
    parser.add_argument("--left", type=int, default=3, metavar="ADDR", help="left hand (3)")
    parser.add_argument("--right", type=int, default=4, metavar="ADDR", help="right hand (4)")
    parser.add_argument("--hands", choices=("eye-distance", "scale"), default="eye-distance",
                        help="what the hand distance sets in projection mode")
    parser.add_argument("--transmitter", type=_triple, default=None, metavar="X,Y,Z",
                        help="transmitter position in the room (default: the tracker's, "
                             "0,1.5,-1): poses beyond full scale (144 in) from it are rejected")
    parser.add_argument("--filter", action="store_true", help="One-Euro filter the positions")
    parser.add_argument("--min-cutoff", type=_positive, default=0.5, metavar="HZ",
                        help="One-Euro cutoff at rest (0.5)")
    parser.add_argument("--beta", type=_non_negative, default=32.0,
                        help="One-Euro cutoff added per m/s of speed, in Hz (32)")
    parser.add_argument("--lead-ms", type=_non_negative, default=0.0,
                        help="constant-velocity prediction by this lead time")
    parser.add_argument("--hold", type=_non_negative, default=0.5, metavar="S",
                        help="seconds a lost sensor's pose is held before easing to neutral")
    parser.add_argument("--ease", type=_non_negative, default=1.0, metavar="S",
                        help="seconds of easing to neutral and back")


def run(args: argparse.Namespace) -> int:
    """Read samples from stdin, write one view line per sample; malformed lines are counted."""
    import json
    import sys

    from server.mapping import Mapper, MappingConfig, OneEuroConfig
    from server.mapping.jsonl import SampleFormatError, sample_from_line

    options = {
        "mode": args.mode, "head": args.head, "left": args.left, "right": args.right,
        "projection_hands": args.hands.replace("-", "_"),
        "filter": OneEuroConfig(enabled=args.filter, min_cutoff_hz=args.min_cutoff,
                                beta=args.beta),
        "lead_s": args.lead_ms / 1000.0, "hold_s": args.hold, "ease_s": args.ease,
    }
    if args.radius is not None:
        options["radius_m"] = args.radius
    if args.home is not None:
        options["home_m"] = args.home
    if args.transmitter is not None:
        options["transmitter_m"] = args.transmitter
    try:
        mapper = Mapper(MappingConfig(**options))
    except ValueError as exc:
        print(f"hypercave map: {exc}", file=sys.stderr)
        return 2
    malformed = samples = 0
    out = sys.stdout
    for number, line in enumerate(sys.stdin, start=1):
        if not line.strip():
            continue
        try:
            sample = sample_from_line(line)
        except SampleFormatError as exc:
            malformed += 1
            print(f"hypercave map: line {number}: {exc}; skipped", file=sys.stderr)
            continue
        samples += 1
        out.write(json.dumps(mapper.update(sample).to_json_dict()) + "\n")
        out.flush()
    stats = mapper.stats
    print(f"hypercave map: {samples} samples, {malformed} malformed lines, "
          f"{stats.rejected} rejected poses", file=sys.stderr)
    return 0
