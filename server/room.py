"""The room stages the scene: from the walls, where the visitor stands, how far they walk, where
the object floats and how big it is.

A room is its walls (rectangles seen from inside) and the floor they stand on. From them:

- **kind**: `desk` when every upright screen is under a metre wide (a seated visitor), `cave`
  when the walls surround a floor (a floor screen, or three upright walls or more), else
  `screen` (one or two big screens that a visitor walks in front of, as Murata's).
- **floor**: the rectangle (x, z) where the eyes may go: the walls' footprint less a margin
  for the body (a CAVE), the strip in front of a screen from `SCREEN_NEAR_M` out to its width
  (at least `SCREEN_DEPTH_M`), or a seated head's reach around the desk's home.
- **home**: the floor's centre at standing eye height (a desk: `DESK_EYE_M` in front of the
  screen's centre, at its height).
- **radius R** of the walk on S^3: the farthest walk from home that stays on the floor reaches
  the antipode (pi R = that distance); at a desk the reach is too small for that, and R is
  `DESK_RADIUS_M`, a comfortable turn for a lean, the hands and keys turning the rest.
- **the object**: in front of the visitor at home, toward the front wall (the one they face),
  `OBJECT_DISTANCE` of the way to it, its radius filling `OBJECT_HALF_ANGLE` of their view;
  at a desk, at the screen's centre, filling `DESK_OBJECT_SHARE` of the screen's height.
- **keep-out**: the object's footprint with room for the hands to enlarge it and for the body,
  which a simulated walk stays out of (a real visitor may step in: the walls then show what a
  CAVE shows, clipped at the near plane).

`Staging.why` says what was chosen and why, in one line, for the status line and `welcome`.
Anything a file sets explicitly ([mapping] home_m / radius_m, [scene] center_m / size_m) wins.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Standing eye height (m).
EYE_HEIGHT_M = 1.60
#: The body's margin: eyes at least this far inside every wall.
BODY_MARGIN_M = 0.25
#: An upright screen narrower than this is a desk monitor.
DESK_WIDTH_M = 1.0
#: A seated visitor's eyes in front of a desk screen, and how far the head can lean.
DESK_EYE_M = 0.6
DESK_REACH_M = 0.3
#: A desk's R: a lean of DESK_REACH_M turns the view by about one radian.
DESK_RADIUS_M = 0.3
#: In front of a big screen: the nearest a visitor stands, and how deep the floor goes.
SCREEN_NEAR_M = 0.8
SCREEN_DEPTH_M = 2.5
#: The object: this share of the way from home to the front wall, and its radius seen under
#: this half-angle from home (44 degrees across: a good share of a CAVE wall's 90 degrees, with
#: room for the hands to enlarge it).
OBJECT_DISTANCE = 0.6
OBJECT_HALF_ANGLE = math.radians(22.0)
#: At a desk the object sits at the screen and fills this share of its height.
DESK_OBJECT_SHARE = 0.8
#: How much the hands can enlarge the object (arms wide against shoulder-wide, projection):
#: the keep-out box is this much larger than the object.
HANDS_GROWTH = 1.5


def _corners(wall: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return tuple(np.asarray(wall[k], dtype=np.float64)  # type: ignore[return-value]
                 for k in ("lower_left", "lower_right", "upper_left"))


def wall_normal(wall: Mapping[str, Any]) -> np.ndarray:
    """The unit normal of a wall pointing into the room (toward its viewer)."""
    ll, lr, ul = _corners(wall)
    n = np.cross(lr - ll, ul - ll)
    return n / np.linalg.norm(n)


def wall_distance(wall: Mapping[str, Any], point: Any) -> float:
    """Signed distance of a room point in front of a wall's plane (negative: behind it)."""
    ll, _, _ = _corners(wall)
    return float((np.asarray(point, dtype=np.float64) - ll) @ wall_normal(wall))


@dataclass(frozen=True)
class Staging:
    """What the room decided: see the module docstring."""

    kind: str
    home_m: tuple[float, float, float]
    radius_m: float
    object_center_m: tuple[float, float, float]
    object_radius_m: float
    floor_x: tuple[float, float]
    floor_z: tuple[float, float]
    keep_out_x: tuple[float, float]
    keep_out_z: tuple[float, float]
    front: str  # the wall the visitor faces at home
    why: str

    def floor(self) -> Any:
        """The simulated visitor's floor (`simulators.motion.Floor`) in this room."""
        from simulators.motion import Floor

        return Floor(x=self.floor_x, z=self.floor_z, home=self.home_m,
                     keep_out_x=self.keep_out_x, keep_out_z=self.keep_out_z,
                     seated=self.kind == "desk")

    def as_dict(self) -> dict[str, Any]:
        """Plain data for `welcome.room["staging"]`."""
        return {"kind": self.kind, "home_m": list(self.home_m), "radius_m": self.radius_m,
                "object_center_m": list(self.object_center_m),
                "object_radius_m": self.object_radius_m, "floor_x": list(self.floor_x),
                "floor_z": list(self.floor_z), "front": self.front, "why": self.why}


def _kind(walls: Mapping[str, Mapping[str, Any]]) -> str:
    upright = [w for w in walls.values() if abs(wall_normal(w)[1]) < 0.5]
    floors = [w for w in walls.values() if wall_normal(w)[1] >= 0.5]
    widths = [float(np.linalg.norm(_corners(w)[1] - _corners(w)[0])) for w in upright]
    if upright and max(widths) < DESK_WIDTH_M and not floors:
        return "desk"
    if floors or len(upright) >= 3:
        return "cave"
    return "screen"


def _front(walls: Mapping[str, Mapping[str, Any]]) -> str:
    """The upright wall the visitor faces looking along -z (its normal nearest +z)."""
    upright = {n: w for n, w in walls.items() if abs(wall_normal(w)[1]) < 0.5} or dict(walls)
    return max(upright, key=lambda n: float(wall_normal(upright[n])[2]))


def _footprint(walls: Mapping[str, Mapping[str, Any]]) -> np.ndarray:
    """(x, z) of every wall corner, (4 per wall, 2)."""
    points = []
    for w in walls.values():
        ll, lr, ul = _corners(w)
        points += [ll, lr, ul, lr + ul - ll]
    return np.asarray(points)[:, [0, 2]]


def stage_room(walls: Mapping[str, Mapping[str, Any]], *,
               home_m: Any = None, radius_m: float | None = None,
               center_m: Any = None) -> Staging:
    """The staging of the room these walls make (explicit values win where given)."""
    kind = _kind(walls)
    front_name = _front(walls)
    front = walls[front_name]
    ll, lr, ul = _corners(front)
    centre = (lr + ul) / 2.0
    normal = wall_normal(front)
    reasons: dict[str, str] = {}
    if kind == "desk":
        home = centre + DESK_EYE_M * normal
        floor_x = (float(home[0]) - DESK_REACH_M, float(home[0]) + DESK_REACH_M)
        floor_z = (float(home[2]) - DESK_REACH_M, float(home[2]) + DESK_REACH_M)
        reasons["radius"] = (f"R {DESK_RADIUS_M:.2f} m: a seated lean of {DESK_REACH_M:.1f} m "
                             "turns about a radian, hands and keys the rest")
    else:
        if kind == "cave":
            lo, hi = _footprint(walls).min(axis=0), _footprint(walls).max(axis=0)
        else:  # the strip in front of the screen, as deep as the screen is wide
            along = normal[[0, 2]] / np.linalg.norm(normal[[0, 2]])
            across = np.array([-along[1], along[0]])
            span = sorted((float(ll[[0, 2]] @ across), float(lr[[0, 2]] @ across)))
            base = float(ll[[0, 2]] @ along)
            depth = max(SCREEN_DEPTH_M, float(np.linalg.norm(lr - ll)))
            # the margin is taken off every side below: the near side ends SCREEN_NEAR_M out
            strip = [a * across + b * along for a in span
                     for b in (base + SCREEN_NEAR_M - BODY_MARGIN_M, base + depth)]
            lo, hi = np.min(strip, axis=0), np.max(strip, axis=0)
        floor_x = (float(lo[0]) + BODY_MARGIN_M, float(hi[0]) - BODY_MARGIN_M)
        floor_z = (float(lo[1]) + BODY_MARGIN_M, float(hi[1]) - BODY_MARGIN_M)
        home = np.array([sum(floor_x) / 2, EYE_HEIGHT_M, sum(floor_z) / 2])
    if home_m is not None:
        home = np.asarray(home_m, dtype=np.float64)
        reasons["home"] = "home from the file"
    corners = np.array([(x, z) for x in floor_x for z in floor_z])
    farthest = float(np.max(np.linalg.norm(corners - home[[0, 2]], axis=1)))
    if radius_m is not None:
        radius = float(radius_m)
        reasons["radius"] = f"R {radius:.2f} m from the file"
    elif kind == "desk":
        radius = DESK_RADIUS_M
    else:
        radius = farthest / math.pi
        reasons["radius"] = (f"R {radius:.2f} m: the farthest walk on the floor, "
                             f"{farthest:.2f} m to a corner, reaches the antipode")
    to_front = max(wall_distance(front, home), 0.1)
    if kind == "desk":
        obj_centre = centre.copy()
        _, height = float(np.linalg.norm(lr - ll)), float(np.linalg.norm(ul - ll))
        obj_radius = DESK_OBJECT_SHARE * height / 2.0
    else:
        d = OBJECT_DISTANCE * to_front
        obj_centre = home - d * normal
        obj_centre[1] = min(max(home[1] - 0.1, ll[1] + 0.5), ul[1] - 0.5) \
            if abs(normal[1]) < 0.5 else home[1] - 0.1
        obj_radius = d * math.tan(OBJECT_HALF_ANGLE)
    if center_m is not None:
        obj_centre = np.asarray(center_m, dtype=np.float64)
        reasons["object"] = "object placed by the file"
    reach = HANDS_GROWTH * obj_radius + BODY_MARGIN_M
    keep_x = (float(obj_centre[0]) - reach, float(obj_centre[0]) + reach)
    keep_z = (float(obj_centre[2]) - reach, float(obj_centre[2]) + reach)
    reasons.setdefault("object", f"object {2 * obj_radius:.2f} m across, "
                                 f"{np.linalg.norm(obj_centre - home):.2f} m in front of home "
                                 f"toward {front_name!r}")
    why = (f"{kind} ({len(walls)} wall{'s' if len(walls) != 1 else ''}): home "
           f"({home[0]:.2f}, {home[1]:.2f}, {home[2]:.2f}), {reasons['radius']}; "
           f"{reasons['object']}" + ("; " + reasons["home"] if "home" in reasons else ""))
    return Staging(kind, tuple(float(v) for v in home), radius,  # type: ignore[arg-type]
                   tuple(float(v) for v in obj_centre), float(obj_radius),  # type: ignore[arg-type]
                   floor_x, floor_z, keep_x, keep_z, front_name, why)
