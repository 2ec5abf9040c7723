"""The server's configuration: defaults, a TOML file, the room's walls and what follows from them.

A file may have `[server]`, `[scene]` and `[mapping]` tables and one `[walls.NAME]` table per
screen; `hypercave view`'s files (deploy/desk.toml, deploy/cave-4wall.toml) are accepted as they
are, so one file can describe an installation for both ends (`[client]` gives the walls' default
pixel size, `[render]` is the client's and ignored here).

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

import math
import os
import ssl
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from server.mapping.config import PROJECTION_HANDS, button_sensor_ok, mask_ok
from server.room import Staging, stage_room


class ConfigError(ValueError):
    """A configuration value the server cannot use; the message names the file and key."""


#: The wall used when the configuration names none: the client's desk monitor (0.6 x 0.34 m).
DESK_WALLS = {
    "desk": {
        "lower_left": [-0.30, 1.00, -0.60],
        "lower_right": [0.30, 1.00, -0.60],
        "upper_left": [-0.30, 1.34, -0.60],
        "size": [1280, 720],
    }
}

_SERVER_KEYS = {"listen", "tracker", "sync", "sync_timeout_s", "control_token",
                "control_token_file", "trusted_network", "max_controls_per_s", "tls_cert",
                "tls_key", "rate_hz",
                "status_interval_s", "lost_after_s", "origins", "max_connections_per_address"}
_SCENE_KEYS = {"object", "mode", "params", "resolution", "max_error_px", "max_cells",
               "display_hz", "positions", "size_m", "center_m", "slice_normal", "data_dir",
               "max_file_mb"}
#: The environment variable a control token may come from (a service's EnvironmentFile).
TOKEN_ENV = "HYPERCAVE_CONTROL_TOKEN"
_TRACKER_KEYS = {"rotation", "translation_m", "metres_per_unit", "body_rotation"}
_LIGHT_KEYS = {"direction", "position", "frame", "diffuse", "specular", "shininess", "ambient",
               "two_sided"}
_WALL_KEYS = {"lower_left", "lower_right", "upper_left", "size", "monitor", "fullscreen",
              "stereo"}
_MAPPING_SCALARS = {"radius_m", "hold_s", "ease_s", "max_speed_mps", "ipd_m", "lead_s",
                    "head", "left", "right"}
_MAPPING_VECTORS = {"home_m", "transmitter_m", "eye_offset_m"}
# Named choices: what the hand distance sets in projection, whose buttons switch the mode and
# freeze (checked here so the error names the file and key, as for every other key).
_MAPPING_CHOICES = {"projection_hands", "mode_button_sensor", "freeze_button_sensor"}
_MAPPING_MASKS = {"mode_button_mask", "freeze_button_mask"}
# Hand distance -> eye distance / 3D scale / slice depth, as [mapping.slice_depth] tables.
_MAPPING_TABLES = {"eye_distance", "scale", "slice_depth"}
_DISTANCE_MAP_KEYS = {"at_low", "neutral", "at_high", "low_m", "neutral_m", "high_m",
                      "dead_zone_m"}


@dataclass
class ServerConfig:
    """Everything `hypercave serve` and `ServerApp` need; the command line overrides a file."""

    source: str = "<defaults>"
    listen: str = "127.0.0.1:8765"
    tracker: str = "sim"
    rate_hz: float = 80.0
    sync: bool = False
    sync_timeout_s: float = 0.1
    control_token: str | None = None
    control_token_file: str | None = None  # read by `secure()` at start, not at load
    trusted_network: bool = False  # listening beyond loopback without a token is allowed
    max_controls_per_s: float = 100.0
    tls_cert: str | None = None  # PEM certificate (chain) and its key: serve wss://
    tls_key: str | None = None
    allowed_origins: tuple[str, ...] = ()
    max_connections_per_address: int = 32
    object_name: str = "tesseract"
    mode: str = "projection"
    params: dict[str, Any] = field(default_factory=dict)
    resolution: int | None = None
    max_error_px: float = 0.5
    max_cells: int = 400_000
    display_hz: float | None = None  # the frame rate displays must keep; None: rate_hz
    positions_dtype: str = "float32"
    size_m: float | None = None
    center_m: tuple[float, float, float] | None = None
    # The object turned at start so that the home view (normal (0, 0, 0, 1)) meets it along
    # this 4D direction: the slice normal at home (Murata's (1, 1, 1, 1) cut), or the line of
    # sight of the projection. None: the object as built.
    slice_normal: tuple[float, float, float, float] | None = None
    # The folder control clients' file:NAME objects are read from (None: they are refused);
    # the operator's own object (--scene file:PATH) may be anywhere.
    data_dir: str | None = None
    max_file_bytes: int = 64 << 20
    # [light] of a file: LightingParams keyword arguments, and the frame the light is given in.
    light: dict[str, Any] = field(default_factory=dict)
    light_frame: str = "view"
    # [tracker] of a file: TrackerToRoom.from_config keys, for a tcp:// chassis.
    tracker_to_room: dict[str, Any] = field(default_factory=dict)
    walls: dict[str, dict[str, Any]] = field(default_factory=lambda: dict(DESK_WALLS))
    mapping: dict[str, Any] = field(default_factory=dict)
    status_interval_s: float = 1.0
    lost_after_s: float = 0.25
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


def _finite_list(value: Any, n: int) -> bool:
    """Whether `value` is a list of `n` finite numbers (booleans are not numbers here)."""
    return (isinstance(value, list) and len(value) == n
            and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                    for x in value))


def _vec3(value: Any, where: str) -> list[float]:
    if not _finite_list(value, 3):
        raise ConfigError(f"{where} must be a list of 3 finite numbers, got {value!r}")
    return [float(x) for x in value]


def _distance_map(value: Any, where: str) -> Any:
    from server.mapping.hands import DistanceMap

    if not isinstance(value, dict):
        raise ConfigError(f"{where} must be a table")
    _check_keys(value, _DISTANCE_MAP_KEYS, where)
    numbers = {k: _number(v, f"{where} {k}") for k, v in value.items()}
    missing = sorted({"at_low", "neutral", "at_high"} - set(numbers))
    if missing:
        raise ConfigError(f"{where} needs {', '.join(missing)} (the values at hands together, "
                          "shoulder-wide and arms wide)")
    try:
        return DistanceMap(**numbers)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _projection_hands(value: Any, where: str) -> str:
    """[mapping] projection_hands: "eye_distance" (Murata Table 3) or "scale" (Fig. 16)."""
    # `hypercave map --hands` spells it eye-distance; the file takes either spelling.
    choice = value.replace("-", "_") if isinstance(value, str) else value
    if choice not in PROJECTION_HANDS:
        raise ConfigError(f"{where} must be \"eye_distance\" (hands apart: the 4D eye nearer) "
                          f"or \"scale\" (hands apart: the 3D object bigger), got {value!r}")
    return choice


def _button_sensor(value: Any, where: str) -> str | int:
    """[mapping] mode_button_sensor / freeze_button_sensor: a role, "any", or an address."""
    if button_sensor_ok(value):
        return value
    raise ConfigError(f"{where} must be \"right\", \"left\", \"head\", \"any\" or a sensor's "
                      f"FBB address, got {value!r}")


def _normal4(value: Any, where: str) -> tuple[float, float, float, float]:
    if not _finite_list(value, 4) or math.hypot(*value) < 1e-9:
        raise ConfigError(f"{where} must be a list of 4 finite numbers, not all 0, got {value!r}")
    return tuple(float(x) for x in value)  # type: ignore[return-value]


def _light(table: dict[str, Any], where: str) -> tuple[dict[str, Any], str]:
    """The [light] table as LightingParams keywords (checked by building them) and its frame."""
    from server.fourd.lighting import LightingError, LightingParams

    frame = table.get("frame", "view")
    if frame not in ("view", "world"):
        raise ConfigError(f"{where} frame must be \"view\" or \"world\", got {frame!r}")
    params: dict[str, Any] = {"mode": "4d"}
    if "direction" in table:
        params["light_dir"] = _normal4(table["direction"], f"{where} direction")
    if "position" in table:
        position = table["position"]
        if not _finite_list(position, 4):
            raise ConfigError(f"{where} position must be a list of 4 finite numbers, "
                              f"got {position!r}")
        params["light_pos"] = tuple(float(x) for x in position)
    for key in ("diffuse", "specular", "shininess", "ambient"):
        if key in table:
            params[key] = _number(table[key], f"{where} {key}", 0.0)
    if "two_sided" in table:
        if not isinstance(table["two_sided"], bool):
            raise ConfigError(f"{where} two_sided must be true or false")
        params["two_sided"] = table["two_sided"]
    try:
        LightingParams(**params)
    except (LightingError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return params, frame


def _number(value: Any, where: str, lo: float = -math.inf, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    if positive and value <= 0 or value < lo:
        raise ConfigError(f"{where} must be {'> 0' if positive else f'>= {lo}'}, got {value!r}")
    return float(value)


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; "
                          f"known: {', '.join(sorted(allowed))}")


def _table(data: dict, name: str, src: str) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"{src}: [{name}] must be a table")
    return table


def load_config(path: str | Path, base: ServerConfig | None = None) -> ServerConfig:
    """Read a TOML file over `base` (defaults); ConfigError names the file and the key."""
    path = Path(path)
    src = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read {src}: {exc.strerror or exc}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{src} is not valid TOML: {exc}") from exc
    cfg = base or ServerConfig()
    cfg.source = src
    server = _table(data, "server", src)
    _check_keys(server, _SERVER_KEYS, f"{src} [server]")
    for key in ("listen", "tracker"):
        if key in server and not isinstance(server[key], str):
            raise ConfigError(f"{src} [server] {key} must be a string, got {server[key]!r}")
    if "listen" in server:
        try:
            parse_listen(server["listen"])
        except ConfigError as exc:
            raise ConfigError(f"{src} [server] listen: {exc}") from None
        cfg.listen = server["listen"]
    if "tracker" in server:
        cfg.tracker = server["tracker"]
    if "sync" in server:
        if not isinstance(server["sync"], bool):
            raise ConfigError(f"{src} [server] sync must be true or false")
        cfg.sync = server["sync"]
    if "sync_timeout_s" in server:
        cfg.sync_timeout_s = _number(server["sync_timeout_s"], f"{src} [server] sync_timeout_s",
                                     positive=True)
    if "control_token" in server:
        from server.tokens import HOW_TO_MAKE, token_problem

        token = server["control_token"]
        problem = token_problem(token)
        if problem:
            raise ConfigError(f"{src} [server] control_token {problem}: {HOW_TO_MAKE}")
        cfg.control_token = token
    if "control_token_file" in server:
        if not isinstance(server["control_token_file"], str) or not server["control_token_file"]:
            raise ConfigError(f"{src} [server] control_token_file must be a path")
        cfg.control_token_file = str(path.parent / server["control_token_file"])
    if "trusted_network" in server:
        if not isinstance(server["trusted_network"], bool):
            raise ConfigError(f"{src} [server] trusted_network must be true or false")
        cfg.trusted_network = server["trusted_network"]
    for key in ("tls_cert", "tls_key"):
        if key in server:
            if not isinstance(server[key], str) or not server[key]:
                raise ConfigError(f"{src} [server] {key} must be a path to a PEM file")
            setattr(cfg, key, str(path.parent / server[key]))
    if "max_controls_per_s" in server:
        cfg.max_controls_per_s = _number(server["max_controls_per_s"],
                                         f"{src} [server] max_controls_per_s", positive=True)
    if "origins" in server:
        origins = server["origins"]
        if not isinstance(origins, list) or not all(isinstance(o, str) and o for o in origins):
            raise ConfigError(f"{src} [server] origins must be a list of strings such as "
                              f"\"https://host\"")
        cfg.allowed_origins = tuple(origins)
    if "max_connections_per_address" in server:
        cfg.max_connections_per_address = int(_number(
            server["max_connections_per_address"], f"{src} [server] max_connections_per_address",
            1))
    for key in ("rate_hz", "status_interval_s", "lost_after_s"):
        if key in server:
            setattr(cfg, key, _number(server[key], f"{src} [server] {key}", positive=True))

    scene = _table(data, "scene", src)
    _check_keys(scene, _SCENE_KEYS, f"{src} [scene]")
    if "object" in scene:
        if not isinstance(scene["object"], str):
            raise ConfigError(f"{src} [scene] object must be a string")
        cfg.object_name = scene["object"]
    if "mode" in scene:
        if scene["mode"] not in ("projection", "slice"):
            raise ConfigError(f"{src} [scene] mode must be projection or slice")
        cfg.mode = scene["mode"]
    if "params" in scene:
        if not isinstance(scene["params"], dict):
            raise ConfigError(f"{src} [scene] params must be a table")
        cfg.params = dict(scene["params"])
    if "resolution" in scene:
        cfg.resolution = int(_number(scene["resolution"], f"{src} [scene] resolution", 1))
    if "max_error_px" in scene:
        cfg.max_error_px = _number(scene["max_error_px"], f"{src} [scene] max_error_px",
                                   positive=True)
    if "max_cells" in scene:
        cfg.max_cells = int(_number(scene["max_cells"], f"{src} [scene] max_cells", 1))
    if "display_hz" in scene:
        cfg.display_hz = _number(scene["display_hz"], f"{src} [scene] display_hz",
                                 positive=True)
    if "positions" in scene:
        if scene["positions"] not in ("float16", "float32"):
            raise ConfigError(f"{src} [scene] positions must be float16 or float32")
        cfg.positions_dtype = scene["positions"]
    if "size_m" in scene:
        cfg.size_m = _number(scene["size_m"], f"{src} [scene] size_m", positive=True)
    if "center_m" in scene:
        cfg.center_m = tuple(_vec3(scene["center_m"], f"{src} [scene] center_m"))
    if "slice_normal" in scene:
        cfg.slice_normal = _normal4(scene["slice_normal"], f"{src} [scene] slice_normal")
    if "data_dir" in scene:
        if not isinstance(scene["data_dir"], str) or not scene["data_dir"]:
            raise ConfigError(f"{src} [scene] data_dir must be a folder's path")
        cfg.data_dir = str(path.parent / scene["data_dir"])
    if "max_file_mb" in scene:
        cfg.max_file_bytes = int(_number(scene["max_file_mb"], f"{src} [scene] max_file_mb",
                                         positive=True) * (1 << 20))

    light = _table(data, "light", src)
    _check_keys(light, _LIGHT_KEYS, f"{src} [light]")
    if light:
        cfg.light, cfg.light_frame = _light(light, f"{src} [light]")

    tracker = _table(data, "tracker", src)
    _check_keys(tracker, _TRACKER_KEYS, f"{src} [tracker]")
    if tracker:
        from protocol.motionstar import TrackerToRoom

        try:
            TrackerToRoom.from_config(tracker)
        except ValueError as exc:
            raise ConfigError(f"{src} [tracker]: {exc}") from None
        cfg.tracker_to_room = dict(tracker)

    client = data.get("client", {})
    default_size = client.get("size", [1280, 720]) if isinstance(client, dict) else [1280, 720]
    walls = _table(data, "walls", src)
    if walls:
        cfg.walls = {}
        for name, wall in walls.items():
            where = f"{src} [walls.{name}]"
            if not isinstance(wall, dict):
                raise ConfigError(f"{where} must be a table")
            _check_keys(wall, _WALL_KEYS, where)
            try:
                corners = {k: _vec3(wall[k], f"{where} {k}")
                           for k in ("lower_left", "lower_right", "upper_left")}
            except KeyError as exc:
                raise ConfigError(f"{where} needs {exc.args[0]}") from None
            size = wall.get("size", default_size)
            if (not isinstance(size, list) or len(size) != 2
                    or not all(isinstance(v, int) and v > 0 for v in size)):
                raise ConfigError(f"{where} size must be [width, height] in pixels")
            ll, lr, ul = (np.asarray(corners[k]) for k in ("lower_left", "lower_right",
                                                           "upper_left"))
            if min(np.linalg.norm(lr - ll), np.linalg.norm(ul - ll)) < 1e-6:
                raise ConfigError(f"{where} has a zero-length edge")
            cfg.walls[name] = {**corners, "size": list(size)}

    mapping = _table(data, "mapping", src)
    _check_keys(mapping, _MAPPING_SCALARS | _MAPPING_VECTORS | _MAPPING_TABLES
                | _MAPPING_CHOICES | _MAPPING_MASKS, f"{src} [mapping]")
    for key, value in mapping.items():
        where = f"{src} [mapping] {key}"
        if key == "projection_hands":
            cfg.mapping[key] = _projection_hands(value, where)
        elif key in _MAPPING_CHOICES:
            cfg.mapping[key] = _button_sensor(value, where)
        elif key in _MAPPING_MASKS:
            if not mask_ok(value):
                raise ConfigError(f"{where} must be an integer 0..0xFFFF (the button bits, "
                                  f"e.g. 0x01 for button 1, 0 for none), got {value!r}")
            cfg.mapping[key] = value
        elif key in _MAPPING_TABLES:
            cfg.mapping[key] = _distance_map(value, f"{src} [mapping.{key}]")
        elif key in _MAPPING_VECTORS:
            cfg.mapping[key] = tuple(_vec3(value, where))
        elif key in ("head", "left", "right"):
            cfg.mapping[key] = int(_number(value, where, 1))
        else:
            cfg.mapping[key] = _number(value, where, 0.0)
    return cfg
