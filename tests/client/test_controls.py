"""Keys and mouse to control messages: six planes both senses, translation, toggles, scale."""

from __future__ import annotations

import numpy as np

from client.controls import PLANES, ROTATION_KEYS, ROTATION_STEP, ControlState
from protocol.display import Control, decode, encode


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
    assert state.key("M").mode == "slice" and state.key("M").mode == "projection"
    assert state.key("P").draw_mode == "wireframe" and state.key("P").draw_mode == "solid"
    assert state.key("N").object == "next"
    assert state.key("L").lighting == "specular"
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
