"""Keys and mouse to control messages: six planes both senses, translation, toggles, scale."""

from __future__ import annotations

import numpy as np
import pytest

from client.controls import (
    DRAG_SCALE_DOUBLING_PX,
    HELP_LINES,
    LIGHTING,
    PLANES,
    ROTATION_KEYS,
    ROTATION_STEP,
    ControlState,
)
from protocol.display import LIGHTING_MODES, Control, decode, encode


def test_six_planes_in_both_senses_survive_the_wire():
    state = ControlState(token="t0k")
    seen = set()
    for key, (plane, sense) in ROTATION_KEYS.items():
        msg = decode(encode(state.key(key)))
        assert isinstance(msg, Control) and msg.token == "t0k"
        r = np.asarray(msg.rotation6)
        i = PLANES.index(plane)
        assert r[i] == sense * ROTATION_STEP and np.count_nonzero(r) == 1
        seen.add((plane, sense))
    assert seen == {(p, s) for p in PLANES for s in (1, -1)}


def test_translation_toggles_scale_and_local_actions():
    state = ControlState()
    t = np.asarray(state.key("HOME").translation)
    assert t[3] > 0 and np.count_nonzero(t) == 1
    assert state.key("M").mode == "toggle" and state.key("M").mode == "toggle"
    assert state.key("P").draw_mode == "toggle"  # the server steps the mode it holds
    assert state.key("N").object == "next"
    assert state.key("L").lighting == "next"
    up = state.wheel(2).scale
    assert abs(up - 1.21) < 1e-12 and abs(state.key("MINUS").scale - 1.1) < 1e-12
    assert state.key("F1") == "help" and state.key("ESCAPE") == "quit"
    assert state.key("C") == "legend" and state.key("Z") is None
    drag = np.asarray(state.drag(10, -5).rotation6)
    assert drag[PLANES.index("xz")] > 0 and drag[PLANES.index("yz")] < 0
    drag4 = np.asarray(state.drag(10, 0, four_d=True).rotation6)
    assert drag4[PLANES.index("xw")] > 0 and state.drag(0, 0) is None
    for msg in (state.key("UP"), state.wheel(-1), state.key("N")):
        encode(msg)  # every message is valid on the wire


def test_m_sends_a_toggle_the_server_applies_to_its_own_mode():
    # an absolute mode from the screen's own copy went stale after serve --mode slice or the
    # hand button; the toggle is valid on the wire and carries no copy
    msg = decode(encode(ControlState(token="t0k").key("M")))
    assert isinstance(msg, Control) and msg.mode == "toggle" and msg.token == "t0k"
    assert not hasattr(ControlState(), "mode")


def test_l_cycles_the_five_lighting_modes_in_order():
    assert LIGHTING == LIGHTING_MODES == ("off", "diffuse", "specular", "shadows", "3d")
    state = ControlState()
    assert decode(encode(state.key("L"))).lighting == "next"  # valid on the wire
    assert any("L lighting" in line and "3d" in line for line in HELP_LINES)


def test_shift_drag_scales_and_plain_drag_still_rotates():
    state = ControlState()
    up = decode(encode(state.drag(3, -DRAG_SCALE_DOUBLING_PX, shift=True)))
    assert up.scale == pytest.approx(2.0) and up.rotation6 is None
    down = state.drag(0, 2 * DRAG_SCALE_DOUBLING_PX, shift=True)
    assert down.scale == pytest.approx(0.5) and down.rotation6 is None
    assert state.drag(25, 0, shift=True) is None  # sideways: no scale, no rotation
    assert state.wheel(1).scale == pytest.approx(0.55)  # the wheel goes on from the drag's
    assert state.drag(0, -1e6, shift=True).scale == 1e3  # clamped like the server
    rot = state.drag(10, -5)
    assert rot.scale is None and np.asarray(rot.rotation6)[PLANES.index("xz")] > 0
    # Shift with the right button keeps the 4D turn (the scale is the left button's)
    rot4 = state.drag(10, 0, four_d=True, shift=True)
    assert rot4.scale is None and np.asarray(rot4.rotation6)[PLANES.index("xw")] > 0
    assert any("Shift+drag" in line for line in HELP_LINES)
