"""`hypercave serve`: the tracking and geometry server the screens connect to."""

from __future__ import annotations

import argparse
import sys

from hypercave.commands._announce import add_announce_argument, announce

HELP = "the tracking and geometry server (tracker -> 4D view -> geometry -> screens)"
ORDER = 50


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the serve options."""
    parser.add_argument("--tracker", default=None, metavar="sim|tcp://HOST:PORT|browser",
                        help="tracker source: sim (in-process simulated, the default), "
                        "sim:SCRIPT, a MotionStar chassis at tcp://HOST:PORT, or browser (an "
                        "authorised headset's page in VR)")
    parser.add_argument("--listen", default=None, metavar="HOST:PORT",
                        help="where screens connect (default 127.0.0.1:8765; loopback unless "
                        "told otherwise)")
    parser.add_argument("--scene", default=None, metavar="NAME",
                        help="object to show: tesseract, 3-sphere, superquadric or file:PATH")
    parser.add_argument("--mode", choices=("projection", "slice"), default=None,
                        help="projection (default) or slice")
    parser.add_argument("--light", default=None, metavar="MODE",
                        help="the light it starts with: off, diffuse (default), specular, "
                        "shadows or 3d (the L key and control messages change it)")
    parser.add_argument("--config", metavar="FILE",
                        help="server configuration (TOML; hypercave view's files work too)")
    parser.add_argument("--sync", action="store_true", default=None,
                        help="swap barrier: screens present each frame together")
    parser.add_argument("--control-token", metavar="TOKEN", default=None,
                        help="token control messages must carry, 16 characters or more "
                        "(without one, control is accepted only from loopback); on a shared "
                        "machine prefer $HYPERCAVE_CONTROL_TOKEN or [server] control_token_file, "
                        "which other users' `ps` does not show")
    parser.add_argument("--new-token", action="store_true",
                        help="print a new random control token and exit")
    parser.add_argument("--trusted-network", action="store_true", default=None,
                        help="allow listening beyond loopback with no control token (every "
                        "machine that reaches the address may watch)")
    parser.add_argument("--tls-cert", metavar="PEM", default=None,
                        help="serve wss:// with this certificate (chain); needs --tls-key")
    parser.add_argument("--tls-key", metavar="PEM", default=None,
                        help="the certificate's private key")
    parser.add_argument("--data-dir", metavar="DIR", default=None,
                        help="folder whose files control clients may show as file:NAME "
                        "(default: none, such requests are refused)")
    parser.add_argument("--log-json", action="store_true",
                        help="one JSON line of figures per second on stdout instead of the "
                        "status line")
    add_announce_argument(parser)


def build_config(args: argparse.Namespace):  # noqa: ANN201 - ServerConfig, imported lazily
    """The ServerConfig from the file (if any) and the options, options winning."""
    from server.config import ConfigError, ServerConfig, load_config, parse_listen

    cfg = load_config(args.config) if args.config else ServerConfig()
    if args.tracker is not None:
        cfg.tracker = args.tracker
    if args.listen is not None:
        parse_listen(args.listen)
        cfg.listen = args.listen
    if args.scene is not None:
        cfg.object_name = args.scene
    if args.mode is not None:
        cfg.mode = args.mode
    if args.light is not None:
        from protocol.display import LIGHTING_MODES

        if args.light not in LIGHTING_MODES:
            raise ConfigError(f"--light {args.light!r}: use one of {', '.join(LIGHTING_MODES)}")
        cfg.mapping["lighting"] = args.light
    if args.sync:
        cfg.sync = True
    if args.control_token is not None:
        cfg.control_token = args.control_token
    if args.trusted_network:
        cfg.trusted_network = True
    if args.data_dir is not None:
        cfg.data_dir = args.data_dir
    if args.tls_cert is not None:
        cfg.tls_cert = args.tls_cert
    if args.tls_key is not None:
        cfg.tls_key = args.tls_key
    cfg.log_json = bool(args.log_json)
    return cfg


def run(args: argparse.Namespace) -> int:
    """Run the server until interrupted; 2 on a configuration the server cannot use."""
    from server.app import run_server
    from server.broadcast import BroadcastError
    from server.config import ConfigError
    from server.fourd.mesh import GeometryError

    if args.new_token:
        from server.tokens import new_token

        print(new_token())
        return 0
    try:
        cfg = build_config(args)
        cfg.secure()
        if not (cfg.tracker in ("sim", "browser") or cfg.tracker.startswith(("sim:", "tcp://"))):
            raise ConfigError(f"--tracker {cfg.tracker!r}: use sim, sim:SCRIPT, "
                              "tcp://HOST:PORT or browser")
        from server.fourd.shapes import registry

        if not cfg.object_name.startswith("file:") and cfg.object_name not in registry.SPECS:
            raise ConfigError(f"--scene {cfg.object_name!r} unknown; known: "
                              f"{', '.join(registry.names())}, file:PATH")
        out = sys.stdout if cfg.log_json else sys.stderr
        if args.announce:
            return serve_announced(cfg, status_out=out)
        return run_server(cfg, status_out=out)
    except (ConfigError, BroadcastError, GeometryError, ValueError) as exc:
        print(f"hypercave serve: {exc}", file=sys.stderr)
        return 2


def serve_announced(cfg, status_out) -> int:  # noqa: ANN001 - ServerConfig, a text stream
    """Serve until SIGTERM, SIGINT or SIGHUP, announcing "listening" (with the URL) once the
    screens can connect and "stopped" (frames published, tracker samples, seconds) at the end."""
    import asyncio
    import signal
    import time

    from server.app import ServerApp

    async def main() -> None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
            loop.add_signal_handler(sig, stop.set)
        started = time.monotonic()
        app = ServerApp(cfg, status_out=status_out)
        await app.start()
        announce("listening", url=app.url)
        try:
            await stop.wait()
        finally:
            await app.stop()
        announce("stopped", frames=app.counters.frames, samples=app.counters.samples,
                 seconds=time.monotonic() - started)

    asyncio.run(main())
    return 0
