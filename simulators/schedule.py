"""A grid-locked schedule on the monotonic clock: tick k is due at t0 + k / rate, never drifting."""

from __future__ import annotations

import asyncio
import time


class Ticker:
    """Waits for each tick of a fixed-rate grid; late ticks are served at once, not skipped.

    asyncio sleeps with millisecond granularity (epoll), so with `spin_s` > 0 it sleeps until
    `spin_s` before the tick and spins on the clock for the rest: sub-millisecond jitter for a
    few percent of one core at 80 Hz.
    """

    #: Behind by more than this (a stalled process), the grid restarts from now.
    MAX_LAG_S = 1.0

    def __init__(self, rate_hz: float, *, spin_s: float = 0.0015,
                 start: float | None = None) -> None:
        self.period = 1.0 / float(rate_hz)
        self.spin_s = spin_s
        self.t0 = time.monotonic() if start is None else start
        self.k = 0
        self.restarts = 0

    def restart(self, start: float | None = None) -> None:
        """Anchor the grid at `start` (default now), tick 0 due then."""
        self.t0 = time.monotonic() if start is None else start
        self.k = 0
        self.restarts += 1

    @property
    def next_due(self) -> float:
        """Monotonic time at which the next tick is due."""
        return self.t0 + self.k * self.period

    async def wait(self) -> float:
        """Sleep until the next tick is due; return its ideal (grid) time."""
        due = self.next_due
        now = time.monotonic()
        if now - due > self.MAX_LAG_S:
            self.restart(now)
            due = now
        delay = due - now - self.spin_s
        if delay > 0:
            await asyncio.sleep(delay)
        while self.spin_s and time.monotonic() < due:
            pass  # spin: the last fraction of a millisecond asyncio cannot time
        self.k += 1
        return due
