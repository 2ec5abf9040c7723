"""The display protocol (server <-> screens), sans-I/O: values in, bytes out; bytes in, values out.

Transport: websocket binary messages, subprotocol ``hypercave.v1``, permessage-deflate off
(geometry is incompressible floats). Each message is one msgpack map with a ``"type"`` key.
A numpy array travels as a map ``{"dtype": NAME, "shape": [..], "data": BIN}``: raw C-order
little-endian bytes; NAME is one of float16/32/64, uint8/16/32, int8/16/32/64. Small fixed vectors
(vec3, vec4, mat4 as 4 rows) travel as lists of numbers. Times are wall-clock epoch seconds.

=========  ==========  ==========================================================================
message    direction   fields (``?`` optional)
=========  ==========  ==========================================================================
hello      C -> S      client, role (display|control|monitor), wall?, eye (mono|left|right|stereo),
                       capabilities [str], token?
welcome    S -> C      server_version, client_id, role, protocol, tracker_rate_hz, frame_rate_hz,
                       display_hz, sync, control_allowed, scene, mode, room {plain data}
mesh       S -> C      object_id, revision, cells (M,k) uint16|uint32|int32|int64 k=1..4,
                       positions (N,3) float, normals? (N,3), colors? (N,3|4), scalars {name: (N,)},
                       name
frame      S -> C      frame_id (increasing), sensor_time, sent_time, tracking (ok|lost),
                       tracker_sequence?,
                       head {position_m vec3, quaternion_wxyz vec4}, eyes {left|right: vec3},
                       view {mode, frame4 (rows e1 e2 e3 n), eye_4d, slice_depth, rotation3, scale},
                       objects [{object_id, revision, positions? (N,3), normals?, colors?,
                       scalars?, transform? mat4, draw_mode, coloring, visible,
                       color_range?, color_map, clip_scalar?}]
stats      C -> S      frame_id (presented), presented, latency_ms?, decode_ms?, render_ms?,
                       dropped, adapting, mesh_ms?
swap       S -> C      frame_id (present it now), members
control    C -> S      token?, mode?, object? (a name, next or previous), rotation6? (increments,
                       rad, in the xy xz xw yz yw zw planes), translation? vec4 increment,
                       scale? (absolute), draw_mode?, lighting?, occlusion? (on|off|toggle)
                       (absent = unchanged)
pose       C -> S      (a headset as the tracker) time, head {position_m vec3, quaternion_wxyz vec4,
                       buttons}, left?, right? (the controllers, the same fields)
status     S -> C      (to monitors, ~1 Hz) time, frame_id, tracking, tracker_rate_hz,
                       lost_packets, frames_per_s, clients, latency_p50_ms?, latency_p99_ms?, extra
error      both        code, message, ref_type?
=========  ==========  ==========================================================================

An object update without positions keeps the last positions of its revision (a 3D-only change:
only ``transform`` moved). Positions always match the vertex count of the mesh of that revision.

Unknown message types and unknown fields are ignored and counted (`DecodeStats`); anything
malformed (bad msgpack, wrong types, non-finite numbers, huge or truncated arrays, dtype/shape
mismatch, deep nesting, more than `MAX_MESSAGE_BYTES`) raises `DisplayProtocolError` with an
`ErrorCode`, and nothing else.

`Session` holds one connection's handshake and checks which side may send what when (hello
first and once, welcome once, scene data after it); the server, the viewer and the test client
each drive one per websocket (`session.py` has the table).
"""

from protocol.display.codec import DecodeStats, decode, encode, error_for, type_of, unpack
from protocol.display.errors import DisplayProtocolError, ErrorCode
from protocol.display.fields import (
    DTYPES,
    MAX_CLIENT_MESSAGE_BYTES,
    MAX_DEPTH,
    MAX_MESSAGE_BYTES,
)
from protocol.display.messages import (
    CLIENT_TYPES,
    COLOR_MAPS,
    COLORINGS,
    CONTROL_DRAW_MODES,
    DRAW_MODES,
    EYES,
    LIGHTING_MODES,
    MESSAGE_TYPES,
    MODES,
    PROTOCOL_VERSION,
    ROLES,
    ROTATION6_PLANES,
    SERVER_TYPES,
    SWITCHES,
    TRACKING_STATES,
    Control,
    DevicePose,
    Error,
    Frame,
    Head,
    Hello,
    Mesh,
    Message,
    ObjectUpdate,
    Pose,
    Stats,
    Status,
    Swap,
    ViewState,
    Welcome,
)
from protocol.display.session import Session

SUBPROTOCOL = PROTOCOL_VERSION

__all__ = [
    "CLIENT_TYPES",
    "COLOR_MAPS",
    "COLORINGS",
    "CONTROL_DRAW_MODES",
    "DRAW_MODES",
    "DTYPES",
    "EYES",
    "LIGHTING_MODES",
    "MAX_CLIENT_MESSAGE_BYTES",
    "MAX_DEPTH",
    "MAX_MESSAGE_BYTES",
    "MESSAGE_TYPES",
    "MODES",
    "PROTOCOL_VERSION",
    "ROLES",
    "ROTATION6_PLANES",
    "SERVER_TYPES",
    "SUBPROTOCOL",
    "SWITCHES",
    "TRACKING_STATES",
    "Control",
    "DecodeStats",
    "DevicePose",
    "DisplayProtocolError",
    "Error",
    "ErrorCode",
    "Frame",
    "Head",
    "Hello",
    "Mesh",
    "Message",
    "ObjectUpdate",
    "Pose",
    "Session",
    "Stats",
    "Status",
    "Swap",
    "ViewState",
    "Welcome",
    "decode",
    "encode",
    "error_for",
    "type_of",
    "unpack",
]
