"""Counters of a tracker source, for logs, tests and a one-line status."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field


@dataclass
class TrackerCounters:
    """What a tracker source has seen so far (cumulative over reconnects)."""

    connects: int = 0
    reconnects: int = 0
    samples: int = 0
    lost: int = 0  # data packets missing from the sequence
    repeated: int = 0  # data packets whose sequence number went backwards or repeated
    bad_records: int = 0  # format-15 records skipped
    missing_records: int = 0  # a configured sensor absent from a packet
    format_mismatch: int = 0  # a record in another format than configured
    unknown_addresses: int = 0  # a record from an address not configured (reconfigures)
    protocol_errors: int = 0  # impossible headers or bodies (resynced)
    skipped_bytes: int = 0  # bytes thrown away while resynchronising
    other_packets: int = 0  # packets of other types dropped while waiting
    timeouts: int = 0
    connected: bool = False
    last_sequence: int | None = None
    last_error: str = ""
    _times: deque = field(default_factory=lambda: deque(maxlen=200), repr=False)

    def note_sample(self, when: float) -> None:
        """Count one yielded sample received at monotonic time `when`."""
        self.samples += 1
        self._times.append(when)

    @property
    def rate_hz(self) -> float:
        """Sample rate over the last ~200 samples (0 when too few or stale)."""
        if len(self._times) < 2 or time.monotonic() - self._times[-1] > 1.0:
            return 0.0
        span = self._times[-1] - self._times[0]
        return (len(self._times) - 1) / span if span > 0 else 0.0

    def status_line(self) -> str:
        """One line: connection, rate, samples, losses and errors."""
        state = "up" if self.connected else "down"
        seq = "-" if self.last_sequence is None else str(self.last_sequence)
        line = (f"tracker {state} {self.rate_hz:6.1f} Hz seq {seq:>5} samples {self.samples}"
                f" lost {self.lost} bad {self.bad_records} missing {self.missing_records}"
                f" resync {self.protocol_errors} reconnects {self.reconnects}")
        if self.last_error and not self.connected:
            line += f" ({self.last_error})"
        return line
