"""Scripted motion of the head and both hands, in the room frame (metres, +y up, -z forward).

One implementation serves the TCP chassis simulator (which encodes the poses into records) and
the in-process simulated source of server/tracking (which yields them as Samples directly).
Sensor 0 is the head, 1 the left hand, 2 the right hand; further sensors ride on the body.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.motionstar.frames import quat_multiply, quat_normalise

HEAD_HEIGHT_M = 1.60  # the mapping's default home height, so scripts start at the identity view
_OUT_S, _BACK_S, _LOOP_S = 4.0, 4.0, 8.0
WALK_PERIOD_S = _OUT_S + _BACK_S + _LOOP_S


@dataclass(frozen=True)
class Floor:
    """Where a simulated visitor may put their eyes: a rectangle of the floor (x and z ranges,
    room metres), home (where every script starts, the identity view), a box around the object
    (x and z ranges) the walk keeps out of, and whether the visitor sits (a desk).

    The default is a 3 m CAVE's floor less a body's margin, home at its centre, no object."""

    x: tuple[float, float] = (-1.25, 1.25)
    z: tuple[float, float] = (-1.25, 1.25)
    home: tuple[float, float, float] = (0.0, HEAD_HEIGHT_M, 0.0)
    keep_out_x: tuple[float, float] | None = None
    keep_out_z: tuple[float, float] | None = None
    seated: bool = False

    def contains(self, x: float, z: float) -> bool:
        """Whether (x, z) is on the floor and outside the keep-out box."""
        on = self.x[0] - 1e-9 <= x <= self.x[1] + 1e-9 and self.z[0] - 1e-9 <= z <= self.z[1] + 1e-9
        return on and not self._kept_out(x, z)

    def _kept_out(self, x: float, z: float) -> bool:
        if self.keep_out_x is None or self.keep_out_z is None:
            return False
        # a point on the box's edge is out of it (the scripts walk along it)
        return (self.keep_out_x[0] + 1e-6 < x < self.keep_out_x[1] - 1e-6
                and self.keep_out_z[0] + 1e-6 < z < self.keep_out_z[1] - 1e-6)

    def segment_clear(self, a: np.ndarray, b: np.ndarray, steps: int = 64) -> bool:
        """Whether the straight walk from a to b ((x, z) each) stays on the floor."""
        return all(self.contains(*(a + (b - a) * u)) for u in np.linspace(0.0, 1.0, steps))


class ScriptError(ValueError):
    """A motion script that cannot be built (unknown name, unreadable CSV)."""


@dataclass(frozen=True)
class Poses:
    """Every sensor's pose at one instant: positions (n, 3), quaternions (n, 4) w-first, buttons."""

    positions_m: np.ndarray
    quaternions_wxyz: np.ndarray
    buttons: np.ndarray  # (n,) int


def axis_angle_quat(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by `angle` radians about the unit `axis`."""
    a = np.asarray(angle, dtype=np.float64) / 2.0
    axis = np.asarray(axis, dtype=np.float64)
    return np.concatenate([np.cos(a)[..., None], np.sin(a)[..., None] * axis], axis=-1)


def _qmul(p: tuple[float, ...], q: tuple[float, ...]) -> tuple[float, float, float, float]:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw)


def _yaw_pitch_roll(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> tuple[float, ...]:
    """Yaw about +y, then pitch about +x, then roll about the forward axis -z (plain floats:
    this runs for every sensor of every packet)."""
    q_yaw = (math.cos(yaw / 2), 0.0, math.sin(yaw / 2), 0.0)
    q_pitch = (math.cos(pitch / 2), math.sin(pitch / 2), 0.0, 0.0)
    q_roll = (math.cos(roll / 2), 0.0, 0.0, -math.sin(roll / 2))
    return _qmul(_qmul(q_yaw, q_pitch), q_roll)


class MotionScript:
    """A deterministic function of time: `poses(t)` for `sensors` sensors."""

    name = "script"

    def __init__(self, sensors: int = 3) -> None:
        if sensors < 1:
            raise ScriptError("a motion script needs at least one sensor")
        self.sensors = sensors

    def body(self, t: float) -> tuple[np.ndarray, float, float]:
        """Head position (3,), body yaw and head look-around yaw at time t (radians)."""
        raise NotImplementedError

    def hands(self, t: float) -> tuple[float, float, int]:
        """Hand spread (m), forearm turn (rad) and the button bits of the right hand."""
        # Periods divide the walk period (16 s), so the whole script repeats exactly.
        spread = 0.25 + 0.15 * math.sin(2 * math.pi * t / 3.2)
        turn = math.radians(60.0) * math.sin(2 * math.pi * t / 4.0)
        button = 1 if math.sin(2 * math.pi * t / 8.0) > 0.5 else 0
        return spread, turn, button

    def poses(self, t: float) -> Poses:
        """Every sensor's room-frame pose at time t seconds."""
        head, body_yaw, look = self.body(t)
        spread, turn, button = self.hands(t)
        n = self.sensors
        pos = np.empty((n, 3))
        quat = np.empty((n, 4))
        buttons = np.zeros(n, dtype=np.int64)
        c, s = math.cos(body_yaw), math.sin(body_yaw)

        hx, hy, hz = (float(v) for v in head)

        def body_to_room(v: tuple[float, float, float]) -> tuple[float, float, float]:
            x, y, z = v  # body frame: x right, y up, -z forward; yaw about +y
            return (hx + c * x + s * z, hy + y, hz - s * x + c * z)

        pos[0] = head
        quat[0] = _yaw_pitch_roll(body_yaw + look, math.radians(-8.0))
        offsets = [(-spread, -0.45, -0.35), (spread, -0.45, -0.35)]
        for k in range(1, n):
            if k <= 2:
                side = -1.0 if k == 1 else 1.0
                pos[k] = body_to_room(offsets[k - 1])
                quat[k] = _yaw_pitch_roll(body_yaw, 0.0, side * turn)
                buttons[k] = button if k == 2 else 0
            else:  # extra sensors: on the body below the head, spaced down the spine
                pos[k] = body_to_room((0.0, -0.35 - 0.2 * (k - 3), 0.05))
                quat[k] = _yaw_pitch_roll(body_yaw)
        return Poses(pos, quat_normalise(quat), buttons)


class Still(MotionScript):
    """Standing at home, facing the front wall, hands still."""

    name = "still"

    def __init__(self, sensors: int = 3, floor: Floor | None = None) -> None:
        super().__init__(sensors)
        self.floor = floor or Floor()

    def body(self, t: float) -> tuple[np.ndarray, float, float]:
        return np.array(self.floor.home, dtype=np.float64), 0.0, 0.0

    def hands(self, t: float) -> tuple[float, float, int]:
        return 0.25, 0.0, 0


def _ease(u: float) -> float:
    """0 -> 1 with zero speed at both ends, so the walk never jerks."""
    return (1.0 - math.cos(math.pi * min(1.0, max(0.0, u)))) / 2.0


class Walk(MotionScript):
    """From home to the floor's farthest corner that a straight walk reaches without crossing
    the object's box (the antipode, when R is the room's), and back; then a closed loop through
    home, as large as the floor allows away from the object (its holonomy turns the view).
    Hands move apart and together and turn. Eyes never leave `floor`."""

    name = "walk"

    def __init__(self, sensors: int = 3, floor: Floor | None = None) -> None:
        super().__init__(sensors)
        self.floor = floor or Floor()
        f = self.floor
        home = np.array([f.home[0], f.home[2]])
        corners = [np.array([x, z]) for x in f.x for z in f.z]
        reachable = [c for c in corners if f.segment_clear(home, c)] or [home]
        self.far = max(reachable, key=lambda c: float(np.linalg.norm(c - home)))
        # The loop: a circle through home, centred away from the object's box, as large as
        # the floor lets it be.
        away = home - (np.array([np.mean(f.keep_out_x), np.mean(f.keep_out_z)])
                       if f.keep_out_x and f.keep_out_z else np.array([home[0], home[1] + 1]))
        if np.linalg.norm(away) < 1e-9:
            away = np.array([1.0, 0.0])
        self.loop_dir = away / np.linalg.norm(away)
        self.loop_r = 0.0
        for r in np.linspace(1.5, 0.1, 57):
            centre = home + r * self.loop_dir
            a = np.linspace(0, 2 * np.pi, 48)
            ring = centre + r * np.stack([np.cos(a), np.sin(a)], axis=1)
            if all(f.contains(*p) for p in ring):
                self.loop_r = float(r)
                break

    def body(self, t: float) -> tuple[np.ndarray, float, float]:
        f = self.floor
        home = np.array([f.home[0], f.home[2]])
        u = t % WALK_PERIOD_S
        look = math.radians(15.0) * math.sin(2 * math.pi * t * 3.0 / WALK_PERIOD_S)
        out = self.far - home
        yaw_out = math.atan2(-out[0], -out[1]) if np.linalg.norm(out) > 1e-9 else 0.0
        if u < _OUT_S + _BACK_S:
            k = _ease(u / _OUT_S) if u < _OUT_S else 1.0 - _ease((u - _OUT_S) / _BACK_S)
            x, z = home + k * out
            return np.array([x, f.home[1], z]), yaw_out, look
        theta = 2.0 * math.pi * _ease((u - _OUT_S - _BACK_S) / _LOOP_S)
        r = self.loop_r
        # Round the circle from home, counter-clockwise seen from above, facing along the path.
        d = self.loop_dir
        centre = home + r * d
        start = math.atan2(-d[1], -d[0])
        a = start - theta
        x, z = centre + r * np.array([math.cos(a), math.sin(a)])
        tangent = np.array([math.sin(a), -math.cos(a)])
        yaw = math.atan2(-tangent[0], -tangent[1])
        return np.array([x, f.home[1], z]), yaw, look


class Orbit(MotionScript):
    """Circling home at the largest radius (up to 1.2 m) the floor allows away from the
    object, always facing home's centre."""

    name = "orbit"
    period_s = 20.0

    def __init__(self, sensors: int = 3, floor: Floor | None = None) -> None:
        super().__init__(sensors)
        self.floor = floor or Floor()
        home = np.array([self.floor.home[0], self.floor.home[2]])
        a = np.linspace(0, 2 * np.pi, 72)
        self.radius_m = 0.1
        for r in np.linspace(1.2, 0.1, 45):
            ring = home + r * np.stack([np.sin(a), np.cos(a)], axis=1)
            if all(self.floor.contains(*p) for p in ring):
                self.radius_m = float(r)
                break

    def body(self, t: float) -> tuple[np.ndarray, float, float]:
        a = 2 * math.pi * t / self.period_s
        hx, hy, hz = self.floor.home
        pos = np.array([hx + self.radius_m * math.sin(a), hy, hz + self.radius_m * math.cos(a)])
        # Facing the centre: forward (-z body) must point along -pos, i.e. yaw = a.
        return pos, a, 0.0


class Seated(MotionScript):
    """A visitor at a desk: the head sways and leans within DESK reach (0.3 m) of home, looking
    at the screen, while the hands work (apart, together, turning, the mode button)."""

    name = "seated"
    reach_m = 0.25

    def __init__(self, sensors: int = 3, floor: Floor | None = None) -> None:
        super().__init__(sensors)
        self.floor = floor or Floor(x=(-0.3, 0.3), z=(-0.3, 0.3), home=(0.0, 1.17, 0.0),
                                    seated=True)

    def body(self, t: float) -> tuple[np.ndarray, float, float]:
        w = 2 * math.pi * t / WALK_PERIOD_S
        hx, hy, hz = self.floor.home
        # a Lissajous sway: side to side twice, lean in and out three times a period
        pos = np.array([hx + self.reach_m * math.sin(2 * w), hy + 0.04 * math.sin(5 * w),
                        hz + 0.6 * self.reach_m * math.sin(3 * w)])
        return pos, 0.0, math.radians(10.0) * math.sin(w)


class CsvPlayback(MotionScript):
    """Recorded poses: rows `t,address,x,y,z,qw,qx,qy,qz[,buttons]`, looped, interpolated."""

    name = "csv"

    def __init__(self, path: str | Path, sensors: int | None = None) -> None:
        rows: dict[int, list[list[float]]] = {}
        try:
            with open(path, newline="") as fh:
                for lineno, row in enumerate(csv.reader(fh), 1):
                    if not row or row[0].strip().startswith("#") or row[0].strip() == "t":
                        continue
                    if len(row) < 9:
                        raise ScriptError(f"{path}:{lineno}: expected t,address,x,y,z,qw,qx,"
                                          f"qy,qz[,buttons], got {len(row)} columns")
                    vals = [float(v) for v in row[:9]] + [float(row[9]) if len(row) > 9 else 0]
                    rows.setdefault(int(vals[1]), []).append(vals)
        except OSError as exc:
            raise ScriptError(f"cannot read motion CSV {path}: {exc.strerror}") from exc
        except ValueError as exc:
            raise ScriptError(f"{path}: {exc}") from exc
        if not rows:
            raise ScriptError(f"{path}: no poses in the file")
        self._tracks = []
        for addr in sorted(rows):
            a = np.array(sorted(rows[addr], key=lambda r: r[0]))
            self._tracks.append((a[:, 0], a[:, 2:5], quat_normalise(a[:, 5:9]), a[:, 9]))
        starts = min(tr[0][0] for tr in self._tracks)
        ends = max(tr[0][-1] for tr in self._tracks)
        self._t0 = starts
        self._duration = max(ends - starts, 1e-3)
        super().__init__(len(self._tracks) if sensors is None else sensors)

    def poses(self, t: float) -> Poses:
        tt = self._t0 + (t % self._duration)
        n = self.sensors
        pos, quat = np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1))
        buttons = np.zeros(n, dtype=np.int64)
        for k, (ts, p, q, b) in enumerate(self._tracks[:n]):
            j = int(np.clip(np.searchsorted(ts, tt) - 1, 0, len(ts) - 1))
            j2 = min(j + 1, len(ts) - 1)
            span = ts[j2] - ts[j]
            u = 0.0 if span <= 0 else float(np.clip((tt - ts[j]) / span, 0, 1))
            pos[k] = p[j] + u * (p[j2] - p[j])
            q2 = q[j2] if float(q[j] @ q[j2]) >= 0 else -q[j2]
            quat[k] = q[j] + u * (q2 - q[j])  # normalised lerp: fine between close samples
            buttons[k] = int(b[j])
        return Poses(pos, quat_normalise(quat), buttons)


class Noisy(MotionScript):
    """Another script plus Gaussian sensor noise of stated standard deviations, seeded."""

    def __init__(self, inner: MotionScript, *, noise_m: float, noise_deg: float = 0.0,
                 seed: int = 0) -> None:
        super().__init__(inner.sensors)
        self.inner, self.noise_m, self.noise_deg = inner, float(noise_m), float(noise_deg)
        self.name = inner.name
        self._rng = np.random.default_rng(seed)

    def poses(self, t: float) -> Poses:
        p = self.inner.poses(t)
        n = self.sensors
        pos = p.positions_m + self._rng.normal(0.0, self.noise_m, (n, 3)) if self.noise_m \
            else p.positions_m
        quat = p.quaternions_wxyz
        if self.noise_deg:
            axis = self._rng.normal(size=(n, 3))
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            angle = np.radians(self._rng.normal(0.0, self.noise_deg, n))
            quat = quat_normalise(quat_multiply(quat, axis_angle_quat(axis, angle)))
        return Poses(pos, quat, p.buttons)


SCRIPTS: dict[str, Callable[..., MotionScript]] = {"still": Still, "walk": Walk, "orbit": Orbit,
                                                   "seated": Seated}


def make_script(name: str, *, sensors: int = 3, seed: int = 0, noise_m: float = 0.0,
                noise_deg: float = 0.0, floor: Floor | None = None) -> MotionScript:
    """A script by name (`still`, `walk`, `orbit`, `seated`, or a path to a CSV file), with
    noise; the named scripts move on `floor` (default: a 3 m CAVE's)."""
    if name in SCRIPTS:
        script = SCRIPTS[name](sensors, floor)
    elif name.endswith(".csv") or Path(name).is_file():
        script = CsvPlayback(name, sensors)
    else:
        raise ScriptError(f"unknown motion script {name!r}: use one of "
                          f"{', '.join(SCRIPTS)} or a path to a .csv file")
    if noise_m or noise_deg:
        if noise_m < 0 or noise_deg < 0:
            raise ScriptError("noise standard deviations must be >= 0")
        script = Noisy(script, noise_m=noise_m, noise_deg=noise_deg, seed=seed)
    return script
