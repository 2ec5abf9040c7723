"""`Mapper`: the state machine from tracker `Sample`s to the 4D view (Murata & Hashimoto §5).

Sample in, `MappingOutput` out; no sockets and no clock of its own (time is the sample's
receive_time). Per sample:

1. each role sensor (head, left, right) is validated (finite, within full scale of the
   transmitter, a unit quaternion, no impossible jump), then filtered and predicted;
2. two channels, the head (its displacement from home) and the hands (yaw, pitch and distance
   of the line joining them), follow their sensors, hold them through short losses, ease to a
   neutral value after `hold_s` and ease back when the sensors return; freeze holds them;
3. the head's displacement goes through the exponential map to n on S^3 and the frame is
   transported along the path (sub-stepped for large moves); easing to neutral also unwinds the
   frame's holonomy, so neutral is the identity frame at home;
4. the hands give rotation3 and, by mode, the eye distance or 3D scale, or the slice depth.
"""

from __future__ import annotations

import math

import numpy as np

from server.fourd.view import View4
from server.mapping.config import MappingConfig
from server.mapping.controls import LIGHTING, Command, ObjectTransform
from server.mapping.filters import PositionFilter
from server.mapping.hands import hand_angles, rotation_from_angles, wrap_angle
from server.mapping.output import MappingOutput, MappingStats
from server.mapping.sphere import radial_frame, sphere_normal
from server.mapping.transport import TransportedFrame
from server.tracking.sample import Sample, SensorPose

# Slack on top of the speed gate's max_speed * gap: receive-time jitter can bring two packets
# almost together, so a gap can look much shorter than the motion it really covers.
_JUMP_SLACK_M = 0.1


def _smoothstep(x: float) -> float:
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


def _ease(elapsed: float, ease_s: float) -> float:
    """The smoothstep ramp from 0 to 1 over ease_s seconds (1 at once when ease_s is 0)."""
    return _smoothstep(elapsed / ease_s) if ease_s > 0 else 1.0


class _Channel:
    """Hold and ease of one tracked channel (the head's place, the hands' yaw, pitch and
    distance): it follows the sensors; when they come back after a loss, or jump to a place
    accepted as real, the view eases there from where it was; when they are gone past hold_s
    it eases to neutral (the caller's neutral: the head's unwinds its holonomy)."""

    __slots__ = ("live", "ever_live", "anchor", "t0")

    def __init__(self) -> None:
        self.live = False
        self.ever_live = False
        self.anchor: tuple[float, float, float] | None = None  # where the current ease starts
        self.t0 = 0.0

    def follow(self, t: float, current: tuple, relocated: bool) -> bool:
        """The sensors are available; True when they just came back (an ease starts)."""
        if not self.live:
            self.live = True
            # the very first pose is taken as it is: there is no earlier view to ease from
            self.anchor = current if self.ever_live else None
            self.ever_live = True
            self.t0 = t
            return True
        if relocated:
            self.restart(t, current)
        return False

    def lost(self, t: float, current: tuple) -> bool:
        """The sensors are gone past hold_s; True when the ease to neutral starts now."""
        if not self.live:
            return False
        self.live = False
        self.restart(t, current)
        return True

    def restart(self, t: float, current: tuple) -> None:
        """Ease again from `current` (a thaw, a jump, a loss)."""
        self.anchor, self.t0 = current, t

    def ramp(self, t: float, ease_s: float) -> float:
        """How far the current ease has come, 0 to 1; at 1 the ease is over (no anchor)."""
        s = _ease(t - self.t0, ease_s)
        if s >= 1.0:
            self.anchor = None
        return s


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _rotate(q: tuple[float, float, float, float], v: tuple[float, float, float]
            ) -> tuple[float, float, float]:
    # v' = q v q*, for a unit q = (w, x, y, z): v + 2 w (u x v) + 2 u x (u x v)
    w, x, y, z = q
    vx, vy, vz = v
    cx = y * vz - z * vy
    cy = z * vx - x * vz
    cz = x * vy - y * vx
    return (vx + 2.0 * (w * cx + y * cz - z * cy),
            vy + 2.0 * (w * cy + z * cx - x * cz),
            vz + 2.0 * (w * cz + x * cy - y * cx))


def _rotation_power(a3: np.ndarray, f: float) -> np.ndarray:
    """The rotation a3 (3, 3) raised to the real power f (same axis, angle times f)."""
    # Shepperd's method: the quaternion of a3 from its largest diagonal combination.
    m = a3
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    cands = [tr, m[0, 0], m[1, 1], m[2, 2]]
    k = int(np.argmax(cands))
    if k == 0:
        w = math.sqrt(max(1.0 + tr, 0.0)) / 2.0
        x, y, z = (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), \
            (m[1, 0] - m[0, 1]) / (4 * w)
    elif k == 1:
        x = math.sqrt(max(1.0 + 2 * m[0, 0] - tr, 0.0)) / 2.0
        w, y, z = (m[2, 1] - m[1, 2]) / (4 * x), (m[0, 1] + m[1, 0]) / (4 * x), \
            (m[0, 2] + m[2, 0]) / (4 * x)
    elif k == 2:
        y = math.sqrt(max(1.0 + 2 * m[1, 1] - tr, 0.0)) / 2.0
        w, x, z = (m[0, 2] - m[2, 0]) / (4 * y), (m[0, 1] + m[1, 0]) / (4 * y), \
            (m[1, 2] + m[2, 1]) / (4 * y)
    else:
        z = math.sqrt(max(1.0 + 2 * m[2, 2] - tr, 0.0)) / 2.0
        w, x, y = (m[1, 0] - m[0, 1]) / (4 * z), (m[0, 2] + m[2, 0]) / (4 * z), \
            (m[1, 2] + m[2, 1]) / (4 * z)
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-15:
        return np.eye(3)
    half = math.atan2(s, w) * f
    k2 = math.sin(half) / s
    w, x, y, z = math.cos(half), x * k2, y * k2, z * k2
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class _SensorTrack:
    """One role sensor: validation, the speed gate, filtering; its last accepted pose."""

    __slots__ = ("filter", "good_t", "raw", "pos", "quat", "buttons", "jump_streak", "relocated")

    def __init__(self, config: MappingConfig) -> None:
        self.filter = PositionFilter(config.filter, config.lead_s)
        self.good_t: float | None = None  # receive time of the last accepted pose
        self.raw = (0.0, 0.0, 0.0)  # last accepted measured position
        self.pos = (0.0, 0.0, 0.0)  # ... filtered and predicted
        self.quat = (1.0, 0.0, 0.0, 0.0)
        self.buttons = 0
        self.jump_streak = 0
        self.relocated = False  # a jump was accepted as real: the view eases to it

    def held_for(self, t: float) -> float:
        """Seconds since the last accepted pose (inf when none yet)."""
        return math.inf if self.good_t is None else t - self.good_t


class Mapper:
    """Tracker samples to the 4D view: `update(sample)` per sample, `apply(control)` any time."""

    def __init__(self, config: MappingConfig | None = None) -> None:
        self.config = config or MappingConfig()
        self.stats = MappingStats()
        cfg = self.config
        # constants of the per-pose checks, read once
        self._transmitter = tuple(float(v) for v in cfg.transmitter_m)
        self._full_scale2 = float(cfg.full_scale_m) ** 2
        self._max_speed = cfg.max_speed_mps
        self._hold_s = cfg.hold_s
        self._filtering = cfg.filter.enabled or cfg.lead_s != 0.0
        self._half_ipd = 0.5 * cfg.ipd_m
        offset = tuple(float(v) for v in cfg.eye_offset_m)
        self._eye_offset = offset if any(offset) else None
        # The address whose buttons each switch reads (None: every sensor's), resolved once so
        # the per-sample loop compares integers.
        self._mode_from = self._button_address(cfg.mode_button_sensor)
        self._freeze_from = self._button_address(cfg.freeze_button_sensor)
        self.reset()

    def _button_address(self, sensor: str | int) -> int | None:
        """The FBB address a button switch reads (a role's, or as given); None for "any"."""
        cfg = self.config
        if sensor == "any":
            return None
        roles = {"head": cfg.head, "left": cfg.left, "right": cfg.right}
        return roles[sensor] if isinstance(sensor, str) else int(sensor)

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Back to the start: identity frame at home, neutral hands, no history, default mode."""
        cfg = self.config
        self.frame = TransportedFrame(cfg.reortho_every)
        self._tracks = {addr: _SensorTrack(cfg) for addr in (cfg.head, cfg.left, cfg.right)}
        self._head = self._tracks[cfg.head]
        self._left = self._tracks[cfg.left]
        self._right = self._tracks[cfg.right]
        self.mode = cfg.mode
        self.frozen = False
        self.object = ObjectTransform()
        self.object_name = cfg.object_name
        self.draw_mode = cfg.draw_mode
        self.lighting = cfg.lighting
        self.occlusion = True  # Hanson's w-buffer rule, on until a visitor asks for every sheet
        self._mode_buttons = 0  # the bits the mode switch last read, for rising edges
        self._freeze_buttons = 0
        self._time = 0.0
        self._sequence = -1
        # head channel: effective displacement from home, the target (live or neutral), the ramp
        self._p = (0.0, 0.0, 0.0)
        self._head_ease = _Channel()
        self._head_unwind: np.ndarray | None = None  # holonomy being unwound toward neutral
        # hands channel: yaw, pitch, distance
        self._neutral_hands = (0.0, 0.0, self._distance_neutral())
        self._hands = self._neutral_hands
        self._hands_ease = _Channel()
        self._yaw_live = 0.0
        self._obj_cache: tuple[np.ndarray, ...] | None = None

    def _distance_neutral(self) -> float:
        """The hand separation that means "no change" for what the hands set in this mode."""
        cfg = self.config
        if self.mode == "slice":
            return cfg.slice_depth.neutral_m
        return (cfg.scale if cfg.projection_hands == "scale" else cfg.eye_distance).neutral_m

    # --------------------------------------------------------------- samples
    def update(self, sample: Sample) -> MappingOutput:
        """Advance by one tracker sample and return the view for it."""
        t = float(sample.receive_time)
        self._time = t
        self._sequence = int(sample.sequence)
        self.stats.samples += 1
        mode_from, freeze_from = self._mode_from, self._freeze_from
        mode_bits = freeze_bits = 0
        seen = []
        for pose in sample.sensors:
            address = pose.address
            track = self._tracks.get(address)
            if track is None:
                # not a role sensor (a wand, a spare): only its buttons count
                if type(pose.buttons) is not int:
                    continue
                buttons = pose.buttons
            else:
                if track in seen:
                    continue  # a repeated address: the first record of a sample wins
                seen.append(track)
                if not self._accept(track, pose, t):
                    continue
                buttons = track.buttons
            # Each switch reads only its own sensor (the right hand by default), so a button
            # on the other hand, the head or a wand does not switch the mode unless configured.
            if mode_from is None or address == mode_from:
                mode_bits |= buttons
            if freeze_from is None or address == freeze_from:
                freeze_bits |= buttons
        if len(seen) < 3:
            self.stats.missing += 3 - len(seen)
        self._press(mode_bits, freeze_bits)
        if not self.frozen:
            self._update_head(t)
            self._update_hands(t)
        return self._output()

    def _accept(self, track: _SensorTrack, pose: SensorPose, t: float) -> bool:
        """Validate one pose; on success update the track and return True, else count it."""
        stats = self.stats
        try:
            px, py, pz = pose.position_m.tolist()
            qw, qx, qy, qz = pose.quaternion_wxyz.tolist()
            # x * 0 is 0 for every finite x, NaN for NaN and inf: one test for all seven; a
            # string or None raises TypeError on the way, and complex numbers fail `<=`
            total = px + py + pz + qw + qx + qy + qz
            finite = total * 0.0 == 0.0 and -1e300 <= total <= 1e300
        except (AttributeError, TypeError, ValueError):
            finite = False
        if not finite:
            stats.rejected += 1
            stats.rejected_nonfinite += 1
            return False
        tx, ty, tz = self._transmitter
        dx, dy, dz = px - tx, py - ty, pz - tz
        if dx * dx + dy * dy + dz * dz > self._full_scale2:
            stats.rejected += 1
            stats.rejected_range += 1
            return False
        qq = qw * qw + qx * qx + qy * qy + qz * qz
        if not 0.81 <= qq <= 1.21:  # |q| within 10 % of 1; zero-length quaternions caught here
            stats.rejected += 1
            stats.rejected_quaternion += 1
            return False
        max_speed = self._max_speed
        if max_speed is not None and track.good_t is not None:
            gap = t - track.good_t
            if gap <= self._hold_s:
                rx, ry, rz = track.raw
                dx, dy, dz = px - rx, py - ry, pz - rz
                allowed = max_speed * (gap if gap > 0.0 else 0.0) + _JUMP_SLACK_M
                if dx * dx + dy * dy + dz * dz > allowed * allowed:
                    track.jump_streak += 1
                    if track.jump_streak < self.config.jump_accept_after:
                        stats.rejected += 1
                        stats.rejected_jump += 1
                        return False
                    # it persists: a real relocation; take it and start the filter afresh
                    track.filter.reset()
                    track.relocated = True
        track.jump_streak = 0
        track.good_t = t
        track.raw = (px, py, pz)
        if qq != 1.0:
            inv = 1.0 / math.sqrt(qq)
            qw, qx, qy, qz = qw * inv, qx * inv, qy * inv, qz * inv
        track.quat = (qw, qx, qy, qz)
        buttons = pose.buttons
        track.buttons = buttons if type(buttons) is int else 0
        if self._filtering:
            track.pos = track.filter.update(t, px, py, pz)
        else:
            track.pos = (px, py, pz)
        return True

    def _press(self, mode_bits: int, freeze_bits: int) -> None:
        """Toggle mode / freeze on a press (a rising edge) of their bits on their sensors."""
        cfg = self.config
        mode_pressed = mode_bits & ~self._mode_buttons
        freeze_pressed = freeze_bits & ~self._freeze_buttons
        self._mode_buttons, self._freeze_buttons = mode_bits, freeze_bits
        if mode_pressed & cfg.mode_button_mask:
            self._set_mode("slice" if self.mode == "projection" else "projection")
        if freeze_pressed & cfg.freeze_button_mask:
            self._set_frozen(not self.frozen)

    # ----------------------------------------------------------------- head
    def _update_head(self, t: float) -> None:
        cfg = self.config
        track = self._head
        available = track.held_for(t) <= cfg.hold_s
        if available:
            hx, hy, hz = cfg.home_m
            x, y, z = track.pos
            live = (x - hx, y - hy, z - hz)
            ease = self._head_ease
            if ease.follow(t, self._p, track.relocated):
                self._head_unwind = None
            track.relocated = False
            anchor = ease.anchor
            if anchor is not None:
                s = ease.ramp(t, cfg.ease_s)
                if s < 1.0:
                    live = (anchor[0] + s * (live[0] - anchor[0]),
                            anchor[1] + s * (live[1] - anchor[1]),
                            anchor[2] + s * (live[2] - anchor[2]))
            self._move_head(live)
            return
        if self._head_ease.lost(t, self._p):
            # held past hold_s: ease to home, unwinding the holonomy on the way
            self.stats.losses += 1
            self._begin_head_neutral(t)
        if self._head_unwind is None:
            return  # already neutral (or never tracked)
        ax, ay, az = self._head_ease.anchor
        s = self._head_ease.ramp(t, cfg.ease_s)
        k = 1.0 - s
        self._p = (ax * k, ay * k, az * k)
        if s >= 1.0:
            self.frame.reset()
            self._head_unwind = None
            return
        # Straight back toward home is a radial path, along which the transported frame is the
        # radial frame times a constant rotation; shrinking that rotation's angle to zero with
        # the ramp lands on the identity frame at home, continuously.
        target = radial_frame(*self._p, cfg.radius_m)
        target[:3] = _rotation_power(self._head_unwind, k) @ target[:3]
        self.frame.set_rows(target)

    def _begin_head_neutral(self, t: float) -> None:
        """Start easing from the current head state to home and the identity frame."""
        self._head_ease.restart(t, self._p)
        radial = radial_frame(*self._p, self.config.radius_m)
        self._head_unwind = (self.frame.as_array() @ radial.T)[:3, :3]

    def _move_head(self, p: tuple[float, float, float]) -> None:
        """Transport the frame along the straight room path from the current p to p."""
        cfg = self.config
        ox, oy, oz = self._p
        x, y, z = p
        dx, dy, dz = x - ox, y - oy, z - oz
        step2 = dx * dx + dy * dy + dz * dz
        if step2 == 0.0:
            return
        r = cfg.radius_m
        if step2 > cfg.max_substep_m * cfg.max_substep_m:
            k = min(math.ceil(math.sqrt(step2) / cfg.max_substep_m), cfg.max_substeps)
            self.stats.substeps += k - 1
            for i in range(1, k):
                f = i / k
                self.frame.move_to(sphere_normal(ox + f * dx, oy + f * dy, oz + f * dz, r))
        self.frame.move_to(sphere_normal(x, y, z, r))
        self._p = p

    # ---------------------------------------------------------------- hands
    def _update_hands(self, t: float) -> None:
        cfg = self.config
        left, right = self._left, self._right
        available = max(left.held_for(t), right.held_for(t)) <= cfg.hold_s
        neutral = self._neutral_hands
        if available:
            lx, ly, lz = left.pos
            rx, ry, rz = right.pos
            dx, dy, dz = rx - lx, ry - ly, rz - lz
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            if dist >= cfg.min_hand_separation_m:
                yaw, pitch = hand_angles(dx, dy, dz, self._yaw_live, cfg.vertical_cos)
                self._yaw_live = yaw
            else:
                # hands together: the line has no direction; keep the last one
                yaw, pitch = self._hands[0], self._hands[1]
            live = (yaw, pitch, dist)
            ease = self._hands_ease
            ease.follow(t, self._hands, left.relocated or right.relocated)
            left.relocated = right.relocated = False
            anchor = ease.anchor
            if anchor is not None:
                s = ease.ramp(t, cfg.ease_s)
                if s < 1.0:
                    live = self._blend_hands(anchor, live, s)
            self._hands = live
            return
        ease = self._hands_ease
        if ease.lost(t, self._hands):
            self.stats.losses += 1
        anchor = ease.anchor
        if anchor is None:
            return
        s = ease.ramp(t, cfg.ease_s)
        self._hands = neutral if s >= 1.0 else self._blend_hands(anchor, neutral, s)

    @staticmethod
    def _blend_hands(a: tuple[float, float, float], b: tuple[float, float, float],
                     s: float) -> tuple[float, float, float]:
        # yaw the short way round, so easing never spins the object a whole turn
        return (wrap_angle(a[0] + s * wrap_angle(b[0] - a[0])),
                a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2]))

    # -------------------------------------------------------------- controls
    def apply(self, control: Command) -> None:
        """Apply one optional control; the next output (or `output()`) shows it."""
        self.stats.controls += 1
        kind = control.kind
        if kind == "rotate":
            self.object.rotate(control.plane, control.amount)
        elif kind == "translate":
            self.object.translate(control.axis, control.amount)
        elif kind == "scale":
            self.object.multiply_scale(control.amount)
        elif kind == "set_scale":
            self.object.set_scale(control.amount)
        elif kind == "reset":
            self.object.reset()
            self._obj_cache = None
        elif kind == "mode":
            value = control.value
            if value == "toggle":
                value = "slice" if self.mode == "projection" else "projection"
            self._set_mode(value)
        elif kind == "draw":
            value = control.value
            if value == "toggle":
                value = "wireframe" if self.draw_mode == "polygon" else "polygon"
            self.draw_mode = value
        elif kind == "object":
            self.object_name = self._object_choice(control.value)
        elif kind == "lighting":
            value = control.value
            if value == "next":  # the L key: the next of the light modes, from the one held
                held = self.lighting if self.lighting in LIGHTING else LIGHTING[0]
                value = LIGHTING[(LIGHTING.index(held) + 1) % len(LIGHTING)]
            self.lighting = value
        elif kind == "occlusion":
            self.occlusion = {"on": True, "off": False}.get(control.value, not self.occlusion)
        elif kind == "freeze":
            self._set_frozen({"on": True, "off": False}.get(control.value, not self.frozen))

    def _object_choice(self, value: str) -> str:
        names = self.config.objects
        if value not in ("next", "previous") or not names:
            return value
        step = 1 if value == "next" else -1
        i = names.index(self.object_name) if self.object_name in names else -step
        return names[(i + step) % len(names)]

    def _set_mode(self, mode: str) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        # the hands' neutral distance belongs to the quantity they now set
        d = self._distance_neutral()
        self._neutral_hands = (0.0, 0.0, d)
        if not self._hands_ease.live and self._hands_ease.anchor is None:
            self._hands = self._neutral_hands

    def _set_frozen(self, frozen: bool) -> None:
        if frozen == self.frozen:
            return
        self.frozen = frozen
        if not frozen:
            # Ease from the frozen view to wherever the sensors are now; a channel that was
            # easing to neutral when frozen starts that ease again from where it stopped.
            t = self._time
            if self._head_ease.live:
                self._head_ease.restart(t, self._p)
            elif self._head_unwind is not None:
                self._begin_head_neutral(t)
            if self._hands_ease.live or self._hands_ease.anchor is not None:
                self._hands_ease.restart(t, self._hands)

    # ---------------------------------------------------------------- output
    def output(self) -> MappingOutput:
        """The view for the current state without a new sample (e.g. after a control)."""
        return self._output()

    def _hand_values(self) -> tuple[float, float, float]:
        """(eye_distance, hand scale, slice depth) from the hands' distance and the mode."""
        cfg = self.config
        d = self._hands[2]
        if self.mode == "slice":
            return cfg.eye_distance.neutral, cfg.scale.neutral, cfg.slice_depth(d)
        if cfg.projection_hands == "scale":
            return cfg.eye_distance.neutral, cfg.scale(d), cfg.slice_depth.neutral
        return cfg.eye_distance(d), cfg.scale.neutral, cfg.slice_depth.neutral

    def _oldest_pose_time(self) -> float | None:
        """The receive time of the stalest of the three role sensors' last poses (None: never)."""
        a, b, c = self._head.good_t, self._left.good_t, self._right.good_t
        if a is None or b is None or c is None:
            return None
        return a if a <= b and a <= c else (b if b <= c else c)

    def _output(self) -> MappingOutput:
        cfg = self.config
        f = self.frame
        e1, e2, e3, n = f.e1, f.e2, f.e3, f.n
        eye_distance, hand_scale, depth = self._hand_values()
        yaw, pitch, _ = self._hands
        rot = rotation_from_angles(yaw, pitch)
        obj = self.object
        cache = self._obj_cache
        if cache is None or cache[0] is not obj.rotation or cache[1] is not obj.translation:
            cache = (obj.rotation, obj.translation, _readonly(obj.rotation.copy()),
                     _readonly(obj.translation.copy()))
            self._obj_cache = cache
        scale = hand_scale * obj.scale
        head = self._head
        if head.good_t is None:
            hp = cfg.home_m
            hq = (1.0, 0.0, 0.0, 0.0)
        else:
            hp, hq = head.pos, head.quat
        # eyes: the midpoint (offset in the sensor frame, turned into the room) -+ half the IPD
        # along the sensor's x axis, the first column of the head's rotation
        w, x, y, z = hq
        half = self._half_ipd
        ax = half * (1.0 - 2.0 * (y * y + z * z))
        ay = half * 2.0 * (x * y + w * z)
        az = half * 2.0 * (x * z - w * y)
        cx, cy, cz = hp
        if self._eye_offset is not None:
            dx, dy, dz = _rotate(hq, self._eye_offset)
            cx, cy, cz = cx + dx, cy + dy, cz + dz
        # one allocation for every per-sample array; the fields are views into it
        buf = np.array((*e1, *e2, *e3, *n, *rot, *hp, *hq, cx - ax, cy - ay, cz - az,
                        cx + ax, cy + ay, cz + az))
        view = View4(frame=buf[0:16].reshape(4, 4), mode=self.mode, eye_distance=eye_distance,
                     slice_depth=depth, rotation3=buf[16:25].reshape(3, 3), scale=scale)
        now = self._time
        oldest = self._oldest_pose_time()
        lost = oldest is None or now - oldest > cfg.hold_s
        # positional (our own type, fields in declaration order): measurably cheaper per sample
        out = MappingOutput(
            view, self._sequence, now, cache[2], cache[3], self.object_name, self.draw_mode,
            self.lighting, "lost" if lost else "ok", self.frozen, buf[25:28], buf[28:32],
            buf[32:35], buf[35:38], self.stats.rejected, self.occlusion)
        return out
