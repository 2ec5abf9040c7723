"""`Sample`: one measurement of every sensor in the room frame (tracking -> mapping)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SensorPose:
    """One sensor's pose: room-frame position in metres, unit quaternion (w, x, y, z), buttons."""

    address: int
    position_m: np.ndarray  # (3,) float64, room frame
    quaternion_wxyz: np.ndarray  # (4,) float64, unit, rotation sensor -> room
    buttons: int = 0


@dataclass(frozen=True)
class Sample:
    """One measurement cycle of the chassis, as the tracker client yields it."""

    receive_time: float  # time.monotonic() when the packet was complete, seconds
    chassis_time: float  # the chassis' header timestamp, seconds since 1970 (ms resolution)
    sequence: int  # packet sequence number, 0..65535
    lost: int  # packets lost (sequence gaps) since the client started
    sensors: tuple[SensorPose, ...] = field(default_factory=tuple)

    def sensor(self, address: int) -> SensorPose | None:
        """The pose of the sensor at FBB `address`, or None when it is absent from this sample."""
        for pose in self.sensors:
            if pose.address == address:
                return pose
        return None
