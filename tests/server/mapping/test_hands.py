"""The hands (Murata Tables 1-3): hand line to rotation3, hand distance to eye distance, scale
or slice depth, buttons to mode and freeze."""

import math

import numpy as np
import pytest

from server.mapping import DistanceMap, Mapper, MappingConfig, radial_frame
from tests.server.mapping.paths import LEFT, RIGHT, Walker, line

CENTRE = (0.0, 1.2, -0.3)
R = 3.0 / math.pi


def hands(direction, distance=0.5, centre=CENTRE):
    """Left and right hand positions on a line through `centre` along `direction`."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d) * distance / 2
    c = np.asarray(centre)
    return {"left": tuple(c - d), "right": tuple(c + d)}


def yaw_pitch_direction(yaw, pitch):
    return (math.cos(yaw) * math.cos(pitch), math.sin(pitch), -math.sin(yaw) * math.cos(pitch))


def r_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def r_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_distance_map_dead_zone_ramps_and_clamps():
    dm = DistanceMap(at_low=8.0, neutral=4.0, at_high=2.5)  # 0.15 | 0.45..0.55 | 1.2
    for d in (0.46, 0.5, 0.549):
        assert dm(d) == 4.0
    assert dm(0.0) == dm(0.15) == 8.0
    assert dm(5.0) == dm(1.2) == 2.5
    assert dm(0.3) == pytest.approx(6.0)  # halfway down the lower ramp
    assert dm(0.875) == pytest.approx(3.25)  # halfway up the upper ramp
    ds = np.linspace(0, 2, 20001)
    values = np.array([dm(d) for d in ds])
    assert np.all(np.diff(values) <= 1e-12)  # monotonic
    assert np.max(np.abs(np.diff(values))) < 0.01  # continuous: no step at the zone's edges


def test_distance_map_rejects_inconsistent_ranges():
    with pytest.raises(ValueError, match="dead_zone"):
        DistanceMap(at_low=0, neutral=1, at_high=2, low_m=0.5, neutral_m=0.5)
    with pytest.raises(ValueError, match="high"):
        DistanceMap(at_low=0, neutral=1, at_high=2, high_m=0.5)


@pytest.mark.parametrize("distance", [0.1, 0.3, 0.5, 0.8, 1.5])
def test_hand_distance_sets_eye_distance_scale_or_depth_by_mode(distance):
    cfg = MappingConfig()
    out = Walker(Mapper(cfg)).step(**hands((1, 0, 0), distance))
    assert out.view.eye_distance == pytest.approx(cfg.eye_distance(distance))
    assert out.view.scale == 1.0 and out.view.slice_depth == 0.0
    out = Walker(Mapper(MappingConfig(projection_hands="scale"))).step(**hands((1, 0, 0), distance))
    assert out.view.scale == pytest.approx(cfg.scale(distance))
    assert out.view.eye_distance == cfg.eye_distance.neutral
    out = Walker(Mapper(MappingConfig(mode="slice"))).step(**hands((1, 0, 0), distance))
    assert out.view.mode == "slice"
    assert out.view.slice_depth == pytest.approx(cfg.slice_depth(distance))
    assert out.view.eye_distance == cfg.eye_distance.neutral and out.view.scale == 1.0


def test_slice_depth_range_and_dead_zone_are_configurable():
    depth = DistanceMap(at_low=-0.5, neutral=0.1, at_high=0.7, low_m=0.2, neutral_m=0.6,
                        high_m=1.0, dead_zone_m=0.1)
    mapper = Mapper(MappingConfig(mode="slice", slice_depth=depth, max_speed_mps=None))
    walker = Walker(mapper)
    assert walker.step(**hands((1, 0, 0), 0.65)).view.slice_depth == 0.1  # inside the zone
    assert walker.step(**hands((1, 0, 0), 1.3)).view.slice_depth == 0.7
    assert walker.step(**hands((1, 0, 0), 0.1)).view.slice_depth == -0.5
    assert walker.step(**hands((1, 0, 0), 0.85)).view.slice_depth == pytest.approx(0.4)


def test_neutral_hands_give_the_identity_view_of_the_object():
    out = Walker(Mapper()).step()
    assert np.allclose(out.view.rotation3, np.eye(3))
    assert out.view.eye_distance == 4.0 and out.view.scale == 1.0


@pytest.mark.parametrize(("yaw", "pitch"), [(0.4, 0.0), (-1.2, 0.0), (2.9, 0.0), (0.0, 0.5),
                                            (0.0, -0.9), (1.0, 0.6), (-2.5, -0.3)])
def test_hand_line_direction_sets_rotation3(yaw, pitch):
    direction = yaw_pitch_direction(yaw, pitch)
    rot = Walker(Mapper()).step(**hands(direction, 0.6)).view.rotation3
    assert np.allclose(rot, r_y(yaw) @ r_z(pitch), atol=1e-12)
    assert np.allclose(rot @ (1, 0, 0), direction, atol=1e-12)  # +x turned onto the hand line
    assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(rot) == pytest.approx(1)


def test_turning_round_on_the_spot_turns_the_object_smoothly():
    walker = Walker(Mapper())
    yaws = np.linspace(0, 2 * math.pi, 721)
    rots = [walker.step(**hands(yaw_pitch_direction(y, 0.1))).view.rotation3.copy() for y in yaws]
    steps = [np.linalg.norm(b - a) for a, b in zip(rots, rots[1:], strict=False)]
    assert max(steps) < 2 * (yaws[1] - yaws[0]) * (1 + 1e-9)
    assert np.allclose(rots[360], r_y(math.pi) @ r_z(0.1), atol=1e-12)


def test_vertical_hands_keep_the_last_yaw_and_hands_together_keep_the_direction():
    walker = Walker(Mapper())
    walker.step(**hands(yaw_pitch_direction(0.7, 0.2)))
    up = walker.step(**hands((1e-3, 1.0, -1e-3))).view.rotation3
    pitch = math.atan2(1.0, math.hypot(1e-3, 1e-3))
    assert np.allclose(up, r_y(0.7) @ r_z(pitch), atol=1e-12)
    before = walker.step(**hands(yaw_pitch_direction(-0.4, 0.3))).view.rotation3
    together = walker.step(**hands(yaw_pitch_direction(2.0, -1.0), 0.01)).view.rotation3
    assert np.allclose(together, before)


def test_mode_button_toggles_on_each_press_only():
    walker = Walker(Mapper())
    assert walker.step().view.mode == "projection"
    modes = [walker.step(buttons=1).view.mode for _ in range(5)]  # held down
    assert modes == ["slice"] * 5
    assert walker.step(buttons=0).view.mode == "slice"
    assert walker.step(buttons=1).view.mode == "projection"


def test_only_the_right_hands_buttons_switch_mode_and_freeze_by_default():
    walker = Walker(Mapper())
    walker.step()
    for other in ({"left_buttons": 1}, {"head_buttons": 1}, {"left_buttons": 2},
                  {"head_buttons": 2}, {"left_buttons": 3, "head_buttons": 3}):
        out = walker.step(**other)
        assert out.view.mode == "projection" and not out.frozen, other
        walker.step()
    assert walker.step(buttons=1).view.mode == "slice"  # the right hand's button 1
    walker.step()
    assert walker.step(buttons=2).frozen  # the right hand's button 2
    # the left hand's button held while the right one is pressed: still one toggle
    walker.step(buttons=2)
    walker.step()
    assert walker.step(buttons=1, left_buttons=1).view.mode == "projection"


def test_the_button_sensors_and_masks_are_configurable():
    walker = Walker(Mapper(MappingConfig(mode_button_sensor="left", freeze_button_sensor="head",
                                         mode_button_mask=0x04)))
    walker.step()
    assert walker.step(buttons=4).view.mode == "projection"  # the right hand: not configured
    walker.step()
    assert walker.step(left_buttons=1).view.mode == "projection"  # not the configured bit
    walker.step()
    assert walker.step(left_buttons=4).view.mode == "slice"
    assert walker.step(head_buttons=2).frozen
    # "any" is every sensor's buttons (the behaviour before the switches had a sensor)
    walker = Walker(Mapper(MappingConfig(mode_button_sensor="any")))
    walker.step()
    assert walker.step(head_buttons=1).view.mode == "slice"
    for bad in ({"mode_button_sensor": "wand"}, {"freeze_button_sensor": -1},
                {"mode_button_sensor": True}, {"mode_button_mask": -1},
                {"freeze_button_mask": 1.0}):
        key = next(iter(bad))
        with pytest.raises(ValueError, match=key):
            MappingConfig(**bad)
    assert MappingConfig.from_dict({"mode_button_sensor": 5}).mode_button_sensor == 5


def test_freeze_button_holds_the_view_and_release_eases_back():
    cfg = MappingConfig(ease_s=0.5)
    mapper = Mapper(cfg)
    walker = Walker(mapper)
    walker.path(line((0, 0, 0), (0.4, 0, 0), 40))
    frozen = walker.step((0.4, 0, 0), buttons=2)
    assert frozen.frozen
    walker.step((0.4, 0, 0), buttons=0)
    held = walker.path(line((0.4, 0, 0), (0.4, 0, 0.8), 80), **hands((0, 0, 1), 1.0))
    for f in held:
        assert np.array_equal(f, frozen.view.frame)
    assert walker.out.view.eye_distance == frozen.view.eye_distance
    assert np.array_equal(walker.out.view.rotation3, frozen.view.rotation3)
    # press again: unfrozen, and the view eases from where it was frozen to where the user is
    live = {"displacement": (0.4, 0, 0.8), **hands((0, 0, 1), 1.0)}
    first = walker.step(buttons=2, **live)
    assert not first.frozen
    assert np.linalg.norm(first.view.frame - frozen.view.frame) < 0.02
    frames = [walker.step(**live).view.frame.copy() for _ in range(int(0.5 * 80) + 2)]
    jumps = [np.linalg.norm(b - a) for a, b in zip(frames, frames[1:], strict=False)]
    assert max(jumps) < 0.05
    assert np.allclose(walker.out.view.eye_distance, cfg.eye_distance(1.0))
    assert np.allclose(walker.out.view.rotation3 @ (1, 0, 0), (0, 0, 1), atol=1e-12)
    # and the frame is the one the path it eased along gives: its n is the live head's point
    assert np.allclose(walker.out.view.frame[3], radial_frame(0.4, 0, 0.8, R)[3], atol=1e-12)


def test_default_hands_are_the_neutral_pose_of_the_paths_module():
    # guards the other tests' assumption: LEFT to RIGHT is 0.5 m along +x
    assert np.allclose(np.subtract(RIGHT, LEFT), (0.5, 0, 0))
