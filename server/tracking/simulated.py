"""An in-process simulated tracker: the simulators' motion scripts as `Sample`s, no TCP."""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator

from server.tracking.counters import TrackerCounters
from server.tracking.sample import Sample, SensorPose
from simulators.chassis import FIRST_SENSOR_ADDRESS
from simulators.motion import Floor, MotionScript, make_script
from simulators.schedule import Ticker


class SimulatedSource:
    """Yields the same room-frame poses the TCP chassis simulator would send, at `rate_hz`.

    Addresses start at 2 like the chassis' (head 2, left hand 3, right hand 4). Positions and
    quaternions are exact (no 16-bit quantisation).
    """

    def __init__(self, script: MotionScript | str = "walk", *, rate_hz: float = 80.0,
                 sensors: int = 3, seed: int = 0, noise_m: float = 0.0,
                 noise_deg: float = 0.0, floor: Floor | None = None,
                 time_scale: float = 1.0) -> None:
        if rate_hz <= 0 or time_scale <= 0:
            raise ValueError("rate_hz and time_scale must be > 0")
        self.script = make_script(script, sensors=sensors, seed=seed, noise_m=noise_m,
                                  noise_deg=noise_deg, floor=floor) \
            if isinstance(script, str) else script
        # script seconds per real second: a test walks a whole period in a fraction of it
        self.time_scale = float(time_scale)
        self.rate_hz = float(rate_hz)
        self.counters = TrackerCounters()
        self._closing = False
        self._sequence = 0

    def sample_at(self, t: float, sequence: int = 0, receive_time: float | None = None) -> Sample:
        """The Sample at script time `t` seconds (deterministic for a given script and seed)."""
        p = self.script.poses(t)
        sensors = tuple(
            SensorPose(FIRST_SENSOR_ADDRESS + k, p.positions_m[k].copy(),
                       p.quaternions_wxyz[k].copy(), int(p.buttons[k]))
            for k in range(self.script.sensors))
        now = time.monotonic() if receive_time is None else receive_time
        return Sample(now, time.time(), sequence & 0xFFFF, 0, sensors)

    async def samples(self) -> AsyncIterator[Sample]:
        """Samples in real time on a monotonic grid at `rate_hz`, until `close()`."""
        self._closing = False
        ticker = Ticker(self.rate_hz, spin_s=0.0)
        start = ticker.t0
        self.counters.connected = True
        self.counters.connects += 1
        try:
            while not self._closing:
                due = await ticker.wait()
                sample = self.sample_at((due - start) * self.time_scale, self._sequence,
                                        time.monotonic())
                self._sequence = (self._sequence + 1) & 0xFFFF
                self.counters.last_sequence = sample.sequence
                self.counters.note_sample(sample.receive_time)
                yield sample
        finally:
            self.counters.connected = False

    async def close(self) -> None:
        """Stop `samples()` after the sample in flight."""
        self._closing = True
        await asyncio.sleep(0)
