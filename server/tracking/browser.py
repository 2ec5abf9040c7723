"""The headset as the tracker: `pose` messages of an authorised browser as `Sample`s.

`hypercave serve --tracker browser` makes this the server's tracker source. The display server
hands it every `pose` an authorised client sent (`offer_pose`); it keeps the newest (a late
pose is superseded, never queued, as the chassis' packets are) and `samples()` yields it in
the MotionStar chassis' shape: the head at the head's address, the left and right controllers
at the hands' (2, 3, 4 as the chassis numbers them), the controllers' button bits as the
sensors' buttons. The mapping cannot tell it from a chassis.

One client drives at a time: the first to send poses, until it is silent for `idle_s`; poses of
any other are refused (they watch), so two headsets in one room never fight over the view.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator
from typing import Any

import numpy as np

from server.tracking.counters import TrackerCounters
from server.tracking.sample import Sample, SensorPose
from simulators.chassis import FIRST_SENSOR_ADDRESS

#: The chassis' addresses of the head and the left and right hands (the mapping's defaults).
HEAD, LEFT, RIGHT = FIRST_SENSOR_ADDRESS, FIRST_SENSOR_ADDRESS + 1, FIRST_SENSOR_ADDRESS + 2


class BrowserSource:
    """A tracker source fed by `pose` messages; see the module docstring."""

    def __init__(self, *, idle_s: float = 1.0) -> None:
        self.idle_s = float(idle_s)
        self.counters = TrackerCounters()
        self.driver: int | None = None  # the client whose poses drive the view
        self.refused = 0  # poses of a client that does not drive
        self._driver_at = -1e9
        self._latest: Sample | None = None
        self._ready = asyncio.Event()
        self._closing = False
        self._sequence = 0

    def offer_pose(self, client_id: int, pose: Any, now: float | None = None) -> str | None:
        """Take one validated `pose` from an authorised client: None when taken, else why not
        (another client drives). Never blocks."""
        now = time.monotonic() if now is None else now
        if self.driver is not None and self.driver != client_id and \
                now - self._driver_at < self.idle_s:
            self.refused += 1
            return f"client {self.driver} drives the view; this one watches"
        if self.driver != client_id:
            self.counters.connects += 1
        self.driver, self._driver_at = client_id, now
        sensors = [SensorPose(address, np.asarray(device.position_m, np.float64),
                              _unit(device.quaternion_wxyz), int(device.buttons))
                   for address, device in ((HEAD, pose.head), (LEFT, pose.left),
                                           (RIGHT, pose.right)) if device is not None]
        self._latest = Sample(now, float(pose.time), self._sequence, 0, tuple(sensors))
        # counted as they arrive (the rate a status line shows is the headset's)
        self.counters.last_sequence = self._sequence
        self.counters.note_sample(now)
        self._sequence = (self._sequence + 1) & 0xFFFF
        self._ready.set()
        return None

    async def samples(self) -> AsyncIterator[Sample]:
        """The newest pose as a Sample, each time one arrives, until `close()`."""
        self._closing = False
        self.counters.connected = True
        try:
            while not self._closing:
                await self._ready.wait()
                self._ready.clear()
                sample, self._latest = self._latest, None
                if sample is not None:
                    yield sample
        finally:
            self.counters.connected = False

    async def close(self) -> None:
        """End `samples()`."""
        self._closing = True
        self._ready.set()
        await asyncio.sleep(0)


def _unit(q: np.ndarray) -> np.ndarray:
    # the protocol admits lengths near 1 (float32 round-off of a browser): the mapping wants 1
    q = np.asarray(q, np.float64)
    return q / float(np.linalg.norm(q))
