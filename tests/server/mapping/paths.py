"""Samples and paths for the mapping tests: room positions in, Samples out."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from server.mapping import Mapper, MappingOutput
from server.tracking.sample import Sample, SensorPose

HOME = (0.0, 1.6, 0.0)
LEFT = (-0.25, 1.2, -0.3)  # hands level, 0.5 m apart along +x: the neutral hand pose
RIGHT = (0.25, 1.2, -0.3)
IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)
DT = 1.0 / 80.0


def pose(address: int, position: Sequence[float], quaternion: Sequence[float] = IDENTITY_Q,
         buttons: int = 0) -> SensorPose:
    """A SensorPose from plain numbers."""
    return SensorPose(address, np.array(position, dtype=np.float64),
                      np.array(quaternion, dtype=np.float64), buttons)


def sample(t: float, head: Sequence[float] | None = HOME, left: Sequence[float] | None = LEFT,
           right: Sequence[float] | None = RIGHT, seq: int = 0, buttons: int = 0,
           head_q: Sequence[float] = IDENTITY_Q, left_buttons: int = 0,
           head_buttons: int = 0) -> Sample:
    """A Sample at time t with the head and hands where given (None: that sensor is absent).

    `buttons` are the right hand's (where the mode and freeze buttons are by default); the
    left hand's and the head's are given apart.
    """
    sensors = []
    if head is not None:
        sensors.append(pose(2, head, head_q, buttons=head_buttons))
    if left is not None:
        sensors.append(pose(3, left, buttons=left_buttons))
    if right is not None:
        sensors.append(pose(4, right, buttons=buttons))
    return Sample(receive_time=t, chassis_time=t, sequence=seq, lost=0, sensors=tuple(sensors))


def at_home(p: Sequence[float]) -> tuple[float, float, float]:
    """The room position of a displacement p from HOME."""
    return (HOME[0] + p[0], HOME[1] + p[1], HOME[2] + p[2])


class Walker:
    """Feeds a mapper one sample per tracker period, keeping time and sequence numbers."""

    def __init__(self, mapper: Mapper, t0: float = 100.0) -> None:
        self.mapper = mapper
        self.t = t0
        self.seq = 0
        self.out: MappingOutput | None = None

    def step(self, displacement: Sequence[float] | None = (0.0, 0.0, 0.0), **kw) -> MappingOutput:
        """One sample with the head at HOME + displacement (None: head absent)."""
        head = None if displacement is None else at_home(displacement)
        self.out = self.mapper.update(sample(self.t, head=head, seq=self.seq % 65536, **kw))
        self.t += DT
        self.seq += 1
        return self.out

    def path(self, displacements: Iterable[Sequence[float]], **kw) -> list[np.ndarray]:
        """Walk through the displacements; return the frame after each sample."""
        return [self.step(p, **kw).view.frame.copy() for p in displacements]

    def hold(self, seconds: float, displacement: Sequence[float] | None = (0.0, 0.0, 0.0),
             **kw) -> list[MappingOutput]:
        """Stay (or stay absent) for `seconds`; return every output."""
        return [self.step(displacement, **kw) for _ in range(int(round(seconds / DT)))]


def line(a: Sequence[float], b: Sequence[float], n: int) -> list[tuple[float, float, float]]:
    """n points from a (excluded) to b (included) on the straight segment."""
    return [tuple(a[i] + (b[i] - a[i]) * k / n for i in range(3)) for k in range(1, n + 1)]


def arc(radius: float, start: float, stop: float, n: int, plane: str = "xz"
        ) -> list[tuple[float, float, float]]:
    """n points on a circle of `radius` about home in a coordinate plane, angles start..stop."""
    a, b = "xyz".index(plane[0]), "xyz".index(plane[1])
    out = []
    for k in range(1, n + 1):
        th = start + (stop - start) * k / n
        p = [0.0, 0.0, 0.0]
        p[a], p[b] = radius * math.cos(th), radius * math.sin(th)
        out.append(tuple(p))
    return out


def plane_rotation_rows(angle: float, a: int, b: int) -> np.ndarray:
    """The frame with e_a -> cos e_a + sin e_b, e_b -> -sin e_a + cos e_b (rows), others fixed."""
    f = np.eye(4)
    c, s = math.cos(angle), math.sin(angle)
    f[a, a], f[a, b], f[b, a], f[b, b] = c, s, -s, c
    return f
