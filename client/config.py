"""Client configuration files (TOML): the server, the walls in the room frame, stereo and look.

A file has an optional `[client]` table, an optional `[render]` table and one `[walls.NAME]`
table per screen (corners in metres, room frame: origin at the floor centre, +y up, -z toward
the front wall). Every key is checked; an error names the file, the key and what it expects.

    [client]
    server = "ws://127.0.0.1:8765"
    stereo = "mono"            # mono left right side-by-side top-bottom anaglyph quad-buffer
    stereo_fallback = "side-by-side"
    eye_separation = 0.064     # metres; leave out to use the eyes the server sends
    size = [1280, 720]
    samples = 4

    [render]
    background = [0.05, 0.05, 0.08]
    floor_grid = true

    [walls.front]
    lower_left = [-1.5, 0.0, -1.5]
    lower_right = [1.5, 0.0, -1.5]
    upper_left = [-1.5, 3.0, -1.5]
    monitor = 0                # optional, per wall: monitor, fullscreen, stereo, size
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from client.errors import ConfigError, WallError
from client.offaxis import Wall
from client.renderer import RenderOptions
from client.stereo import STEREO_MODES

#: The wall used when neither a file nor the server names one: a 0.6 x 0.34 m desk monitor
#: whose lower edge is 1.0 m above the floor, 0.6 m in front of a seated viewer at the origin.
DESK_WALL = Wall("desk", (-0.3, 1.0, -0.6), (0.3, 1.0, -0.6), (-0.3, 1.34, -0.6))


@dataclass
class WallSettings:
    """A wall and the per-wall overrides of the client settings."""

    wall: Wall
    monitor: int | None = None
    fullscreen: bool | None = None
    stereo: str | None = None
    size: tuple[int, int] | None = None


@dataclass
class ClientConfig:
    """Everything `hypercave view` reads from a file (command-line options override it)."""

    source: str = "<defaults>"
    server: str | None = None
    name: str = ""
    stereo: str = "mono"
    stereo_fallback: str = "side-by-side"
    eye_separation: float | None = None
    size: tuple[int, int] = (1280, 720)
    fullscreen: bool = False
    monitor: int = 0
    samples: int = 4
    control_token: str | None = None
    control_token_file: str | None = None  # a file holding the token (read by `token()`)
    tls_ca: str | None = None  # wss://: the CA file that vouches for the server's certificate
    render: RenderOptions = field(default_factory=RenderOptions)
    walls: dict[str, WallSettings] = field(default_factory=dict)

    def token(self) -> str | None:
        """The control token: `control_token`, else $HYPERCAVE_CONTROL_TOKEN, else the first
        line of `control_token_file` (ConfigError naming the file, never its content)."""
        import os

        token = self.control_token or os.environ.get("HYPERCAVE_CONTROL_TOKEN")
        if token or not self.control_token_file:
            return token
        try:
            with open(self.control_token_file, encoding="utf-8") as f:
                return f.readline().strip() or None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{self.source}: client.control_token_file: cannot read "
                              f"{self.control_token_file} "
                              f"({getattr(exc, 'strerror', None) or exc})") from None

    def wall(self, name: str | None) -> WallSettings:
        """The settings of wall `name` (the only wall when None and there is one)."""
        if name is None:
            if len(self.walls) == 1:
                return next(iter(self.walls.values()))
            if not self.walls:
                return WallSettings(DESK_WALL)
            raise ConfigError(f"{self.source}: several walls ({', '.join(self.walls)}); "
                              "choose one with --wall NAME")
        if name not in self.walls:
            known = ", ".join(self.walls) or "none"
            raise ConfigError(f"{self.source}: no wall {name!r} (walls: {known})")
        return self.walls[name]


class _Reader:
    """Typed access to one table, with errors that name file and key."""

    def __init__(self, source: str, table: Any, prefix: str) -> None:
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{prefix}] must be a table, got {type(table).__name__}")
        self.source, self.table, self.prefix = source, dict(table), prefix

    def _where(self, key: str) -> str:
        return f"{self.source}: {self.prefix}.{key}" if self.prefix else f"{self.source}: {key}"

    def fail(self, key: str, expected: str) -> ConfigError:
        got = self.table.get(key)
        return ConfigError(f"{self._where(key)}: expected {expected}, got {got!r}")

    def take(self, key: str, default: Any = None) -> Any:
        return self.table.pop(key, default)

    def number(self, key: str, default: Any, lo: float = -math.inf, hi: float = math.inf,
               integer: bool = False) -> Any:
        if key not in self.table:
            return default
        v = self.table[key]
        ok = isinstance(v, int) if integer else isinstance(v, int | float)
        if isinstance(v, bool) or not ok or not math.isfinite(v) or not lo <= v <= hi:
            kind = "an integer" if integer else "a number"
            raise self.fail(key, f"{kind} in {lo:g}..{hi:g}")
        self.table.pop(key)
        return int(v) if integer else float(v)

    def boolean(self, key: str, default: Any) -> Any:
        if key not in self.table:
            return default
        if not isinstance(self.table[key], bool):
            raise self.fail(key, "true or false")
        return self.table.pop(key)

    def string(self, key: str, default: Any, choices: tuple[str, ...] | None = None) -> Any:
        if key not in self.table:
            return default
        v = self.table[key]
        if not isinstance(v, str) or (choices is not None and v not in choices):
            raise self.fail(key, f"one of {', '.join(choices)}" if choices else "a string")
        return self.table.pop(key)

    def vector(self, key: str, n: int, default: Any = None, lo: float = -math.inf,
               integer: bool = False) -> Any:
        if key not in self.table:
            if default is None:
                raise ConfigError(f"{self._where(key)}: missing; expected a list of {n} numbers")
            return default
        v = self.table[key]
        kind = int if integer else (int, float)
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(x, kind) and not isinstance(x, bool) for x in v)
                or not all(math.isfinite(x) and x >= lo for x in v)):
            what = "integers" if integer else "numbers"
            raise self.fail(key, f"a list of {n} {what}" + (f" >= {lo:g}" if lo > -math.inf
                                                            else ""))
        self.table.pop(key)
        return tuple(int(x) if integer else float(x) for x in v)

    def finish(self) -> None:
        if self.table:
            key = next(iter(self.table))
            raise ConfigError(f"{self._where(key)}: unknown key")


def parse_config(data: dict, source: str = "<config>") -> ClientConfig:
    """Validate a decoded TOML document into a ClientConfig."""
    top = _Reader(source, data, "")
    cfg = ClientConfig(source=source)
    c = _Reader(source, top.take("client", {}), "client")
    cfg.server = c.string("server", None)
    if cfg.server is not None and not cfg.server.startswith(("ws://", "wss://")):
        raise ConfigError(f"{source}: client.server: expected a ws://HOST:PORT address, got "
                          f"{cfg.server!r}")
    cfg.name = c.string("name", "")
    cfg.stereo = c.string("stereo", cfg.stereo, STEREO_MODES)
    cfg.stereo_fallback = c.string("stereo_fallback", cfg.stereo_fallback,
                                   tuple(m for m in STEREO_MODES if m != "quad-buffer"))
    cfg.eye_separation = c.number("eye_separation", None, 0.0, 0.2)
    cfg.size = c.vector("size", 2, cfg.size, lo=16, integer=True)
    cfg.fullscreen = c.boolean("fullscreen", cfg.fullscreen)
    cfg.monitor = c.number("monitor", cfg.monitor, 0, 64, integer=True)
    cfg.samples = c.number("samples", cfg.samples, 0, 32, integer=True)
    cfg.control_token = c.string("control_token", None)
    cfg.control_token_file = c.string("control_token_file", None)
    cfg.tls_ca = c.string("tls_ca", None)
    c.finish()

    r = _Reader(source, top.take("render", {}), "render")
    d = RenderOptions()
    cfg.render = RenderOptions(
        background=r.vector("background", 3, d.background, lo=0.0),
        floor_grid=r.boolean("floor_grid", d.floor_grid),
        grid_extent=r.number("grid_extent", d.grid_extent, 0.1, 100.0),
        grid_step=r.number("grid_step", d.grid_step, 0.01, 10.0),
        legend=r.boolean("legend", d.legend),
        point_size=r.number("point_size", d.point_size, 1.0, 64.0),
        near=r.number("near", d.near, 1e-4, 10.0),
        far=r.number("far", d.far, 0.1, 1e5),
    )
    if cfg.render.far <= cfg.render.near:
        raise ConfigError(f"{source}: render.far: expected a value above render.near "
                          f"({cfg.render.near:g})")
    r.finish()

    walls = top.take("walls", {})
    if not isinstance(walls, dict):
        raise ConfigError(f"{source}: walls: expected tables [walls.NAME], got {walls!r}")
    for name, table in walls.items():
        w = _Reader(source, table, f"walls.{name}")
        corners = [w.vector(k, 3) for k in ("lower_left", "lower_right", "upper_left")]
        try:
            wall = Wall(name, *corners)
        except WallError as exc:
            raise ConfigError(f"{source}: walls.{name}: {exc}") from exc
        cfg.walls[name] = WallSettings(
            wall,
            monitor=w.number("monitor", None, 0, 64, integer=True),
            fullscreen=w.boolean("fullscreen", None),
            stereo=w.string("stereo", None, STEREO_MODES),
            size=w.vector("size", 2, (), lo=16, integer=True) or None,
        )
        w.finish()
    top.finish()
    return cfg


def load_config(path: str | Path) -> ClientConfig:
    """Read and validate a TOML configuration file."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the configuration file ({exc.strerror})") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return parse_config(data, str(path))
