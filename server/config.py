"""The server's configuration: defaults, a TOML file, the room's walls and what follows from them.

A file may have `[server]`, `[scene]` and `[mapping]` tables and one `[walls.NAME]` table per
screen; `hypercave view`'s files (deploy/desk.toml, deploy/cave-4wall.toml) are accepted as they
are, so one file can describe an installation for both ends (`[client]` gives the walls' default
pixel size, `[render]` is the client's and ignored here). Each key is declared once, on the
field it fills (`protocol.config.setting`), and read from that declaration; the table of every
key is docs/configuration.md, written from the same declarations.

    [server]
    listen = "127.0.0.1:8765"
    tracker = "sim"                 # or "tcp://192.168.0.10:6000"
    sync = false
    sync_timeout_s = 0.1
    control_token_file = "/etc/hypercave/control-token"  # or control_token = "..." (16+ chars)
    trusted_network = false         # true: listen beyond loopback with no token (a closed network)
    max_controls_per_s = 100        # a control client past this is slowed, then disconnected
    tls_cert = "/etc/hypercave/tls/cert.pem"   # with tls_key: wss:// (the token not in clear)
    tls_key = "/etc/hypercave/tls/key.pem"
    origins = ["https://cave.example.org"]  # browser origins accepted (default: none)
    max_connections_per_address = 32

    [scene]
    object = "tesseract"
    mode = "projection"             # or "slice"
    max_error_px = 0.5              # level of detail: on-screen error bound on the largest wall
    max_cells = 400000
    positions = "float32"           # or "float16"
    size_m = 0.05                   # room metres per object unit (default: the room's staging
                                    # sizes each object to its share of the view)
    center_m = [0.0, 1.17, -0.6]    # where the object sits (default: from the walls)
    slice_normal = [1, 1, 1, 1]     # the object turned so the home view meets it along this
    data_dir = "objects"            # control clients may ask for file:NAME inside it (default:
                                    # none); relative to this file's folder
    max_file_mb = 64                # the largest object file read

    [light]                         # 4D light (Hanson & Heng Eq. 3 and 6)
    direction = [1, 1, 1, 1]        # toward the light (or position = [x, y, z, w]: a point light)
    frame = "view"                  # "view": rides with the walker; "world": fixed in 4D space
    specular = 1.0                  # I_1 (diffuse I_0 = 1)
    shininess = 32                  # k
    ambient = 0.0
    two_sided = false

    [tracker]                       # a real chassis: transmitter frame and units -> room
    rotation = [[0, 1, 0], [0, 0, -1], [-1, 0, 0]]    # rows; transmitter axes to room axes
    translation_m = [0.0, 1.5, -1.0]                   # transmitter origin in the room
    metres_per_unit = 0.0254                           # inches

    [mapping]
    radius_m = 0.955
    home_m = [0.0, 1.6, 0.0]
    projection_hands = "eye_distance"  # or "scale": hands apart, the 3D object bigger (Fig. 16)
    mode_button_sensor = "right"    # whose buttons switch: right, left, head, any, or an address
    mode_button_mask = 0x01         # its button 1 toggles projection / slice
    freeze_button_sensor = "right"
    freeze_button_mask = 0x02       # button 2 freezes the view

    [mapping.slice_depth]           # hand distance -> depth (also eye_distance, scale)
    at_low = -2.0                   # hands together (low_m, default 0.15 m)
    neutral = 0.0                   # shoulder-wide (neutral_m +- dead_zone_m)
    at_high = 2.0                   # arms wide (high_m)

    [walls.desk]
    lower_left = [-0.30, 1.00, -0.60]
    lower_right = [0.30, 1.00, -0.60]
    upper_left = [-0.30, 1.34, -0.60]
    size = [1280, 720]              # pixels (default: [client] size, else 1280 x 720)
"""

from __future__ import annotations

import os
import ssl
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from protocol.config import (
    WALL_KEYS,
    ConfigError,
    FilePath,
    Flag,
    Number,
    Rule,
    Strings,
    Text,
    Vector,
    declared,
    decode_toml,
    read_table,
    setting,
    sub_table,
    where,
)
from server.mapping.config import MappingConfig
from server.room import Staging, stage_room
from server.scene_config import LIGHT_KEYS, SceneSettings

#: The wall used when the configuration names none: the client's desk monitor (0.6 x 0.34 m).
DESK_WALLS = {
    "desk": {
        "lower_left": [-0.30, 1.00, -0.60],
        "lower_right": [0.30, 1.00, -0.60],
        "upper_left": [-0.30, 1.34, -0.60],
        "size": [1280, 720],
    }
}

#: The environment variable a control token may come from (a service's EnvironmentFile).
TOKEN_ENV = "HYPERCAVE_CONTROL_TOKEN"


def _listen(value: Any) -> str:
    """[server] listen: a string parse_listen takes (its error is the reason)."""
    if not isinstance(value, str):
        raise ValueError
    parse_listen(value)
    return value


def _token(value: Any) -> str:
    """[server] control_token: a usable token; the reason never quotes it."""
    from server.tokens import HOW_TO_MAKE, token_problem

    found = token_problem(value)
    if found:
        raise ValueError(f"{found}: {HOW_TO_MAKE}")
    return value


def _mebibytes(mb: float) -> int:
    """A size in MiB as bytes."""
    return int(mb * (1 << 20))


_POSITIVE = Number(above=0)


@dataclass
class ServerConfig(SceneSettings):
    """Everything `hypercave serve` and `ServerApp` need; the command line overrides a file.

    The fields a file sets are declared by their keys (`setting`): [server] here, [scene] here
    and in SceneSettings; [light], [tracker], [mapping] and the walls are kept as tables.
    """

    source: str = "<defaults>"
    listen: str = setting(Rule("HOST:PORT (e.g. 127.0.0.1:8765)", _listen), "127.0.0.1:8765",
                          "where the screens connect", table="server")
    tracker: str = setting(Text(what="sim, sim:SCRIPT, tcp://HOST:PORT or browser"), "sim",
                           "the tracker: simulated, a MotionStar chassis or a headset",
                           table="server")
    rate_hz: float = setting(_POSITIVE, 80.0, "the tracker's measurement rate", table="server",
                             unit="Hz")
    sync: bool = setting(Flag(), False, "swap barrier: every wall (and eye) presents together",
                         table="server")
    sync_timeout_s: float = setting(_POSITIVE, 0.1, "a screen slower than this leaves the "
                                    "barrier, rejoins later", table="server", unit="s")
    control_token: str | None = setting(Rule("a token of 16 or more characters", _token), None,
                                        "the token control clients must give",
                                        table="server")
    # read by `secure()` at start, not at load
    control_token_file: str | None = setting(FilePath(what="a path"), None, "a file holding "
                                             "the token", table="server")
    # listening beyond loopback without a token is allowed
    trusted_network: bool = setting(Flag(), False, "listen beyond loopback with no token (a "
                                    "closed network)", table="server")
    max_controls_per_s: float = setting(_POSITIVE, 100.0, "a control client past this is "
                                        "slowed, then disconnected", table="server")
    # PEM certificate (chain) and its key: serve wss://
    tls_cert: str | None = setting(FilePath(what="a path to a PEM file"), None, "the "
                                   "certificate (chain), with tls_key: wss://", table="server")
    tls_key: str | None = setting(FilePath(what="a path to a PEM file"), None, "its private "
                                  "key", table="server")
    allowed_origins: tuple[str, ...] = setting(Strings(), (), "browser origins accepted, such "
                                               "as \"https://host\"", name="origins",
                                               table="server")
    max_connections_per_address: int = setting(Number(1, integer=True), 32, "connections one "
                                               "address may hold", table="server")
    status_interval_s: float = setting(_POSITIVE, 1.0, "the status line's period",
                                       table="server", unit="s")
    lost_after_s: float = setting(_POSITIVE, 0.25, "no sample this long: frames say tracking "
                                  "lost", table="server", unit="s")
    mode: str = setting(Text(("projection", "slice")), "projection", "the method shown first",
                        table="scene")
    # The object turned at start so that the home view (normal (0, 0, 0, 1)) meets it along
    # this 4D direction: the slice normal at home (Murata's (1, 1, 1, 1) cut), or the line of
    # sight of the projection. None: the object as built.
    slice_normal: tuple[float, float, float, float] | None = setting(
        Vector(4, nonzero=True), None, "the object turned so the home view meets it along "
        "this", table="scene")
    # The folder control clients' file:NAME objects are read from (None: they are refused);
    # the operator's own object (--scene file:PATH) may be anywhere.
    data_dir: str | None = setting(FilePath(what="a folder's path"), None, "control clients "
                                   "may ask for file:NAME inside it", table="scene")
    max_file_bytes: int = setting(_POSITIVE, 64, "the largest object file read",
                                  name="max_file_mb", table="scene", unit="MiB",
                                  store=_mebibytes)
    # [light] of a file: LightingParams keyword arguments, and the frame the light is given in.
    light: dict[str, Any] = field(default_factory=dict)
    # [tracker] of a file: TrackerToRoom.from_config keys, for a tcp:// chassis.
    tracker_to_room: dict[str, Any] = field(default_factory=dict)
    walls: dict[str, dict[str, Any]] = field(default_factory=lambda: dict(DESK_WALLS))
    mapping: dict[str, Any] = field(default_factory=dict)
    log_json: bool = False
    gc_freeze: bool = True  # move start-up objects out of the garbage collector's walks

    def secure(self) -> None:
        """Check what the server would expose, before it listens; ConfigError says what to do.

        Reads the token from TOKEN_ENV or `control_token_file` when none is set; refuses a
        placeholder, empty or short token, and a listen address beyond loopback with no token
        unless `trusted_network`. No message quotes a token.
        """
        from server.tokens import HOW_TO_MAKE, token_problem

        env = os.environ.get(TOKEN_ENV)
        if self.control_token is None and env is not None:
            self.control_token, where = env, f"${TOKEN_ENV}"
        elif self.control_token is None and self.control_token_file:
            try:
                self.control_token = Path(self.control_token_file).read_text(
                    encoding="utf-8").strip()
            except (OSError, UnicodeDecodeError) as exc:
                raise ConfigError(
                    f"{self.source} [server] control_token_file: cannot read "
                    f"{self.control_token_file} ({getattr(exc, 'strerror', None) or exc}); "
                    f"make it with `hypercave serve --new-token > FILE`") from None
            where = f"the token file {self.control_token_file}"
        else:
            where = f"the control token of {self.source}"
        if self.control_token is not None:
            problem = token_problem(self.control_token)
            if problem:
                raise ConfigError(f"{where} {problem}: {HOW_TO_MAKE}")
        if (self.tls_cert is None) != (self.tls_key is None):
            raise ConfigError(f"{self.source}: tls_cert and tls_key go together (a certificate "
                              "and its private key, PEM)")
        self.tls_context()  # a certificate that cannot be loaded stops the start here
        if self.data_dir is not None and not Path(self.data_dir).is_dir():
            raise ConfigError(f"{self.source} [scene] data_dir {self.data_dir} is not a folder")
        host, _ = self.listen_host_port()
        if self.control_token is None and not self.trusted_network and not _is_loopback(host):
            raise ConfigError(
                f"listening on {host} (beyond loopback) with no control token: set [server] "
                f"control_token_file ({HOW_TO_MAKE}), or pass --trusted-network if every "
                "machine that can reach this address may watch")

    def tls_context(self) -> ssl.SSLContext | None:
        """The server's TLS context from `tls_cert` and `tls_key` (None: plain ws://)."""
        if self.tls_cert is None or self.tls_key is None:
            return None
        context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        context.minimum_version = ssl.TLSVersion.TLSv1_2
        try:
            context.load_cert_chain(self.tls_cert, self.tls_key)
        except (OSError, ssl.SSLError) as exc:
            raise ConfigError(f"{self.source}: cannot load the TLS certificate {self.tls_cert} "
                              f"with key {self.tls_key}: {getattr(exc, 'strerror', None) or exc}"
                              ) from None
        return context

    def exposed_in_clear(self) -> bool:
        """Whether a control token would cross the network unencrypted (beyond loopback,
        no TLS): worth one warning at start."""
        return (self.control_token is not None and self.tls_cert is None
                and not _is_loopback(self.listen_host_port()[0]))

    def listen_host_port(self) -> tuple[str, int]:
        """(host, port) of `listen` ("HOST:PORT", "[v6]:PORT" or ":PORT" for loopback)."""
        return parse_listen(self.listen)

    def room(self) -> dict[str, Any]:
        """The `welcome.room` map: walls (corners, pixels) and how the room stages the scene."""
        staging = self.staging()
        return {
            "units": "m",
            "walls": {name: {k: list(v) if isinstance(v, list | tuple) else v
                             for k, v in w.items() if k in ("lower_left", "lower_right",
                                                            "upper_left", "size")}
                      for name, w in self.walls.items()},
            "object_center_m": list(staging.object_center_m),
            "object_radius_m": staging.object_radius_m,
            "staging": staging.as_dict(),
        }

    def staging(self) -> Staging:
        """How the walls stage the scene (home, R, the object), with the file's explicit
        [mapping] home_m / radius_m and [scene] center_m winning."""
        return stage_room(self.walls, home_m=self.mapping.get("home_m"),
                          radius_m=self.mapping.get("radius_m"), center_m=self.center_m)

    def largest_wall(self) -> tuple[str, float, float, float]:
        """(name, width m, height m, pixels per metre) of the wall with the largest area."""
        best = None
        for name, w in self.walls.items():
            ll, lr, ul = (np.asarray(w[k], dtype=float) for k in ("lower_left", "lower_right",
                                                                   "upper_left"))
            width, height = float(np.linalg.norm(lr - ll)), float(np.linalg.norm(ul - ll))
            px_w, px_h = w.get("size", (1280, 720))
            ppm = max(px_w / width, px_h / height)
            if best is None or width * height > best[1] * best[2]:
                best = (name, width, height, ppm)
        assert best is not None
        return best

def _is_loopback(host: str) -> bool:
    """Whether a listen host is this machine only (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]").split("%", 1)[0]).is_loopback
    except ValueError:
        return False


def parse_listen(text: str) -> tuple[str, int]:
    """"HOST:PORT" -> (host, port); ":PORT" or "PORT" binds loopback."""
    text = text.strip()
    if text.startswith("["):
        host, _, port = text[1:].partition("]:")
    elif text.count(":") == 1:
        host, _, port = text.partition(":")
    elif text.isdigit():
        host, port = "", text
    else:
        raise ConfigError(f"listen address {text!r} must be HOST:PORT (e.g. 127.0.0.1:8765)")
    try:
        number = int(port)
    except ValueError:
        raise ConfigError(f"listen address {text!r}: port {port!r} is not a number") from None
    if not 0 <= number <= 65535:
        raise ConfigError(f"listen address {text!r}: port {number} out of range")
    return host or "127.0.0.1", number


#: The keys of each table a server file may have, as their owners declare them.
SERVER_TABLES = {
    "server": declared(ServerConfig, "server"),
    "scene": declared(ServerConfig, "scene"),
    "light": LIGHT_KEYS + declared(ServerConfig, "light"),
    "mapping": declared(MappingConfig, "mapping"),
    "walls.NAME": WALL_KEYS,
}


def _light(table: dict[str, Any], src: str) -> tuple[dict[str, Any], str]:
    """The [light] table as LightingParams keywords (checked by building them) and its frame."""
    from server.fourd.lighting import LightingError, LightingParams

    values = read_table(table, SERVER_TABLES["light"], src, "light")
    frame = values.pop("light_frame", "view")
    params = {"mode": "4d", **values}
    try:
        LightingParams(**params)
    except (LightingError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where(src, 'light')}: {exc}") from None
    return params, frame


def _walls(walls: dict[str, Any], default_size: Any, src: str) -> dict[str, dict[str, Any]]:
    """The [walls.NAME] tables: corners (lists of floats) and pixels, each wall checked."""
    out = {}
    for name, wall in walls.items():
        table = f"walls.{name}"
        # a wall without its own size takes the default, checked as its own would be
        sized = {"size": default_size, **wall} if isinstance(wall, dict) else wall
        values = read_table(sized, WALL_KEYS, src, table)
        corners = {k: list(values[k]) for k in ("lower_left", "lower_right", "upper_left")}
        ll, lr, ul = (np.asarray(corners[k]) for k in ("lower_left", "lower_right",
                                                       "upper_left"))
        if min(np.linalg.norm(lr - ll), np.linalg.norm(ul - ll)) < 1e-6:
            raise ConfigError(f"{where(src, table)}: the wall has a zero-length edge")
        out[name] = {**corners, "size": list(values["size"])}
    return out


def load_config(path: str | Path, base: ServerConfig | None = None) -> ServerConfig:
    """Read a TOML file over `base` (defaults); ConfigError names the file, table and key."""
    path = Path(path)
    src = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{src}: cannot read the configuration file "
                          f"({exc.strerror or exc})") from exc
    data = decode_toml(raw, src)
    cfg = base or ServerConfig()
    cfg.source = src
    for name in ("server", "scene"):
        values = read_table(sub_table(data, name, src), SERVER_TABLES[name], src, name,
                            folder=path.parent)
        for attr, value in values.items():
            setattr(cfg, attr, value)

    light = sub_table(data, "light", src)
    if light:
        cfg.light, cfg.light_frame = _light(light, src)

    tracker = sub_table(data, "tracker", src)
    if tracker:
        from protocol.motionstar import TrackerToRoom

        TrackerToRoom.from_config(tracker, src)
        cfg.tracker_to_room = dict(tracker)

    # a viewer's [client] size is every wall's default (its checks are the viewer's)
    client = data.get("client", {})
    default_size = client.get("size", [1280, 720]) if isinstance(client, dict) else [1280, 720]
    walls = sub_table(data, "walls", src)
    if walls:
        cfg.walls = _walls(walls, default_size, src)

    cfg.mapping.update(read_table(sub_table(data, "mapping", src), SERVER_TABLES["mapping"],
                                  src, "mapping"))
    return cfg
