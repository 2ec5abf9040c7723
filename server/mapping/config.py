"""Configuration of the mapping: sphere, sensors, hands, robustness, filtering."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from protocol.config import Number, Rule, Section, Vector, declared, setting
from protocol.motionstar.frames import TrackerToRoom
from server.fourd.view import Mode
from server.mapping.controls import OBJECTS
from server.mapping.filters import OneEuroConfig
from server.mapping.hands import DistanceMap

# An extended-range transmitter's full scale: 144 inches.
FULL_SCALE_M = 144 * 0.0254
# Where the tracker's default tracker-to-room transform puts the transmitter: the same place,
# so that out-of-range checks agree with the tracking client unless both are reconfigured.
TRANSMITTER_M: tuple[float, float, float] = tuple(
    float(v) for v in TrackerToRoom().translation_m)  # type: ignore[assignment]


# Whose buttons a button switch reads: a role sensor, any sensor (a wand too), or an address.
BUTTON_SENSORS = ("right", "left", "head", "any")
# How the hand distance may be read in projection (Murata Table 3: the 4D eye distance; Fig. 16:
# the 3D scale).
PROJECTION_HANDS = ("eye_distance", "scale")


def button_sensor_ok(value: object) -> bool:
    """Whether `value` names a button sensor: one of BUTTON_SENSORS or an address >= 0."""
    if isinstance(value, str):
        return value in BUTTON_SENSORS
    return type(value) is int and value >= 0


def mask_ok(value: object) -> bool:
    """Whether `value` is a button mask: bits of the chassis' 16-bit button word."""
    return type(value) is int and 0 <= value <= 0xFFFF


def _projection_hands(value: object) -> str:
    """[mapping] projection_hands, in either spelling (`hypercave map --hands` says
    eye-distance)."""
    choice = value.replace("-", "_") if isinstance(value, str) else value
    if choice not in PROJECTION_HANDS:
        raise ValueError
    return choice  # type: ignore[return-value]


def _checked(ok: Callable[[object], bool]) -> Callable[[object], object]:
    """A rule that passes the values `ok` accepts and refuses the others."""
    def rule(value: object) -> object:
        if not ok(value):
            raise ValueError
        return value
    return rule


_ADDRESS = Number(1, integer=True)
_HANDS = Rule('"eye_distance" (hands apart: the 4D eye nearer) or "scale" (hands apart: the '
              '3D object bigger)', _projection_hands)
_SENSOR = Rule('"right", "left", "head", "any" or a sensor\'s FBB address',
               _checked(button_sensor_ok))
_MASK = Rule("an integer 0..0xFFFF (the button bits, e.g. 0x01 for button 1, 0 for none)",
             _checked(mask_ok))
_DISTANCE = Section(declared(DistanceMap), DistanceMap)


def _eye_distance_map() -> DistanceMap:
    # hands apart = object bigger = eye closer, as with the scale; View4's default 4 in between
    return DistanceMap(at_low=8.0, neutral=4.0, at_high=2.5)


def _scale_map() -> DistanceMap:
    return DistanceMap(at_low=0.3, neutral=1.0, at_high=3.0)


def _depth_map() -> DistanceMap:
    # +-2 reaches past the default objects ([-1, 1]^4 has half-diagonal 2)
    return DistanceMap(at_low=-2.0, neutral=0.0, at_high=2.0)


@dataclass(frozen=True)
class MappingConfig:
    """Everything the mapper can be told. Lengths in room metres, times in seconds.

    radius_m: R of the sphere; 3/pi by default, so walking 3 m (across a 3 m CAVE) from home
      reaches the antipode and 6 m comes back.
    home_m: the room point that maps to (0, 0, 0, R); the floor centre at head height.
    head / left / right: FBB addresses of the three sensors.
    projection_hands: what the hand distance sets in projection mode: "eye_distance" (Murata
      Table 3) or "scale" (the 3D scale, Murata Fig. 16).
    mode_button_sensor / freeze_button_sensor: whose buttons the mode and freeze switches read:
      "right" (the right hand, as the guides document), "left", "head", "any" (every sensor's,
      a wand's too), or a sensor's FBB address; the masks say which of its bits.
    transmitter_m, full_scale_m: a pose farther than full scale from the transmitter is rejected
      (the transmitter where the tracking client's default TrackerToRoom puts it; configure
      both together).
    max_speed_mps: a pose implying a faster move from the last accepted one is rejected as a
      glitch, until `jump_accept_after` consecutive such poses agree it is a real relocation.
      None turns the gate off.
    hold_s: a missing sensor's last pose is held this long; then the view eases to neutral over
      ease_s, and eases back over ease_s when the sensor returns.
    max_substep_m: head moves larger than this between samples (a dropout, a relocation) are cut
      into sub-steps along the straight room path, so the transported frame follows that path.
    """

    radius_m: float = setting(Number(above=0), 3.0 / math.pi, "R of the 4D sphere the walk "
                              "maps onto", table="mapping", unit="m", shown="from the walls")
    home_m: tuple[float, float, float] = setting(
        Vector(3), (0.0, 1.6, 0.0), "the room point of the identity view", table="mapping",
        unit="m", shown="from the walls")
    head: int = setting(_ADDRESS, 2, "the head sensor's FBB address", table="mapping")
    left: int = setting(_ADDRESS, 3, "the left hand's", table="mapping")
    right: int = setting(_ADDRESS, 4, "the right hand's", table="mapping")
    mode: Mode = "projection"
    projection_hands: Literal["eye_distance", "scale"] = setting(
        _HANDS, "eye_distance", "what the hand distance sets in projection", table="mapping")
    eye_distance: DistanceMap = setting(_DISTANCE, _eye_distance_map(), "hand distance to the "
                                        "4D eye distance", table="mapping")
    scale: DistanceMap = setting(_DISTANCE, _scale_map(), "hand distance to the 3D scale",
                                 table="mapping")
    slice_depth: DistanceMap = setting(_DISTANCE, _depth_map(), "hand distance to the slice "
                                       "depth", table="mapping")
    vertical_cos: float = 0.1  # hand line within ~84 degrees of vertical: yaw holds
    min_hand_separation_m: float = 0.03  # closer than this the hand line has no direction
    mode_button_mask: int = setting(_MASK, 0x01, "the bits whose press toggles projection / "
                                    "slice", table="mapping")
    freeze_button_mask: int = setting(_MASK, 0x02, "the bits whose press toggles freeze",
                                      table="mapping")
    mode_button_sensor: str | int = setting(_SENSOR, "right", "whose buttons switch the mode",
                                            table="mapping")
    freeze_button_sensor: str | int = setting(_SENSOR, "right", "whose buttons freeze",
                                              table="mapping")
    transmitter_m: tuple[float, float, float] = setting(
        Vector(3), TRANSMITTER_M, "the transmitter's place, for the range check (= [tracker] "
        "translation_m)", table="mapping", unit="m")
    full_scale_m: float = FULL_SCALE_M
    max_speed_mps: float | None = setting(Number(0.0), 20.0, "a pose implying a faster move "
                                          "is a glitch", table="mapping", unit="m/s")
    jump_accept_after: int = 3
    hold_s: float = setting(Number(0.0), 0.5, "a lost sensor's last pose is held this long",
                            table="mapping", unit="s")
    ease_s: float = setting(Number(0.0), 1.0, "then the view eases to neutral over this",
                            table="mapping", unit="s")
    max_substep_m: float = 0.03
    max_substeps: int = 256
    reortho_every: int = 8
    filter: OneEuroConfig = field(default_factory=OneEuroConfig)
    lead_s: float = setting(Number(0.0), 0.0, "every sensor predicted this far ahead "
                            "(constant velocity)", table="mapping", unit="s")
    ipd_m: float = setting(Number(0.0), 0.064, "the eyes' distance apart", table="mapping",
                           unit="m")
    eye_offset_m: tuple[float, float, float] = setting(
        Vector(3), (0.0, 0.0, 0.0), "the eyes' midpoint in the head sensor's frame",
        table="mapping", unit="m")
    object_name: str = "tesseract"
    objects: tuple[str, ...] = OBJECTS  # what the object control's next / previous step through
    draw_mode: Literal["polygon", "wireframe"] = "polygon"
    lighting: str = "diffuse"

    def __post_init__(self) -> None:
        problems = []
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            problems.append(f"radius_m must be > 0, got {self.radius_m}")
        if len(self.home_m) != 3 or not all(math.isfinite(v) for v in self.home_m):
            problems.append(f"home_m must be 3 finite numbers, got {self.home_m}")
        if self.mode not in ("projection", "slice"):
            problems.append(f"mode must be projection or slice, got {self.mode!r}")
        if self.projection_hands not in PROJECTION_HANDS:
            problems.append(f"projection_hands must be eye_distance or scale, "
                            f"got {self.projection_hands!r}")
        for name in ("mode_button_sensor", "freeze_button_sensor"):
            if not button_sensor_ok(getattr(self, name)):
                problems.append(f"{name} must be one of {', '.join(BUTTON_SENSORS)} or a "
                                f"sensor address >= 0, got {getattr(self, name)!r}")
        for name in ("mode_button_mask", "freeze_button_mask"):
            if not mask_ok(getattr(self, name)):
                problems.append(f"{name} must be an integer 0..0xFFFF (button bits), "
                                f"got {getattr(self, name)!r}")
        if len({self.head, self.left, self.right}) != 3:
            problems.append(f"head, left and right need three different addresses, got "
                            f"{self.head}, {self.left}, {self.right}")
        if self.hold_s < 0 or self.ease_s < 0 or self.lead_s < 0:
            problems.append("hold_s, ease_s and lead_s must be >= 0")
        if not self.max_substep_m > 0 or self.max_substeps < 1:
            problems.append("max_substep_m must be > 0 and max_substeps >= 1")
        if not self.full_scale_m > 0:
            problems.append(f"full_scale_m must be > 0, got {self.full_scale_m}")
        if self.draw_mode not in ("polygon", "wireframe"):
            problems.append(f"draw_mode must be polygon or wireframe, got {self.draw_mode!r}")
        if problems:
            raise ValueError("mapping configuration: " + "; ".join(problems))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MappingConfig:
        """A configuration from plain data (a parsed TOML / JSON table); absent keys default.

        Nested tables: eye_distance, scale, slice_depth (DistanceMap fields) and filter
        (OneEuroConfig fields). Unknown keys raise ValueError naming them.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"mapping configuration must be a table, got {type(data).__name__}")
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"mapping configuration: unknown key(s) {', '.join(unknown)}; "
                             f"known: {', '.join(known)}")
        values: dict[str, Any] = {}
        defaults = cls()
        for key, value in data.items():
            if key in ("eye_distance", "scale", "slice_depth", "filter"):
                if not isinstance(value, Mapping):
                    raise ValueError(f"mapping configuration: {key} must be a table")
                base = getattr(defaults, key)
                sub = {f.name for f in dataclasses.fields(base)}
                bad = sorted(set(value) - sub)
                if bad:
                    raise ValueError(f"mapping configuration: {key}: unknown key(s) "
                                     f"{', '.join(bad)}; known: {', '.join(sorted(sub))}")
                try:
                    values[key] = dataclasses.replace(base, **value)
                except TypeError as exc:
                    raise ValueError(f"mapping configuration: {key}: {exc}") from None
            elif key in ("home_m", "transmitter_m", "eye_offset_m", "objects"):
                values[key] = tuple(value)
            else:
                values[key] = value
        try:
            return cls(**values)
        except TypeError as exc:  # a string where a number belongs, and the like
            raise ValueError(f"mapping configuration: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """Plain data that from_dict reads back to an equal configuration."""
        return dataclasses.asdict(self)
