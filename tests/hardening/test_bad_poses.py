"""Bad poses end to end: NaN, inf, beyond full scale, zero-length quaternions, one-sample jumps,
in process (source -> mapping -> server -> screen) and over the wire (chassis -> tracker ->
mapping -> server -> screen). Screens keep getting finite frames and the view does not jump."""

from __future__ import annotations

import asyncio
import contextlib

import numpy as np

from protocol.motionstar import Format, decode_records, encode_records
from server.app import ServerApp
from server.config import ServerConfig
from server.tracking.sample import Sample, SensorPose
from server.tracking.simulated import SimulatedSource
from simulators.chassis import SimulatedChassis
from tests.display_probe import DisplayProbe
from tests.tracked_server import tracked_server

BAD_POSES = {
    "NaN position": (np.array([np.nan, 1.6, 0.0]), None),
    "inf position": (np.array([0.0, np.inf, 0.0]), None),
    "-inf quaternion": (None, np.array([-np.inf, 0.0, 0.0, 0.0])),
    "NaN quaternion": (None, np.array([np.nan] * 4)),
    "beyond full scale (40 m)": (np.array([40.0, 1.6, 0.0]), None),
    "zero-length quaternion": (None, np.zeros(4)),
    "one-sample jump of 2 m": ("jump", None),
}


class PoisonedSource(SimulatedSource):
    """The simulated tracker, every 4th sample carrying one bad pose on every sensor."""

    def __init__(self) -> None:
        super().__init__("walk")
        self.injected: dict[str, int] = {k: 0 for k in BAD_POSES}
        self._k = 0

    def sample_at(self, t, sequence=0, receive_time=None) -> Sample:
        sample = super().sample_at(t, sequence, receive_time)
        self._k += 1
        if self._k % 4:
            return sample
        name = list(BAD_POSES)[(self._k // 4) % len(BAD_POSES)]
        pos, quat = BAD_POSES[name]
        self.injected[name] += 1
        sensors = []
        for s in sample.sensors:
            p = s.position_m + [2.0, 0, 0] if isinstance(pos, str) else \
                (s.position_m if pos is None else pos)
            sensors.append(SensorPose(s.address, p, s.quaternion_wxyz if quat is None else quat,
                                      s.buttons))
        return Sample(sample.receive_time, sample.chassis_time, sample.sequence, sample.lost,
                      tuple(sensors))


def _check_frames(frames) -> float:
    """All geometry finite; the largest change of the 4D frame between consecutive frames, less
    what the walk itself moves it in the time between them (at most about 1.5 per second: a
    loaded machine may deliver two frames 100 ms apart)."""
    worst = 0.0
    prev = prev_t = None
    for f in frames:
        for obj in f.frame.objects:
            if obj.positions is not None:
                assert np.isfinite(obj.positions).all()
            if obj.transform is not None:
                assert np.isfinite(obj.transform).all()
        frame4 = np.asarray(f.frame.view.frame4)
        assert np.isfinite(frame4).all() and np.isfinite(f.frame.head.position_m).all()
        if prev is not None:
            walked = 2.0 * max(0.0, f.frame.sensor_time - prev_t - 1.0 / 80.0)
            worst = max(worst, float(np.abs(frame4 - prev).max()) - walked)
        prev, prev_t = frame4, f.frame.sensor_time
    return worst


async def test_bad_poses_in_process_are_rejected_and_the_view_holds(rec):
    source = PoisonedSource()
    app = ServerApp(ServerConfig(tracker="sim", listen="127.0.0.1:0"), source=source)
    await app.start()
    try:
        async with DisplayProbe(app.url, "wall") as probe:
            assert await probe.wait_for(lambda s: len(s.frame_ids) >= 200, 15)
            frames = list(probe.state.frames)
    finally:
        await app.stop()
    worst = _check_frames(frames)
    stats = app.mapper.stats
    injected = sum(source.injected.values())
    assert min(source.injected.values()) >= 3
    # Each bad sample carries a bad pose on all three sensors; every one is rejected.
    assert stats.rejected >= 0.9 * 3 * stats.samples / 4  # superseded samples never map
    assert stats.rejected_nonfinite > 0 and stats.rejected_range > 0
    assert stats.rejected_quaternion > 0 and stats.rejected_jump > 0
    # The walk itself moves the frame by up to ~0.03 between frames (more when a loaded machine
    # delays one: 0.036-0.051 seen); a bad pose that leaked would move it by ~1 (the 2 m jump
    # is 2.1 rad on the 4D sphere of R = 0.955 m), so 0.1 tells the two apart.
    assert worst < 0.1, worst
    assert app.counters.frame_errors == 0
    assert {f.frame.tracking for f in frames[-50:]} == {"ok"}
    rec("bad input", "poses in process: " + ", ".join(BAD_POSES), injected,
        f"every bad pose rejected and counted (nonfinite {stats.rejected_nonfinite}, range "
        f"{stats.rejected_range}, quaternion {stats.rejected_quaternion}, jump "
        f"{stats.rejected_jump}); {len(frames)} frames all finite, tracking ok, frame step "
        f"max {worst:.4f}")


class ExtremeChassis(SimulatedChassis):
    """A chassis whose every 5th cycle carries, by turns, words at full scale (a jump beyond the
    transmitter's range), a zero-length quaternion, and the most negative words."""

    def __init__(self) -> None:
        super().__init__("walk", rate_hz=80.0)
        self.bad_cycles = 0

    def data_body(self, t: float, cycle: int = 0) -> bytes:
        body = super().data_body(t, cycle)
        self._n = getattr(self, "_n", 0) + 1
        if self._n % 5:
            return body
        kind = (self._n // 5) % 3
        out = []
        for r in decode_records(body):
            w = list(r.words)
            if r.format == Format.POS_QUAT:
                if kind == 0:
                    w[0:3] = [0x7FFF, 0x7FFF, 0x7FFF]
                elif kind == 1:
                    w[3:7] = [0, 0, 0, 0]
                else:
                    w = [-0x8000] * len(w)
            out.append(r._replace(words=tuple(w)))
        self.bad_cycles += 1
        return encode_records(out)


async def test_extreme_words_over_the_wire_are_rejected_and_screens_see_ok(rec):
    chassis = ExtremeChassis()
    async with tracked_server(chassis) as (_, app):
        async with DisplayProbe(app.url, "wall") as probe:
            assert await probe.wait_for(lambda s: len(s.frame_ids) >= 200, 15)
            frames = list(probe.state.frames)
    worst = _check_frames(frames)
    stats = app.mapper.stats
    assert chassis.bad_cycles >= 30
    assert stats.rejected >= 3 * (chassis.bad_cycles - 3)
    assert stats.rejected_range > 0 and stats.rejected_quaternion + stats.rejected_nonfinite > 0
    assert worst < 0.05, worst
    with contextlib.suppress(Exception):
        await asyncio.sleep(0)
    assert {f.frame.tracking for f in frames[-50:]} == {"ok"}
    rec("bad input", "poses over the wire: full-scale words, zero quaternion, -32768 words",
        chassis.bad_cycles, f"rejected by the mapping (range {stats.rejected_range}, quaternion "
        f"{stats.rejected_quaternion}, nonfinite {stats.rejected_nonfinite}, jump "
        f"{stats.rejected_jump}); screens got {len(frames)} finite frames, tracking ok, "
        f"frame step max {worst:.4f}")
