"""The hands (Murata & Hashimoto Tables 1-3): the line joining them and the distance between them.

Direction: the line from the left to the right hand, as azimuth (yaw, about the room's +y) and
elevation (pitch), gives the 3D rotation of the projected or sliced object,
rotation3 = R_y(yaw) R_z(pitch), which turns the room's +x (hands level, facing the front wall)
onto the hand line. Turning on the spot (yaw through 180 degrees) is smooth. Any map from a
direction to a rotation must be singular somewhere (the hairy ball theorem); this one is singular
only with the hands one above the other, where yaw holds its last value.

Distance: a piecewise-linear curve with a dead zone around a neutral separation, clamped to a
range, read as the 4D eye distance or the 3D scale (projection) or the slice depth (slice).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.config import Number, setting


@dataclass(frozen=True)
class DistanceMap:
    """Hand separation (m) to a value: `neutral` inside the dead zone, linear out to the ends.

    Separations at or below `low_m` give `at_low`, at or above `high_m` give `at_high`; between
    `low_m` and the dead zone, and between the dead zone and `high_m`, the value is linear. The
    curve is continuous and monotonic between its three values.
    """

    at_low: float = setting(Number(), doc="the value with the hands together (low_m or less)")
    neutral: float = setting(Number(), doc="the value with the hands shoulder-wide")
    at_high: float = setting(Number(), doc="the value with the arms wide (high_m or more)")
    low_m: float = setting(Number(0.0), 0.15, "hands this close or closer: at_low", unit="m")
    neutral_m: float = setting(Number(0.0), 0.5, "the shoulder-wide separation", unit="m")
    high_m: float = setting(Number(0.0), 1.2, "hands this far or farther: at_high", unit="m")
    dead_zone_m: float = setting(Number(0.0), 0.05, "half-width of the band around "
                                 "neutral_m that gives neutral", unit="m")

    def __post_init__(self) -> None:
        lo, hi = self.neutral_m - self.dead_zone_m, self.neutral_m + self.dead_zone_m
        if not (0.0 <= self.low_m < lo <= hi < self.high_m) or self.dead_zone_m < 0:
            raise ValueError(
                "hand distance map needs 0 <= low_m < neutral_m - dead_zone_m and "
                f"neutral_m + dead_zone_m < high_m, got low {self.low_m}, neutral "
                f"{self.neutral_m} +- {self.dead_zone_m}, high {self.high_m}")

    def __call__(self, d: float) -> float:
        """The value for a hand separation of d metres."""
        lo = self.neutral_m - self.dead_zone_m
        hi = self.neutral_m + self.dead_zone_m
        if d <= lo:
            if d <= self.low_m:
                return self.at_low
            return self.neutral + (self.at_low - self.neutral) * (lo - d) / (lo - self.low_m)
        if d >= hi:
            if d >= self.high_m:
                return self.at_high
            return self.neutral + (self.at_high - self.neutral) * (d - hi) / (self.high_m - hi)
        return self.neutral


def hand_angles(dx: float, dy: float, dz: float, last_yaw: float,
                vertical_cos: float) -> tuple[float, float]:
    """(yaw, pitch) in radians of the hand line (dx, dy, dz), left to right.

    yaw = atan2(-dz, dx) so that +x is 0 and turning toward -z (the front wall) is positive about
    +y; it keeps `last_yaw` when the horizontal part is under `vertical_cos` of the length.
    """
    h = math.sqrt(dx * dx + dz * dz)
    pitch = math.atan2(dy, h)
    if h <= vertical_cos * math.sqrt(h * h + dy * dy):
        return last_yaw, pitch
    return math.atan2(-dz, dx), pitch


def rotation_from_angles(yaw: float, pitch: float) -> tuple[float, ...]:
    """R_y(yaw) R_z(pitch) as 9 floats row-major: it maps +x to the direction (yaw, pitch)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    return (cy * cp, -cy * sp, sy,
            sp, cp, 0.0,
            -sy * cp, sy * sp, cy)


def rotation3_array(yaw: float, pitch: float) -> np.ndarray:
    """R_y(yaw) R_z(pitch) as a (3, 3) float64 array."""
    return np.array(rotation_from_angles(yaw, pitch)).reshape(3, 3)


def wrap_angle(a: float) -> float:
    """a wrapped to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi
