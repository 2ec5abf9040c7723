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

from dataclasses import dataclass, field
from pathlib import Path

from client.errors import ConfigError, WallError
from client.offaxis import Wall
from client.renderer import RenderOptions
from protocol.config import (
    STEREO_MODES,
    WALL_KEYS,
    Flag,
    Number,
    Rule,
    Text,
    Vector,
    check_known,
    declared,
    decode_toml,
    read_table,
    setting,
    sub_table,
    where,
)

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


def _server(value: object) -> str:
    """[client] server: a websocket address."""
    if not isinstance(value, str) or not value.startswith(("ws://", "wss://")):
        raise ValueError
    return value


@dataclass
class ClientConfig:
    """Everything `hypercave view` reads from a file (command-line options override it)."""

    source: str = "<defaults>"
    server: str | None = setting(Rule("a ws://HOST:PORT address", _server), None,
                                 "the server (default: ws://127.0.0.1:8765)", table="client")
    name: str = setting(Text(), "", "this viewer's name, as the server reports it",
                        table="client")
    stereo: str = setting(Text(STEREO_MODES), "mono", "how the two eyes are shown",
                          table="client")
    stereo_fallback: str = setting(Text(tuple(m for m in STEREO_MODES if m != "quad-buffer")),
                                   "side-by-side", "the mode used when quad-buffer stereo is "
                                   "not available", table="client")
    eye_separation: float | None = setting(Number(0.0, 0.2), None, "the eyes' distance apart "
                                           "(none: the eyes the server sends)", table="client",
                                           unit="m")
    size: tuple[int, int] = setting(Vector(2, lo=16, integer=True), (1280, 720), "the "
                                    "window's (or every wall's) pixels", table="client",
                                    unit="px")
    fullscreen: bool = setting(Flag(), False, "the window fills its monitor", table="client")
    monitor: int = setting(Number(0, 64, integer=True), 0, "the monitor a full screen "
                           "window is on", table="client")
    samples: int = setting(Number(0, 32, integer=True), 4, "multisampling (0: none)",
                           table="client")
    hold_rate: bool = setting(Flag(), True, "while frames take longer than the server's "
                              "display period, draw with fewer samples, then fewer pixels "
                              "(client.quality)", table="client")
    control_token: str | None = setting(Text(), None, "the token for sending controls",
                                        table="client")
    # read by `token()`, not at load
    control_token_file: str | None = setting(Text(what="a path"), None, "a file holding the "
                                             "token", table="client")
    tls_ca: str | None = setting(Text(what="a path"), None, "wss://: the CA file that vouches "
                                 "for the server's certificate", table="client")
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


#: The keys of each table a viewer's file may have, as their owners declare them.
CLIENT_TABLES = {
    "client": declared(ClientConfig, "client"),
    "render": declared(RenderOptions),
    "walls.NAME": WALL_KEYS,
}


def parse_config(data: dict, source: str = "<config>") -> ClientConfig:
    """Validate a decoded TOML document into a ClientConfig."""
    check_known(data, ("client", "render", "walls"), source)
    cfg = ClientConfig(source=source, **read_table(sub_table(data, "client", source),
                                                   CLIENT_TABLES["client"], source, "client"))
    cfg.render = RenderOptions(**read_table(sub_table(data, "render", source),
                                            CLIENT_TABLES["render"], source, "render"))
    if cfg.render.far <= cfg.render.near:
        raise ConfigError(f"{where(source, 'render', 'far')}: expected a value above "
                          f"[render] near ({cfg.render.near:g})")
    for name, table in sub_table(data, "walls", source).items():
        values = read_table(table, WALL_KEYS, source, f"walls.{name}")
        corners = [values.pop(k) for k in ("lower_left", "lower_right", "upper_left")]
        try:
            wall = Wall(name, *corners)
        except WallError as exc:
            raise ConfigError(f"{where(source, f'walls.{name}')}: {exc}") from exc
        cfg.walls[name] = WallSettings(wall, **values)
    return cfg


def load_config(path: str | Path) -> ClientConfig:
    """Read and validate a TOML configuration file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the configuration file ({exc.strerror})") from exc
    return parse_config(decode_toml(raw, str(path)), str(path))
