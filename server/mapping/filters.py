"""Jitter and latency: a One-Euro filter on 3D positions and constant-velocity prediction.

One-Euro (Casiez, Roussel & Vogel 2012): a first-order low-pass whose cutoff rises with speed,
fc = min_cutoff + beta * |v|, with v itself low-passed at d_cutoff. Slow motion is smoothed hard
(low jitter), fast motion follows closely (low lag). Here the speed is the norm of the 3D velocity,
so the filter is the same in every direction of the room. Time comes from the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

# Gaps longer than this restart the filter: smoothing across a dropout would drag a stale pose.
RESTART_GAP_S = 0.25


_TWO_PI = 2.0 * math.pi
# The smoothing factor of a first-order low-pass with time constant tau = 1 / (2 pi fc) over a
# step dt is alpha = dt / (dt + tau) (the One-Euro paper's form).


@dataclass(frozen=True)
class OneEuroConfig:
    """Parameters of the One-Euro filter; `enabled` False passes positions through unchanged."""

    # Defaults from bench_mapping's sweep at 80 Hz with 1 mm noise: 0.19 mm residual jitter
    # still, 10 ms lag on a 0.94 m/s sway (beta in 1/m: positions are metres, not pixels).
    enabled: bool = False
    min_cutoff_hz: float = 0.5
    beta: float = 32.0  # 1/m: Hz of cutoff added per m/s of speed
    d_cutoff_hz: float = 1.0

    def __post_init__(self) -> None:
        if self.min_cutoff_hz <= 0 or self.d_cutoff_hz <= 0 or self.beta < 0:
            raise ValueError("One-Euro needs min_cutoff_hz > 0, d_cutoff_hz > 0 and beta >= 0, "
                             f"got {self.min_cutoff_hz}, {self.d_cutoff_hz}, {self.beta}")


class PositionFilter:
    """One-Euro filtering and prediction of one sensor's position, in plain floats.

    `update(t, p)` returns the filtered position advanced by `lead_s` at the filtered velocity.
    The velocity estimate (low-passed at d_cutoff) runs whenever filtering or prediction is on.
    """

    __slots__ = ("config", "lead_s", "_t", "_x", "_v", "_raw", "_tau_d")

    def __init__(self, config: OneEuroConfig, lead_s: float = 0.0) -> None:
        self.config = config
        self.lead_s = float(lead_s)
        self._tau_d = 1.0 / (_TWO_PI * config.d_cutoff_hz)
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next position passes through unchanged."""
        self._t: float | None = None
        self._x: Vec3 = (0.0, 0.0, 0.0)
        self._raw: Vec3 = (0.0, 0.0, 0.0)
        self._v: Vec3 = (0.0, 0.0, 0.0)

    @property
    def velocity(self) -> Vec3:
        """The low-passed velocity in m/s (zero until two samples have been seen)."""
        return self._v

    def update(self, t: float, x: float, y: float, z: float) -> Vec3:
        """Filter the position (x, y, z) measured at time t; return it, predicted by lead_s."""
        cfg = self.config
        if self._t is not None and t == self._t and (x, y, z) == self._raw:
            # the same sample again (a caller refreshing after a control): same answer
            return self._predicted()
        if self._t is None or not (0.0 < t - self._t <= RESTART_GAP_S):
            # First sample, time going backwards or a long gap: start from the measurement.
            self._t, self._x, self._raw, self._v = t, (x, y, z), (x, y, z), (0.0, 0.0, 0.0)
            return (x, y, z)
        dt = t - self._t
        self._t = t
        rx, ry, rz = self._raw
        self._raw = (x, y, z)
        # velocity from the raw positions, low-passed at d_cutoff (alpha = 1 / (1 + tau / dt))
        ad = dt / (dt + self._tau_d)
        vx, vy, vz = self._v
        inv = 1.0 / dt
        vx += ad * ((x - rx) * inv - vx)
        vy += ad * ((y - ry) * inv - vy)
        vz += ad * ((z - rz) * inv - vz)
        self._v = (vx, vy, vz)
        if cfg.enabled:
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            tau = 1.0 / (_TWO_PI * (cfg.min_cutoff_hz + cfg.beta * speed))
            a = dt / (dt + tau)
            fx, fy, fz = self._x
            fx += a * (x - fx)
            fy += a * (y - fy)
            fz += a * (z - fz)
        else:
            fx, fy, fz = x, y, z
        self._x = (fx, fy, fz)
        lead = self.lead_s
        if lead:
            return (fx + vx * lead, fy + vy * lead, fz + vz * lead)
        return (fx, fy, fz)

    def _predicted(self) -> Vec3:
        fx, fy, fz = self._x
        vx, vy, vz = self._v
        lead = self.lead_s
        return (fx + vx * lead, fy + vy * lead, fz + vz * lead)
