"""Optional controls (keyboard and mouse via the screens): commands that compose with the view."""

import math

import numpy as np
import pytest

from client.controls import ControlState
from protocol.display import LIGHTING_MODES, decode, encode
from protocol.display import Control as DisplayControl
from server.mapping import (
    Command,
    CommandError,
    Mapper,
    MappingConfig,
    controls_from_display,
    plane_rotation,
)
from server.mapping.controls import AXES, LIGHTING, OBJECTS, PLANES
from tests.server.mapping.paths import Walker, line


def test_plane_rotation_turns_the_first_axis_toward_the_second():
    for plane in PLANES:
        m = plane_rotation(plane, 0.3)
        a, b = AXES.index(plane[0]), AXES.index(plane[1])
        e = np.eye(4)
        assert np.allclose(m @ e[a], math.cos(0.3) * e[a] + math.sin(0.3) * e[b])
        assert np.allclose(m @ m.T, np.eye(4)) and np.linalg.det(m) == pytest.approx(1.0)
        others = [k for k in range(4) if k not in (a, b)]
        for k in others:
            assert np.array_equal(m[:, k], np.eye(4)[k])


@pytest.mark.parametrize(("fields", "words"), [
    ({"kind": "spin"}, "kind"),
    ({"kind": "rotate", "plane": "xx", "amount": 1.0}, "plane"),
    ({"kind": "translate", "axis": "v", "amount": 1.0}, "axis"),
    ({"kind": "scale", "amount": 0.0}, "factor"),
    ({"kind": "rotate", "plane": "xy", "amount": math.nan}, "finite"),
    ({"kind": "mode", "value": "sideways"}, "mode"),
    ({"kind": "freeze", "value": "maybe"}, "freeze"),
    ({"kind": "object", "value": ""}, "object"),
])
def test_invalid_controls_name_what_is_wrong(fields, words):
    with pytest.raises(CommandError, match=words):
        Command(**fields)


def test_messages_round_trip_and_bad_types_are_refused():
    controls = [Command("rotate", plane="zw", amount=0.1), Command("translate", axis="w",
                amount=-0.5), Command("scale", amount=1.1), Command("set_scale", amount=2.0),
                Command("mode", value="slice"), Command("draw", value="wireframe"),
                Command("object", value="3-sphere"), Command("freeze", value="toggle"),
                Command("lighting", value="specular"), Command("reset")]
    for c in controls:
        assert Command.from_message(c.to_message()) == c
    assert Command.from_message({"kind": "reset", "extra": 1}) == Command("reset")
    with pytest.raises(CommandError, match="amount"):
        Command.from_message({"kind": "scale", "amount": "2"})
    with pytest.raises(CommandError, match="kind"):
        Command.from_message({"plane": "xy"})
    with pytest.raises(CommandError, match="map"):
        Command.from_message(["rotate"])
    assert Command("draw", value="solid").value == "polygon"


def test_rotations_compose_in_the_scene_frame():
    mapper = Mapper()
    mapper.apply(Command("rotate", plane="xw", amount=0.2))
    mapper.apply(Command("rotate", plane="xw", amount=0.3))
    out = mapper.output()
    assert np.allclose(out.object_rotation, plane_rotation("xw", 0.5), atol=1e-15)
    mapper.apply(Command("rotate", plane="yz", amount=0.4))
    expected = plane_rotation("yz", 0.4) @ plane_rotation("xw", 0.5)
    assert np.allclose(mapper.output().object_rotation, expected, atol=1e-15)
    for _ in range(10_000):  # a key held for a long time: still a rotation
        mapper.apply(Command("rotate", plane="zw", amount=0.0123))
    rot = mapper.output().object_rotation
    assert np.allclose(rot @ rot.T, np.eye(4), atol=1e-14)


def test_translation_scale_and_affine():
    mapper = Mapper()
    for axis, amount in (("x", 0.1), ("w", -0.4), ("x", 0.2)):
        mapper.apply(Command("translate", axis=axis, amount=amount))
    mapper.apply(Command("rotate", plane="xy", amount=math.pi / 2))
    out = mapper.output()
    assert np.allclose(out.object_translation, (0.3, 0, 0, -0.4))
    # the point (1, 0, 0, 0) of the object: turned to y about the object's origin, then moved
    assert np.allclose(out.object_affine @ (1, 0, 0, 0, 1), (0.3, 1, 0, -0.4, 1), atol=1e-15)
    mapper.apply(Command("scale", amount=2.0))
    mapper.apply(Command("scale", amount=1.5))
    assert mapper.output().view.scale == pytest.approx(3.0)
    mapper.apply(Command("set_scale", amount=0.5))
    assert mapper.output().view.scale == pytest.approx(0.5)
    mapper.apply(Command("reset"))
    out = mapper.output()
    assert np.array_equal(out.object_rotation, np.eye(4)) and out.view.scale == 1.0
    assert not out.object_rotation.flags.writeable


def test_controls_compose_with_the_tracked_view():
    mapper = Mapper()
    walker = Walker(mapper)
    walker.path(line((0, 0, 0), (0.5, 0, 0.2), 30))
    tracked = walker.out.view.frame.copy()
    mapper.apply(Command("rotate", plane="xw", amount=0.7))
    mapper.apply(Command("scale", amount=2.0))
    out = mapper.output()
    assert np.array_equal(out.view.frame, tracked)  # the 4D view is the body's
    assert out.view.scale == pytest.approx(2.0)
    out = walker.step((0.6, 0, 0.2), left=(-0.4, 1.2, -0.3), right=(0.4, 1.2, -0.3))
    assert np.allclose(out.object_rotation, plane_rotation("xw", 0.7))  # the object's is kept
    assert out.view.scale == pytest.approx(2.0)  # hands set the eye distance, scale is the keys'
    assert not np.array_equal(out.view.frame, tracked)


def test_mode_draw_object_and_freeze_switches():
    mapper = Mapper()
    mapper.apply(Command("mode", value="toggle"))
    assert mapper.output().view.mode == "slice"
    mapper.apply(Command("mode", value="projection"))
    assert mapper.output().view.mode == "projection"
    mapper.apply(Command("draw", value="toggle"))
    assert mapper.output().draw_mode == "wireframe"
    mapper.apply(Command("object", value="next"))
    assert mapper.output().object_name == OBJECTS[1]
    mapper.apply(Command("object", value="previous"))
    mapper.apply(Command("object", value="previous"))
    assert mapper.output().object_name == OBJECTS[-1]  # wraps round
    mapper.apply(Command("object", value="file:my.off"))
    assert mapper.output().object_name == "file:my.off"
    mapper.apply(Command("freeze", value="on"))
    walker = Walker(mapper)
    assert np.array_equal(walker.step((0.5, 0, 0)).view.frame, np.eye(4))
    mapper.apply(Command("freeze", value="off"))
    assert not walker.step((0.5, 0, 0)).frozen


def test_display_protocol_control_messages():
    msg = DisplayControl(rotation6=np.array([0, 0.1, 0, 0, 0, -0.2]), translation=np.array(
        [0, 0, 0.05, 0]), scale=1.21, mode="slice", draw_mode="solid", object="next",
        lighting="shadows")
    controls = controls_from_display(msg)
    assert Command("rotate", plane="xz", amount=0.1) in controls
    assert Command("rotate", plane="zw", amount=-0.2) in controls
    assert Command("translate", axis="z", amount=0.05) in controls
    assert Command("set_scale", amount=1.21) in controls
    assert {c.kind for c in controls} == {"rotate", "translate", "set_scale", "mode", "draw",
                                          "object", "lighting"}
    mapper = Mapper()
    for c in controls:
        mapper.apply(c)
    out = mapper.output()
    assert (out.view.mode, out.draw_mode, out.object_name, out.lighting) == (
        "slice", "polygon", OBJECTS[1], "shadows")
    assert controls_from_display({"scale": 2.0}) == [Command("set_scale", amount=2.0)]
    assert controls_from_display(DisplayControl()) == []
    with pytest.raises(CommandError, match="rotation6"):
        controls_from_display({"rotation6": [0.1, 0.2]})


def _key_through_the_wire(mapper, state, key):
    """A screen's key press as the server sees it: encoded, decoded, turned into Controls."""
    msg = decode(encode(state.key(key)))
    for c in controls_from_display(msg):
        mapper.apply(c)
    return mapper.output()


def test_m_toggles_the_mode_the_server_holds_from_the_first_press():
    # serve --mode slice: the screen never saw the mode, its first M still switches
    mapper = Mapper(MappingConfig(mode="slice"))
    state = ControlState()
    assert _key_through_the_wire(mapper, state, "M").view.mode == "projection"
    assert _key_through_the_wire(mapper, state, "M").view.mode == "slice"
    # the right hand's button switches behind the screen's back: M goes on from there
    walker = Walker(mapper)
    walker.step()
    assert walker.step(buttons=1).view.mode == "projection"
    assert _key_through_the_wire(mapper, state, "M").view.mode == "slice"
    # two screens share one mode: each M flips it
    other = ControlState()
    assert _key_through_the_wire(mapper, other, "M").view.mode == "projection"
    assert _key_through_the_wire(mapper, state, "M").view.mode == "slice"


def test_every_lighting_of_the_l_key_reaches_the_output_unchanged():
    mapper = Mapper()
    state = ControlState()
    seen = [_key_through_the_wire(mapper, state, "L").lighting for _ in range(10)]
    # from the server's default (diffuse) on, round the list twice, in its order
    assert seen == ["specular", "shadows", "3d", "off", "diffuse"] * 2
    # a second screen's L goes on from what the server holds, not from a copy of its own
    assert _key_through_the_wire(mapper, ControlState(), "L").lighting == "specular"
    other = ControlState()
    mapper.apply(Command("draw", value="wireframe"))
    _key_through_the_wire(mapper, other, "P")
    assert mapper.output().draw_mode == "polygon"
    for name in (*LIGHTING_MODES, "a-newer-mode"):
        mapper.apply(Command("lighting", value=name))
        assert mapper.output().lighting == name
    assert LIGHTING == LIGHTING_MODES


def test_o_toggles_the_4d_occlusion_the_server_holds():
    mapper = Mapper()
    assert mapper.output().occlusion  # Hanson's w-buffer rule from the start
    state = ControlState()
    assert not _key_through_the_wire(mapper, state, "O").occlusion
    assert _key_through_the_wire(mapper, ControlState(), "O").occlusion  # a second screen
    mapper.apply(Command("occlusion", value="off"))
    assert not mapper.output().occlusion
    mapper.apply(Command("occlusion", value="off"))
    assert not mapper.output().occlusion  # off stays off
    mapper.apply(Command("occlusion", value="on"))
    assert mapper.output().occlusion
    with pytest.raises(CommandError, match="occlusion"):
        Command("occlusion", value="maybe")
