"""`hypercave view`: the thin stereo renderer for one wall (a window, or headless with EGL)."""

from __future__ import annotations

import argparse
import sys

HELP = "a thin stereo renderer for one wall or desk window (window or headless)"
ORDER = 60

STEREO_CHOICES = ("mono", "left", "right", "side-by-side", "top-bottom", "anaglyph",
                  "quad-buffer")


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT, e.g. 1280x720, got {text!r}") from None
    if w < 16 or h < 16 or w > 16384 or h > 16384:
        raise argparse.ArgumentTypeError(f"size {w}x{h} out of range 16..16384")
    return w, h


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the view options."""
    parser.add_argument("--server", help="server address ws://HOST:PORT "
                        "(default: the config file's, else ws://127.0.0.1:8765)")
    parser.add_argument("--config", help="client configuration file (TOML), e.g. "
                        "deploy/desk.toml or deploy/cave-4wall.toml")
    parser.add_argument("--wall", help="the wall of the configuration this client draws")
    parser.add_argument("--stereo", choices=STEREO_CHOICES, help="stereo mode (default: the "
                        "config's, else mono)")
    parser.add_argument("--stereo-fallback", choices=STEREO_CHOICES[:-1],
                        help="mode to use when quad-buffer is not offered")
    parser.add_argument("--eye-separation", type=float, metavar="M",
                        help="eye separation in metres (default: the eyes the server sends)")
    parser.add_argument("--headless", action="store_true", help="render offscreen with EGL")
    parser.add_argument("--frames", type=int, default=0, metavar="N",
                        help="stop after N server frames were presented (default: run on)")
    parser.add_argument("--timeout", type=float, metavar="S",
                        help="give up after S seconds (exit 1 if fewer than N frames came)")
    parser.add_argument("--screenshot", metavar="PNG", help="write the last picture as PNG")
    parser.add_argument("--size", type=_size, metavar="WxH", help="window / image size")
    parser.add_argument("--fullscreen", action="store_true", help="fullscreen window")
    parser.add_argument("--monitor", type=int, metavar="N", help="monitor for --fullscreen")
    parser.add_argument("--samples", type=int, metavar="N", help="multisampling (0 = off)")
    parser.add_argument("--floor-grid", action="store_true", help="draw a floor grid")
    parser.add_argument("--control-token", help="token for forwarding control messages")
    parser.add_argument("--name", help="client name reported to the server")
    parser.add_argument("--tls-ca", metavar="PEM",
                        help="for a wss:// server: the CA (or self-signed certificate) to trust")


def run(args: argparse.Namespace) -> int:
    """Build the viewer settings from config and options, then run the chosen back end."""
    from client.app import ViewerSettings, run_headless
    from client.config import ClientConfig, load_config
    from client.errors import ClientError, ConfigError

    try:
        cfg = load_config(args.config) if args.config else ClientConfig()
        ws = cfg.wall(args.wall)
        server = args.server or cfg.server or "ws://127.0.0.1:8765"
        if not server.startswith(("ws://", "wss://")):
            raise ClientError(f"--server: expected ws://HOST:PORT, got {server!r}")
        render = cfg.render
        if args.floor_grid:
            render.floor_grid = True
        settings = ViewerSettings(
            server=server, wall=ws.wall, wall_from_config=bool(args.config),
            stereo=args.stereo or ws.stereo or cfg.stereo,
            stereo_fallback=args.stereo_fallback or cfg.stereo_fallback,
            eye_separation=(args.eye_separation if args.eye_separation is not None
                            else cfg.eye_separation),
            size=args.size or ws.size or cfg.size,
            samples=args.samples if args.samples is not None else cfg.samples,
            hold_rate=cfg.hold_rate, render=render, name=args.name or cfg.name,
            control_token=args.control_token or cfg.token(),
            tls_ca=args.tls_ca or cfg.tls_ca,
        )
        if args.headless:
            return run_headless(settings, frames=args.frames, screenshot=args.screenshot,
                                timeout_s=args.timeout)
        from client.window import run_window

        fullscreen = args.fullscreen or bool(ws.fullscreen if ws.fullscreen is not None
                                             else cfg.fullscreen)
        monitor = args.monitor if args.monitor is not None else (
            ws.monitor if ws.monitor is not None else cfg.monitor)
        return run_window(settings, fullscreen=fullscreen, monitor=monitor,
                          frames=args.frames, screenshot=args.screenshot,
                          timeout_s=args.timeout)
    except (ClientError, ConfigError) as exc:
        print(f"hypercave view: {exc}", file=sys.stderr)
        return 2
