"""Garbage never takes the mapping down: only the documented errors, and a sane view after."""

import json
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from server.mapping import Command, CommandError, Mapper, MappingConfig, orthonormality_error
from server.mapping.jsonl import SampleFormatError, sample_from_dict, sample_from_line
from server.tracking.sample import Sample, SensorPose

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=12)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from(
    [0.0, 1.0, -1.0, 1e300, -1e300, 5e-324])


@FAST
@given(st.dictionaries(st.sampled_from(["kind", "plane", "axis", "amount", "value", "x"]),
                       json_values | st.sampled_from(["rotate", "scale", "xy", "w", "toggle"]),
                       max_size=5))
def test_control_messages_give_a_control_or_a_control_error(message):
    try:
        control = Command.from_message(message)
    except CommandError:
        return
    mapper = Mapper()
    mapper.apply(control)
    out = mapper.output()
    assert np.all(np.isfinite(out.object_rotation)) and math.isfinite(out.view.scale)


@FAST
@given(json_values | st.dictionaries(st.sampled_from(["seq", "t", "lost", "sensors"]),
                                     json_values, max_size=4))
def test_sample_objects_give_a_sample_or_a_format_error(obj):
    try:
        sample_from_dict(obj)
    except SampleFormatError:
        pass
    try:
        sample_from_line(json.dumps(obj))
    except SampleFormatError:
        pass


def test_deeply_nested_or_huge_lines_are_format_errors():
    for line in ("[" * 100000 + "]" * 100000, '{"seq": 1, "t": 1' + "0" * 400 + ', "sensors": []}'):
        try:
            sample_from_line(line)
        except SampleFormatError:
            continue
        raise AssertionError("accepted garbage")


poses = st.builds(
    SensorPose,
    address=st.sampled_from([1, 2, 3, 4, 5]),
    position_m=st.lists(floats, min_size=3, max_size=3).map(np.array),
    quaternion_wxyz=st.lists(floats, min_size=4, max_size=4).map(np.array),
    buttons=st.integers(0, 255))


@FAST
@given(st.lists(st.tuples(st.floats(-1.0, 1.0), st.lists(poses, max_size=5)), max_size=30))
def test_any_poses_leave_an_orthonormal_frame_and_finite_values(steps):
    mapper = Mapper(MappingConfig(hold_s=0.05, ease_s=0.1))
    t = 0.0
    for k, (dt, sensors) in enumerate(steps):
        t += dt * 0.05
        out = mapper.update(Sample(t, t, k, 0, tuple(sensors)))
        assert orthonormality_error(out.view.frame) < 1e-12
        for value in (out.view.eye_distance, out.view.slice_depth, out.view.scale):
            assert math.isfinite(value)
        assert np.all(np.isfinite(out.view.rotation3))
        assert np.all(np.isfinite(out.eye_left_m)) and np.all(np.isfinite(out.head_position_m))
