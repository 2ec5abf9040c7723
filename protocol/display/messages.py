"""The display-protocol messages as dataclasses, each with its wire fields and their checks.

Every message class has `TYPE` (the wire "type" string), `to_wire()` (a msgpack-ready map
without "type") and `from_wire(map)` (validated; raises DisplayProtocolError only).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from protocol.display.colormaps import HUE_DEGREES
from protocol.display.errors import DisplayProtocolError, ErrorCode
from protocol.display.fields import (
    FLOATS,
    INDICES,
    Array,
    Bool,
    Float,
    Int,
    Kind,
    ListOf,
    MapOf,
    Matrix,
    Optional,
    Plain,
    Str,
    bad,
)

PROTOCOL_VERSION = "hypercave.v1"
ROLES = ("display", "control", "monitor")
EYES = ("mono", "left", "right", "stereo")
MODES = ("projection", "slice")
# A control may also ask for "toggle": the server flips the mode it holds, so a screen
# that never saw the current mode (serve --mode slice, the hand button) needs no copy of it.
CONTROL_MODES = (*MODES, "toggle")
# The order of a control's rotation6 angles: the screens and the server must agree on it.
ROTATION6_PLANES = ("xy", "xz", "xw", "yz", "yw", "zw")
TRACKING_STATES = ("ok", "lost")
#: Suggested names; the protocol carries any short string so newer servers can add some.
DRAW_MODES = ("solid", "wireframe", "points", "transparent")
#: What a control's draw_mode asks the server for (Murata's drawing mode), besides "toggle".
CONTROL_DRAW_MODES = ("polygon", "wireframe")
COLORINGS = ("lighting", "scalar", "w_depth", "flat", "lit3d")
#: Colour maps of the hue cue: the hue wheel blue to red ("hue": slice depth, w, 4D depth), and
#: blue into yellow (Murata Fig. 9's 1/z, coloured by x).
COLOR_MAPS = tuple(HUE_DEGREES)
#: What the viewer's L key steps through, in this order (the server passes the name on to
#: the scene; "3d" is the 3D comparison light).
LIGHTING_MODES = ("off", "diffuse", "specular", "shadows", "3d")
#: A control's on/off switches (4D occlusion): "toggle" flips what the server holds.
SWITCHES = ("on", "off", "toggle")

_NAME = Str(256)
_ID = Int(0, 2**63 - 1)
_TIME = Float(-1e12, 1e12)
_MS = Float(0.0, 1e9)
_SHORT = Str(32)


class Nested(Kind):
    """A field that is itself a record (a map with its own fields)."""

    def __init__(self, cls: type[Record]) -> None:
        self.cls = cls

    def encode(self, value: Any) -> Any:
        return value.to_wire()

    def decode(self, value: Any, path: str, ctx: Any) -> Any:
        return self.cls.from_wire(value, path, ctx)


class Record:
    """A dataclass whose fields travel as a msgpack map, described by `FIELDS`."""

    FIELDS: ClassVar[dict[str, Kind]] = {}

    @classmethod
    def _required(cls) -> frozenset[str]:
        cached = cls.__dict__.get("_REQUIRED")
        if cached is None:
            cached = frozenset(
                f.name
                for f in dataclasses.fields(cls)  # type: ignore[arg-type]
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            )
            cls._REQUIRED = cached  # type: ignore[attr-defined]
        return cached

    def to_wire(self) -> dict[str, Any]:
        """The fields as a msgpack-ready map (None fields left out)."""
        self.validate()
        out = {}
        for name, kind in self.FIELDS.items():
            value = getattr(self, name)
            if value is not None:
                out[name] = kind.encode(value)
        return out

    @classmethod
    def from_wire(cls, value: Any, path: str = "", ctx: Any = None) -> Record:
        """Validate a decoded map into this record; unknown keys are counted in ctx and ignored."""
        path = path or getattr(cls, "TYPE", cls.__name__)
        if not isinstance(value, dict):
            raise bad(path, f"expected a map, got {type(value).__name__}")
        kwargs = {}
        for key, item in value.items():
            kind = cls.FIELDS.get(key) if isinstance(key, str) else None
            if kind is None:
                if key != "type" and ctx is not None:
                    ctx.unknown_fields += 1
                continue
            kwargs[key] = kind.decode(item, f"{path}.{key}", ctx)
        for name in cls._required():
            if kwargs.get(name) is None:
                raise DisplayProtocolError(ErrorCode.MISSING_FIELD, f"{path}.{name} is required")
        # A nil sent for an optional field with a non-None default means "the default".
        kwargs = {k: v for k, v in kwargs.items() if v is not None}
        record = cls(**kwargs)
        record.validate(path)
        return record

    def validate(self, path: str = "") -> None:
        """Checks across fields (shapes that must agree); raises DisplayProtocolError."""


# ----------------------------------------------------------------------------- client -> server


@dataclass(eq=False)
class Hello(Record):
    """First message of every client: who it is, what it does, where it draws."""

    TYPE: ClassVar[str] = "hello"
    client: str
    role: str = "display"
    wall: str | None = None
    eye: str = "mono"
    capabilities: list[str] = field(default_factory=list)
    token: str | None = None

    FIELDS: ClassVar[dict[str, Kind]] = {
        "client": _NAME,
        "role": Str(16, ROLES),
        "wall": Optional(_NAME),
        "eye": Str(16, EYES),
        "capabilities": ListOf(Str(64), 64),
        "token": Optional(Str(256)),
    }


@dataclass(eq=False)
class Stats(Record):
    """A display's report: the frame it presented and how long that took."""

    TYPE: ClassVar[str] = "stats"
    frame_id: int
    presented: bool = True
    latency_ms: float | None = None  # sensor_time to presented, when the client shares the clock
    decode_ms: float | None = None
    render_ms: float | None = None
    dropped: int = 0  # frames the client received but never presented
    # the display is lowering its own render quality to hold its period (client.quality, the
    # page's quality.js): this frame's render_ms is no reason for a coarser mesh
    adapting: bool = False
    # the part of render_ms its pixels do not cost (the mesh's upload and vertices, the CPU's
    # work), as the display measured it (client.quality.MeshProbe); None: not measured
    mesh_ms: float | None = None

    FIELDS: ClassVar[dict[str, Kind]] = {
        "frame_id": _ID,
        "presented": Bool(),
        "latency_ms": Optional(_MS),
        "decode_ms": Optional(_MS),
        "render_ms": Optional(_MS),
        "dropped": Int(0, 2**63 - 1),
        "adapting": Bool(),
        "mesh_ms": Optional(_MS),
    }


@dataclass(eq=False)
class Control(Record):
    """A change to the scene (needs the control token); None fields are left as they are."""

    TYPE: ClassVar[str] = "control"
    token: str | None = None
    mode: str | None = None  # projection | slice | toggle (of the mode the server holds)
    object: str | None = None
    rotation6: np.ndarray | None = None  # angles (rad) in the xy, xz, xw, yz, yw, zw planes
    translation: np.ndarray | None = None  # (4,) 4D translation of the object
    scale: float | None = None
    draw_mode: str | None = None
    lighting: str | None = None
    occlusion: str | None = None  # on | off | toggle: the nearer sheet in 4D hides the farther

    FIELDS: ClassVar[dict[str, Kind]] = {
        "token": Optional(Str(256)),
        "mode": Optional(Str(16, CONTROL_MODES)),
        "object": Optional(Str(64)),
        "rotation6": Optional(Matrix(6)),
        "translation": Optional(Matrix(4)),
        "scale": Optional(Float(1e-6, 1e6)),
        "draw_mode": Optional(_SHORT),
        "lighting": Optional(_SHORT),
        "occlusion": Optional(Str(8, SWITCHES)),
    }


#: Farthest a tracked pose may be from the room's origin: beyond it a pose is a client's bug.
MAX_POSE_DISTANCE_M = 1000.0


@dataclass(eq=False)
class DevicePose(Record):
    """One tracked device of a headset (the head, a controller) in the room frame."""

    position_m: np.ndarray  # (3,)
    quaternion_wxyz: np.ndarray  # (4,) rotation device -> room, unit
    buttons: int = 0  # bit i: the device's button i is pressed (WebXR xr-standard order)

    FIELDS: ClassVar[dict[str, Kind]] = {
        "position_m": Matrix(3),
        "quaternion_wxyz": Matrix(4),
        "buttons": Int(0, 0xFFFF),
    }

    def validate(self, path: str = "pose") -> None:
        """A position within the room's reach and a quaternion of about unit length."""
        if float(np.linalg.norm(self.position_m)) > MAX_POSE_DISTANCE_M:
            raise bad(f"{path}.position_m", f"farther than {MAX_POSE_DISTANCE_M:g} m from the "
                      "room's origin")
        norm = float(np.linalg.norm(self.quaternion_wxyz))
        if not 0.5 <= norm <= 2.0:
            raise bad(f"{path}.quaternion_wxyz", f"not a unit quaternion (length {norm:.3g})")


@dataclass(eq=False)
class Pose(Record):
    """A headset's tracking (the headset as the tracker): the head and both controllers."""

    TYPE: ClassVar[str] = "pose"
    time: float  # wall clock (epoch s) of the XR frame the poses are from
    head: DevicePose
    left: DevicePose | None = None  # None: that controller is not tracked now
    right: DevicePose | None = None

    FIELDS: ClassVar[dict[str, Kind]] = {
        "time": _TIME,
        "head": Nested(DevicePose),
        "left": Optional(Nested(DevicePose)),
        "right": Optional(Nested(DevicePose)),
    }


# ----------------------------------------------------------------------------- server -> client


@dataclass(eq=False)
class Welcome(Record):
    """The server's answer to hello: versions, rates and the room the walls live in."""

    TYPE: ClassVar[str] = "welcome"
    server_version: str
    client_id: int
    role: str
    protocol: str = PROTOCOL_VERSION
    tracker_rate_hz: float = 80.0
    frame_rate_hz: float = 80.0
    # the frame rate every display is to hold: the server's level of detail is sized for it
    # (0: not said)
    display_hz: float = 0.0
    sync: bool = False
    control_allowed: bool = False
    scene: str = ""
    mode: str = "projection"
    room: dict[str, Any] = field(default_factory=dict)  # walls, screens, units: plain data

    FIELDS: ClassVar[dict[str, Kind]] = {
        "server_version": Str(64),
        "client_id": _ID,
        "role": Str(16, ROLES),
        "protocol": Str(64),
        "tracker_rate_hz": Float(0.0, 1e6),
        "frame_rate_hz": Float(0.0, 1e6),
        "display_hz": Float(0.0, 1e6),
        "sync": Bool(),
        "control_allowed": Bool(),
        "scene": Str(64),
        "mode": Str(16, MODES),
        "room": Plain(max_depth=8),
    }


def _rows(a: np.ndarray | None) -> int | None:
    return None if a is None else int(a.shape[0])


@dataclass(eq=False)
class Mesh(Record):
    """An object's topology and attributes; sent once per revision, when topology changes."""

    TYPE: ClassVar[str] = "mesh"
    object_id: str
    revision: int
    cells: np.ndarray  # (M, k) vertex indices, k = 1 points, 2 segments, 3 triangles, 4 tetrahedra
    positions: np.ndarray  # (N, 3) object-local positions
    normals: np.ndarray | None = None  # (N, 3)
    colors: np.ndarray | None = None  # (N, 3 | 4) uint8 or float in 0..1
    scalars: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (N,)
    name: str = ""

    FIELDS: ClassVar[dict[str, Kind]] = {
        "object_id": Str(64),
        "revision": _ID,
        "cells": Array(INDICES, (None, (1, 2, 3, 4))),
        "positions": Array(FLOATS, (None, 3)),
        "normals": Optional(Array(FLOATS, (None, 3))),
        "colors": Optional(Array(("uint8", "float16", "float32"), (None, (3, 4)))),
        "scalars": MapOf(Array(FLOATS, (None,)), 32),
        "name": _NAME,
    }

    def validate(self, path: str = "mesh") -> None:
        """Attributes must have one row per vertex and cells must index existing vertices."""
        _check_attributes(self.positions, self.normals, self.colors, self.scalars, path)
        n = int(np.shape(self.positions)[0])
        cells = np.asarray(self.cells)
        if cells.size and (int(cells.min()) < 0 or int(cells.max()) >= n):
            raise bad(f"{path}.cells", f"index outside 0..{n - 1}", ErrorCode.BAD_ARRAY)


def _check_attributes(positions, normals, colors, scalars, path: str) -> None:
    n = _rows(positions)
    for name, a in (("normals", normals), ("colors", colors)):
        if a is not None and (n is None or _rows(a) != n):
            raise bad(f"{path}.{name}", f"{_rows(a)} rows for {n} positions", ErrorCode.BAD_ARRAY)
    for name, a in (scalars or {}).items():
        if n is None or _rows(a) != n:
            raise bad(f"{path}.scalars.{name}", f"{_rows(a)} values for {n} positions",
                      ErrorCode.BAD_ARRAY)


@dataclass(eq=False)
class Head(Record):
    """The tracked head in the room frame."""

    position_m: np.ndarray  # (3,)
    quaternion_wxyz: np.ndarray  # (4,)

    FIELDS: ClassVar[dict[str, Kind]] = {
        "position_m": Matrix(3),
        "quaternion_wxyz": Matrix(4),
    }


@dataclass(eq=False)
class ViewState(Record):
    """The 4D view this frame was computed for (the View4 the mapping produced)."""

    mode: str
    frame4: np.ndarray  # (4, 4) rows e1, e2, e3, n
    eye_4d: np.ndarray  # (4,)
    slice_depth: float = 0.0
    rotation3: np.ndarray = field(default_factory=lambda: np.eye(3))
    scale: float = 1.0

    FIELDS: ClassVar[dict[str, Kind]] = {
        "mode": Str(16, MODES),
        "frame4": Matrix(4, 4),
        "eye_4d": Matrix(4),
        "slice_depth": Float(),
        "rotation3": Matrix(3, 3),
        "scale": Float(0.0, 1e9),
    }


@dataclass(eq=False)
class ObjectUpdate(Record):
    """One object in a frame: new vertex positions (topology of `revision`) or only a transform."""

    object_id: str
    revision: int
    positions: np.ndarray | None = None  # (N, 3), N of the mesh of this revision
    normals: np.ndarray | None = None  # (N, 3)
    colors: np.ndarray | None = None  # (N, 3 | 4)
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    transform: np.ndarray | None = None  # (4, 4) object-local -> room, row-major
    draw_mode: str = "solid"
    coloring: str = "lighting"
    visible: bool = True
    # coloring "scalar": the hue map's range (lo, hi) and map; None: the scalar's own range
    color_range: np.ndarray | None = None
    color_map: str = "hue"
    # a cut the server chooses (4D occlusion: the farther sheet): where this scalar,
    # interpolated across a cell, is below 0, nothing is drawn; None draws everything
    clip_scalar: str | None = None

    FIELDS: ClassVar[dict[str, Kind]] = {
        "object_id": Str(64),
        "revision": _ID,
        "positions": Optional(Array(FLOATS, (None, 3))),
        "normals": Optional(Array(FLOATS, (None, 3))),
        "colors": Optional(Array(("uint8", "float16", "float32"), (None, (3, 4)))),
        "scalars": MapOf(Array(FLOATS, (None,)), 32),
        "transform": Optional(Matrix(4, 4)),
        "draw_mode": _SHORT,
        "coloring": _SHORT,
        "visible": Bool(),
        "color_range": Optional(Matrix(2)),
        "color_map": Str(16, COLOR_MAPS),
        "clip_scalar": Optional(Str(64)),
    }

    def validate(self, path: str = "object") -> None:
        """Per-vertex attributes must match the positions they come with."""
        if self.positions is None:
            if self.normals is not None or self.colors is not None or self.scalars:
                raise bad(path, "per-vertex attributes without positions", ErrorCode.BAD_ARRAY)
            return
        _check_attributes(self.positions, self.normals, self.colors, self.scalars, path)


@dataclass(eq=False)
class Frame(Record):
    """One tracker sample's worth of picture: the view, the head and every object's update."""

    TYPE: ClassVar[str] = "frame"
    frame_id: int  # increasing, one per frame the server computed
    sensor_time: float  # wall clock (epoch s) when the tracker packet arrived at the server
    sent_time: float  # wall clock (epoch s) when the frame was encoded
    head: Head
    view: ViewState
    eyes: dict[str, np.ndarray] = field(default_factory=dict)  # "left"/"right" -> (3,) room
    objects: list[ObjectUpdate] = field(default_factory=list)
    tracking: str = "ok"
    tracker_sequence: int | None = None  # the chassis packet's sequence number (diagnostics)

    FIELDS: ClassVar[dict[str, Kind]] = {
        "frame_id": _ID,
        "sensor_time": _TIME,
        "sent_time": _TIME,
        "head": Nested(Head),
        "view": Nested(ViewState),
        "eyes": MapOf(Matrix(3), 8),
        "objects": ListOf(Nested(ObjectUpdate), 256),
        "tracking": Str(16, TRACKING_STATES),
        "tracker_sequence": Optional(Int(0, 0xFFFF)),
    }


@dataclass(eq=False)
class Swap(Record):
    """Barrier release (--sync): every display presents `frame_id` now."""

    TYPE: ClassVar[str] = "swap"
    frame_id: int
    members: int = 0  # displays in the barrier when it was released

    FIELDS: ClassVar[dict[str, Kind]] = {"frame_id": _ID, "members": Int(0, 1 << 20)}


@dataclass(eq=False)
class Status(Record):
    """The server's live figures, sent to monitor clients about once a second."""

    TYPE: ClassVar[str] = "status"
    time: float  # wall clock, epoch seconds
    frame_id: int = 0
    tracking: str = "ok"
    tracker_rate_hz: float = 0.0
    lost_packets: int = 0
    frames_per_s: float = 0.0
    clients: int = 0
    latency_p50_ms: float | None = None
    latency_p99_ms: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    FIELDS: ClassVar[dict[str, Kind]] = {
        "time": _TIME,
        "frame_id": _ID,
        "tracking": Str(16, TRACKING_STATES),
        "tracker_rate_hz": Float(0.0, 1e9),
        "lost_packets": Int(0, 2**63 - 1),
        "frames_per_s": Float(0.0, 1e9),
        "clients": Int(0, 1 << 20),
        "latency_p50_ms": Optional(_MS),
        "latency_p99_ms": Optional(_MS),
        "extra": Plain(max_depth=4),
    }


@dataclass(eq=False)
class Error(Record):
    """The answer to a message the receiver could not accept; the connection stays open."""

    TYPE: ClassVar[str] = "error"
    code: str
    message: str = ""
    ref_type: str | None = None  # the "type" of the offending message, when it had one

    FIELDS: ClassVar[dict[str, Kind]] = {
        "code": Str(32),
        "message": Str(1024),
        "ref_type": Optional(Str(64)),
    }


MESSAGE_TYPES: dict[str, type[Record]] = {
    cls.TYPE: cls
    for cls in (Hello, Welcome, Mesh, Frame, Stats, Swap, Control, Status, Error, Pose)
}
#: Message types by sender, for a receiver that checks direction.
CLIENT_TYPES = frozenset({"hello", "stats", "control", "pose", "error"})
SERVER_TYPES = frozenset({"welcome", "mesh", "frame", "swap", "status", "error"})

Message = Hello | Welcome | Mesh | Frame | Stats | Swap | Control | Status | Error | Pose
