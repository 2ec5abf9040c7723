"""The `control` message's mode and lighting values: the toggle, the five lighting names."""

from __future__ import annotations

import msgpack
import pytest

from protocol.display import LIGHTING_MODES, MODES, Control, DisplayProtocolError, decode, encode
from protocol.display.messages import CONTROL_MODES


def _wire(body: dict) -> bytes:
    return msgpack.packb({"type": "control", **body}, use_bin_type=True)


def test_a_mode_toggle_travels_and_a_bad_mode_is_refused_naming_the_field():
    assert CONTROL_MODES == (*MODES, "toggle")
    for mode in CONTROL_MODES:
        assert decode(encode(Control(mode=mode))).mode == mode
    with pytest.raises(DisplayProtocolError, match=r"control\.mode"):
        decode(_wire({"mode": "sideways"}))
    with pytest.raises(DisplayProtocolError, match=r"control\.mode"):
        decode(_wire({"mode": 1}))


def test_the_lighting_modes_are_the_five_of_the_l_key_in_order():
    assert LIGHTING_MODES == ("off", "diffuse", "specular", "shadows", "3d")
    for name in LIGHTING_MODES:
        assert decode(encode(Control(lighting=name))).lighting == name


def test_occlusion_switches_travel_and_anything_else_is_refused():
    for value in ("on", "off", "toggle"):
        assert decode(encode(Control(occlusion=value))).occlusion == value
    with pytest.raises(DisplayProtocolError, match=r"control\.occlusion"):
        decode(_wire({"occlusion": "sometimes"}))
