"""Robustness: bad poses rejected and counted, lost sensors held then eased, filtering."""

import math

import numpy as np
import pytest

from server.mapping import (
    FULL_SCALE_M,
    Mapper,
    MappingConfig,
    OneEuroConfig,
    PositionFilter,
    radial_frame,
)
from server.tracking.sample import Sample, SensorPose
from tests.server.mapping.paths import DT, HOME, Walker, arc, at_home, line, pose, sample

R = 3.0 / math.pi
TX = MappingConfig().transmitter_m  # the tracking client's default transmitter position


def walked_out(mapper=None, to=(0.5, 0.0, 0.3)):
    walker = Walker(mapper or Mapper())
    walker.path(line((0, 0, 0), to, 40))
    return walker


@pytest.mark.parametrize(("head", "quaternion", "counter"), [
    ((math.nan, 1.6, 0.0), (1, 0, 0, 0), "rejected_nonfinite"),
    ((0.0, math.inf, 0.0), (1, 0, 0, 0), "rejected_nonfinite"),
    ((0.0, 1.6, 0.0), (math.nan, 0, 0, 0), "rejected_nonfinite"),
    ((0.0, 1.6, 0.0), (0, 0, 0, 0), "rejected_quaternion"),
    ((0.0, 1.6, 0.0), (2, 0, 0, 0), "rejected_quaternion"),
    ((TX[0], TX[1], TX[2] - FULL_SCALE_M - 0.01), (1, 0, 0, 0), "rejected_range"),
])
def test_bad_head_pose_is_rejected_counted_and_the_view_holds(head, quaternion, counter):
    walker = walked_out()
    before = walker.out
    mapper = walker.mapper
    out = mapper.update(sample(walker.t, head=head, head_q=quaternion))
    assert getattr(mapper.stats, counter) == 1 and mapper.stats.rejected == 1
    assert out.rejected == 1
    assert np.array_equal(out.view.frame, before.view.frame)
    assert np.array_equal(out.head_position_m, before.head_position_m)
    assert out.tracking == "ok"


def test_pose_just_inside_full_scale_is_accepted():
    mapper = Mapper(MappingConfig(max_speed_mps=None))
    inside = (TX[0], TX[1] + 0.6 * FULL_SCALE_M, TX[2] - 0.8 * FULL_SCALE_M + 0.01)
    out = mapper.update(sample(0.0, head=inside))
    assert mapper.stats.rejected == 0
    assert np.allclose(out.head_position_m, inside)
    assert TX == (0.0, 1.5, -1.0)


def test_malformed_pose_arrays_are_rejected_not_raised():
    mapper = Mapper()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    bad = [pose(2, (0.0, 1.6)), SensorPose(3, np.array(["a", "b", "c"]), q),
           pose(4, (0.0, 1.2, 0.0), (1, 0, 0))]
    out = mapper.update(Sample(0.0, 0.0, 0, 0, tuple(bad)))
    assert mapper.stats.rejected == 3 and out.rejected == 3
    assert np.array_equal(out.view.frame, np.eye(4))


def test_bad_hand_pose_keeps_the_hand_values():
    walker = walked_out()
    walker.step((0.5, 0, 0.3), right=(0.6, 1.2, -0.3))
    before = walker.out.view.eye_distance
    out = walker.step((0.5, 0, 0.3), right=(math.nan, 1.2, -0.3))
    assert out.view.eye_distance == before and out.rejected == 1


def test_a_one_sample_glitch_is_rejected_and_a_real_relocation_is_taken():
    walker = walked_out()
    before = walker.out.view.frame.copy()
    out = walker.step((-1.5, 0, 0.3))  # 2 m in 12.5 ms: a hemisphere flip, not a person
    assert walker.mapper.stats.rejected_jump == 1
    assert np.array_equal(out.view.frame, before)
    walker.step((0.5, 0, 0.3))
    assert walker.mapper.stats.rejected == 1
    # the same far place three times in a row: the sensor really is there now
    frames = [walker.step((-1.0, 0, 0.3)).view.frame.copy() for _ in range(3 + 90)]
    assert walker.mapper.stats.rejected_jump == 1 + 2  # the glitch, then two of the three
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) < 0.05  # eased there, not jumped
    assert np.allclose(frames[-1][3], radial_frame(-1.0, 0, 0.3, R)[3], atol=1e-12)


def test_lost_head_holds_then_eases_to_neutral_then_eases_back():
    cfg = MappingConfig(hold_s=0.5, ease_s=1.0)
    walker = walked_out(Mapper(cfg), to=(0.8, 0.0, -0.4))
    live = walker.out.view.frame.copy()
    # missing for just under the hold time: nothing moves, tracking still ok
    held = walker.hold(0.45, None)
    assert all(np.array_equal(o.view.frame, live) for o in held)
    assert all(o.tracking == "ok" for o in held)
    # then it eases to the identity frame at home, continuously
    easing = walker.hold(1.2, None)
    assert easing[-1].tracking == "lost"
    frames = [live] + [o.view.frame.copy() for o in easing]
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) < 0.05
    assert np.array_equal(easing[-1].view.frame, np.eye(4))
    assert walker.mapper.stats.losses == 1
    # back: eases to the live view over ease_s; a straight path from home gives the radial frame
    back = walker.hold(1.1, (0.8, 0.0, -0.4))
    assert back[0].tracking == "ok"
    frames = [np.eye(4)] + [o.view.frame.copy() for o in back]
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) < 0.05
    assert np.allclose(back[-1].view.frame, radial_frame(0.8, 0.0, -0.4, R), atol=1e-12)


def test_easing_to_neutral_unwinds_the_holonomy_of_the_path_walked():
    walker = Walker(Mapper(MappingConfig(hold_s=0.2, ease_s=0.5)))
    a = 0.9
    walker.path(line((0, 0, 0), (a, 0, 0), 60))
    walker.path(arc(a, 0, 1.5, 120))  # not radial: the frame now differs from the radial one
    end = (a * math.cos(1.5), 0.0, a * math.sin(1.5))
    assert not np.allclose(walker.out.view.frame, radial_frame(*end, R), atol=1e-3)
    outs = walker.hold(0.8, None)
    frames = [o.view.frame for o in outs]
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) < 0.1
    assert max(np.abs(f @ f.T - np.eye(4)).max() for f in frames) < 1e-12
    assert np.array_equal(frames[-1], np.eye(4))


@pytest.mark.parametrize("degrees", [170, -170])
def test_lost_hands_ease_their_values_to_neutral(degrees):
    cfg = MappingConfig(hold_s=0.2, ease_s=0.5)
    walker = Walker(Mapper(cfg))
    yaw = math.radians(degrees)
    d = np.array([math.cos(yaw), 0.0, -math.sin(yaw)]) * 0.4
    c = np.array((0.0, 1.2, -0.3))
    walker.hold(0.1, left=tuple(c - d), right=tuple(c + d))
    assert walker.out.view.eye_distance == pytest.approx(cfg.eye_distance(0.8))
    outs = walker.hold(0.8, left=None, right=None)
    angles = [math.degrees(math.atan2(-o.view.rotation3[2, 0], o.view.rotation3[0, 0]))
              for o in outs]
    assert angles[0] == pytest.approx(degrees)
    sense = -1 if degrees > 0 else 1  # straight back to 0, never round through 180
    assert all(sense * (b - a) >= -1e-9 for a, b in zip(angles, angles[1:], strict=False))
    assert np.allclose(outs[-1].view.rotation3, np.eye(3), atol=1e-12)
    assert outs[-1].view.eye_distance == cfg.eye_distance.neutral
    assert outs[-1].tracking == "lost"


def test_filter_is_off_by_default_and_passes_poses_unchanged():
    walker = Walker(Mapper())
    out = walker.step((0.1234567, 0.01, -0.3))
    assert np.array_equal(out.head_position_m, at_home((0.1234567, 0.01, -0.3)))


def test_one_euro_cuts_jitter_of_a_still_sensor_and_follows_a_move():
    rng = np.random.default_rng(3)
    f = PositionFilter(OneEuroConfig(enabled=True, min_cutoff_hz=1.0, beta=0.5))
    noise = rng.normal(scale=1e-3, size=(4000, 3))
    out = np.array([f.update(k * DT, *(np.array(HOME) + noise[k])) for k in range(4000)])
    residual = out[400:] - HOME
    assert residual.std() < 0.3e-3  # 1 mm of noise to well under a third of it
    # a step of 20 cm: reached within half a second (the speed raises the cutoff)
    t0 = 4000 * DT
    moved = [f.update(t0 + k * DT, HOME[0] + 0.2, HOME[1], HOME[2]) for k in range(1, 41)]
    assert abs(moved[-1][0] - (HOME[0] + 0.2)) < 0.01


def test_prediction_leads_a_constant_velocity_by_the_lead_time():
    f = PositionFilter(OneEuroConfig(enabled=False), lead_s=0.05)
    v = np.array([0.5, 0.0, -0.2])
    for k in range(400):
        t = k * DT
        got = f.update(t, *(np.array(HOME) + v * t))
    assert np.allclose(got, np.array(HOME) + v * (t + 0.05), atol=1e-9)
    assert np.allclose(f.velocity, v, atol=1e-9)


def test_filter_restarts_after_a_gap_or_time_going_backwards():
    f = PositionFilter(OneEuroConfig(enabled=True))
    f.update(0.0, 0.0, 0.0, 0.0)
    f.update(DT, 0.0, 0.0, 0.0)
    assert f.update(5.0, 1.0, 2.0, 3.0) == (1.0, 2.0, 3.0)
    assert f.update(4.0, -1.0, 0.0, 0.0) == (-1.0, 0.0, 0.0)


def test_eyes_follow_the_head_orientation():
    mapper = Mapper(MappingConfig(ipd_m=0.06))
    turn = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # 90 degrees about +y
    out = mapper.update(sample(0.0, head=HOME, head_q=turn))
    assert np.allclose(out.eye_left_m, np.add(HOME, (0, 0, 0.03)), atol=1e-15)
    assert np.allclose(out.eye_right_m, np.add(HOME, (0, 0, -0.03)), atol=1e-15)
    assert np.allclose(out.head_quaternion_wxyz, turn)


@pytest.mark.parametrize(("options", "words"), [
    ({"radius_m": 0.0}, "radius_m"),
    ({"head": 3}, "three different"),
    ({"mode": "sideways"}, "mode"),
    ({"home_m": (0.0, math.nan, 0.0)}, "home_m"),
    ({"hold_s": -1.0}, "hold_s"),
])
def test_bad_configuration_says_what_is_wrong(options, words):
    with pytest.raises(ValueError, match=words):
        MappingConfig(**options)
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroConfig(min_cutoff_hz=0.0)


def test_configuration_from_plain_data_round_trips_and_names_unknown_keys():
    cfg = MappingConfig(radius_m=1.2, home_m=(0.1, 1.5, -0.2), filter=OneEuroConfig(enabled=True))
    assert MappingConfig.from_dict(cfg.to_dict()) == cfg
    got = MappingConfig.from_dict({"radius_m": 2.0, "home_m": [0, 1.7, 0],
                                   "slice_depth": {"at_low": -1.0, "at_high": 1.0}})
    assert got.radius_m == 2.0 and got.home_m == (0, 1.7, 0)
    assert got.slice_depth(5.0) == 1.0 and got.slice_depth.neutral == 0.0
    with pytest.raises(ValueError, match="unknown key.*radius"):
        MappingConfig.from_dict({"radius": 2.0})
    with pytest.raises(ValueError, match="filter: unknown key.*cutoff"):
        MappingConfig.from_dict({"filter": {"cutoff": 2.0}})
    with pytest.raises(ValueError, match="mapping configuration"):
        MappingConfig.from_dict({"radius_m": "far"})


def test_a_wands_buttons_count_when_configured_and_repeated_addresses_do_not():
    wand = SensorPose(5, np.zeros(3), np.array([1.0, 0, 0, 0]), buttons=1)
    base = sample(0.0)
    with_wand = Sample(0.0, 0.0, 0, 0, (*base.sensors, wand))
    assert Mapper().update(with_wand).view.mode == "projection"  # the right hand's by default
    for sensor in (5, "any"):
        assert Mapper(MappingConfig(mode_button_sensor=sensor)).update(
            with_wand).view.mode == "slice"
    mapper = Mapper()
    twice = Sample(DT, DT, 1, 0, (pose(2, HOME), pose(2, (0.3, 1.6, 0.0))))
    out = mapper.update(twice)
    assert np.array_equal(out.head_position_m, HOME)  # the first record of the address wins
    assert mapper.stats.missing == 2  # both hands absent from that sample


def test_freezing_in_the_middle_of_an_ease_resumes_it_without_a_jump():
    from server.mapping import Command
    walker = walked_out(Mapper(MappingConfig(hold_s=0.2, ease_s=1.0)), to=(0.9, 0.0, 0.2))
    walker.path(arc(0.92, 0.2, 1.0, 40))  # some holonomy to unwind
    outs = walker.hold(0.7, None)  # lost: held 0.2 s, then half way to neutral
    walker.mapper.apply(Command("freeze", value="on"))
    frozen = walker.hold(0.5, None)
    assert all(np.array_equal(o.view.frame, outs[-1].view.frame) for o in frozen)
    walker.mapper.apply(Command("freeze", value="off"))
    rest = walker.hold(1.2, None)
    frames = [outs[-1].view.frame] + [o.view.frame for o in rest]
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) < 0.05
    assert np.array_equal(frames[-1], np.eye(4))


def test_feeding_the_same_sample_again_changes_nothing():
    # the server re-runs the last sample after a control while the tracker is silent
    mapper = Mapper(MappingConfig(filter=OneEuroConfig(enabled=True), lead_s=0.02))
    walker = Walker(mapper)
    walker.path(line((0, 0, 0), (0.3, 0, 0.1), 30))
    last = sample(walker.t - DT, head=at_home((0.3, 0, 0.1)), seq=walker.seq - 1)
    again = [mapper.update(last) for _ in range(3)]
    assert all(np.array_equal(o.view.frame, walker.out.view.frame) for o in again)
    assert all(np.array_equal(o.head_position_m, walker.out.head_position_m) for o in again)
    assert all(o.view.slice_depth == walker.out.view.slice_depth for o in again)
    assert mapper.stats.rejected == 0
