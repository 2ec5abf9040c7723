"""Display-protocol messages applied to the client's scene (the only place that reads them).

`mesh` gives an object's topology and attributes once per revision; `frame` moves the head and
eyes, and per object either new positions (and attributes) or only a transform. Updates for a
revision the client has no mesh for are counted and skipped: the server always sends the mesh
first, so they only occur around a reconnect.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np

from client.colormap import COLOR_MAPS, DEFAULT_MAP
from client.errors import ClientError
from client.offaxis import Wall
from client.scene import ClientScene, Colouring, DrawObject, tetrahedra_boundary

log = logging.getLogger(__name__)

#: Scalar names carrying the server's lit intensity per vertex (multiplies the colour).
INTENSITY_NAMES = ("intensity", "light")
#: Scalars a colouring looks for, in order of preference.
SCALAR_PREFERENCE = {
    "scalar": ("field", "value", "scalar"),
    "w_depth": ("w", "depth", "slice_depth"),
}


def mesh_object(msg: Any) -> DrawObject:
    """A DrawObject from a `mesh` message: cells split by kind, tetrahedra to their boundary."""
    cells = np.asarray(msg.cells)
    k = cells.shape[1] if cells.ndim == 2 else 1
    empty3, empty2, empty1 = np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)
    tris = cells if k == 3 else (tetrahedra_boundary(cells) if k == 4 else empty3)
    segs = cells if k == 2 else empty2
    pts = cells.reshape(-1) if k == 1 else empty1
    scalars = {name: np.asarray(v) for name, v in (msg.scalars or {}).items()}
    intensity = None
    for name in INTENSITY_NAMES:
        if name in scalars:
            intensity = scalars.pop(name)
            break
    return DrawObject(str(msg.object_id), int(msg.revision), np.asarray(msg.positions),
                      tris, segs, pts, colors=msg.colors, intensity=intensity, scalars=scalars)


def choose_colouring(coloring: str, obj: DrawObject, legend: bool,
                     color_range: np.ndarray | None = None,
                     color_map: str = DEFAULT_MAP) -> Colouring:
    """The colouring for a protocol `coloring` name on this object.

    A hue colouring spans `color_range` (lo, hi) when the server sends one, else the scalar's
    own min and max, and uses the named `color_map` (an unknown name gets the default map).
    """
    if coloring in ("flat", "lit3d"):
        return Colouring(coloring)
    names = SCALAR_PREFERENCE.get(coloring)
    if names is None:
        return Colouring("vertex")
    name = next((n for n in names if n in obj.scalars), None)
    if name is None and coloring == "scalar":
        # the one scalar that is not the cut (the clip scalar shapes, it does not colour)
        name = next((n for n in obj.scalars if n != obj.clip), None)
    if name is None:
        return Colouring("vertex")
    cmap = color_map if color_map in COLOR_MAPS else DEFAULT_MAP
    if color_range is not None:
        lo, hi = _color_range(color_range, obj.object_id)
    else:
        values = obj.scalars[name]
        # An empty section (a slice that misses the object) has no range of its own.
        lo, hi = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
    return Colouring("scalar", name, lo, hi, legend, cmap)


def _color_range(color_range: np.ndarray, oid: str) -> tuple[float, float]:
    r = np.asarray(color_range, np.float64).reshape(-1)
    if r.shape != (2,) or not np.all(np.isfinite(r)):
        raise ClientError(f"object {oid!r}: color_range must be two finite numbers [lo, hi], "
                          f"got {r.tolist()}")
    return float(r[0]), float(r[1])


def walls_from_room(room: dict) -> dict[str, Wall]:
    """Walls the server's `welcome.room` describes, when it uses the client's corner keys.

    Accepts {"walls": {NAME: {lower_left, lower_right, upper_left}}} or a list of such maps
    with a "name"; anything else yields no walls (the client's own configuration decides).
    """
    walls = room.get("walls") if isinstance(room, dict) else None
    items: list[tuple[str, Any]] = []
    if isinstance(walls, dict):
        items = list(walls.items())
    elif isinstance(walls, list):
        items = [(w.get("name", ""), w) for w in walls if isinstance(w, dict)]
    out = {}
    for name, spec in items:
        try:
            out[str(name)] = Wall(str(name), tuple(spec["lower_left"]),
                                  tuple(spec["lower_right"]), tuple(spec["upper_left"]))
        except (KeyError, TypeError, ValueError, ClientError) as exc:
            log.warning("welcome.room wall %r ignored: %s", name, exc)
    return out


def merge_frames(older: Any, newer: Any) -> Any:
    """`newer`, carrying per-vertex data from an `older` frame that will never be applied.

    The client draws only the newest frame; an object whose newest update is transform-only
    must still receive the positions that the skipped frame brought.
    """
    old = {(u.object_id, u.revision): u for u in older.objects}
    merged = []
    seen = set()
    for u in newer.objects:
        key = (u.object_id, u.revision)
        seen.add(key)
        prev = old.get(key)
        if u.positions is None and prev is not None and prev.positions is not None:
            u = dataclasses.replace(u, positions=prev.positions, normals=prev.normals,
                                    colors=prev.colors, scalars=prev.scalars)
        merged.append(u)
    merged.extend(u for key, u in old.items() if key not in seen and u.positions is not None)
    return dataclasses.replace(newer, objects=merged)


@dataclasses.dataclass
class SceneUpdater:
    """Applies decoded messages to a ClientScene, counting what it had to skip."""

    scene: ClientScene
    legend: bool = True
    stale_updates: int = 0
    bad_updates: int = 0
    meshes: int = 0
    frames: int = 0

    def welcome(self, msg: Any) -> None:
        """A new session: forget the old objects (the server resends every mesh)."""
        self.scene.objects.clear()
        self.scene.server_info = {
            "server_version": msg.server_version, "client_id": msg.client_id,
            "sync": bool(msg.sync), "control_allowed": bool(msg.control_allowed),
            "scene": msg.scene, "mode": msg.mode, "room": msg.room,
            "tracker_rate_hz": msg.tracker_rate_hz,
        }

    def mesh(self, msg: Any) -> None:
        """Add or replace one object's topology and attributes."""
        try:
            obj = mesh_object(msg)
        except ClientError as exc:
            self.bad_updates += 1
            log.warning("mesh %r rejected: %s", getattr(msg, "object_id", "?"), exc)
            return
        prev = self.scene.objects.get(obj.object_id)
        if prev is not None:  # a new revision keeps the object's placement and look
            obj.transform, obj.draw_mode, obj.visible = prev.transform, prev.draw_mode, prev.visible
            obj.clip = prev.clip
        self.scene.add(obj)
        self.meshes += 1

    def frame(self, msg: Any) -> None:
        """Move head and eyes; update each named object's positions, attributes or transform."""
        s = self.scene
        s.frame_id = int(msg.frame_id)
        s.sensor_time, s.sent_time = float(msg.sensor_time), float(msg.sent_time)
        s.tracking = msg.tracking
        s.head_position = np.asarray(msg.head.position_m, np.float64)
        s.head_quaternion = np.asarray(msg.head.quaternion_wxyz, np.float64)
        eyes = msg.eyes or {}
        s.eyes = ((np.asarray(eyes["left"], np.float64), np.asarray(eyes["right"], np.float64))
                  if "left" in eyes and "right" in eyes else None)
        self.frames += 1
        for u in msg.objects:
            obj = s.objects.get(u.object_id)
            if obj is None or obj.revision != u.revision:
                self.stale_updates += 1
                continue
            try:
                self._update(obj, u)
            except ClientError as exc:
                self.bad_updates += 1
                log.warning("frame %d: update of %r rejected: %s", s.frame_id, u.object_id, exc)

    def _update(self, obj: DrawObject, u: Any) -> None:
        if u.positions is not None:
            obj.set_positions(np.asarray(u.positions))
        if u.colors is not None:
            obj.set_attribute("colors", np.asarray(u.colors))
        for name, values in (u.scalars or {}).items():
            obj.set_attribute("intensity" if name in INTENSITY_NAMES else name, values)
        if u.transform is not None:
            obj.set_transform(np.asarray(u.transform, np.float64))
        obj.draw_mode = u.draw_mode
        obj.visible = bool(u.visible)
        obj.clip = u.clip_scalar or ""
        want = choose_colouring(u.coloring, obj, self.legend, u.color_range, u.color_map)
        # Equality covers the range and the map as well as the mode and scalar: a fixed range
        # that moves (a sweep's bounds changing) with the same scalar must recolour too.
        if want != obj.colouring:
            obj.colouring = want
