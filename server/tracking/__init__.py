"""The chassis client: MotionStar over TCP to `Sample`s in the room frame."""

from server.tracking.sample import Sample, SensorPose

__all__ = ["Sample", "SensorPose"]
