"""The chassis client: MotionStar over TCP to `Sample`s in the room frame.

- `TrackerClient(host, port, rate_hz=80, data_format=Format.POS_QUAT, transform=None)`:
  `async for sample in client.samples(): ...` (reconnects by itself), `client.counters`.
- `SimulatedSource(script="walk", rate_hz=80, sensors=3, seed=0, noise_m=0.0)`: the same
  Samples from the motion scripts, in process; `sample_at(t)` for tests.
- `open_source("sim" | "sim:SCRIPT" | "tcp://HOST:PORT")` picks one of them.
"""

from server.tracking.counters import TrackerCounters
from server.tracking.errors import (
    ChassisRefused,
    ChassisTimeout,
    ChassisUnreachable,
    NoSensorsFound,
    StreamBroken,
    TrackerError,
)
from server.tracking.sample import Sample, SensorPose

__all__ = [
    "ChassisRefused", "ChassisTimeout", "ChassisUnreachable", "NoSensorsFound", "Sample",
    "SensorPose", "SimulatedSource", "StreamBroken", "TrackerClient", "TrackerCounters",
    "TrackerError", "open_source",
]


def __getattr__(name: str):
    # Lazy: importing server.tracking for Sample must not pull in asyncio clients and scripts.
    if name == "TrackerClient":
        from server.tracking.client import TrackerClient
        return TrackerClient
    if name == "SimulatedSource":
        from server.tracking.simulated import SimulatedSource
        return SimulatedSource
    if name == "open_source":
        from server.tracking.sources import open_source
        return open_source
    raise AttributeError(f"module 'server.tracking' has no attribute {name!r}")
