"""Keyboard and mouse to `control` messages (Murata Table 1): six rotation planes in both senses,
4D translation, projection / slice, polygon / wireframe, next object, scale (the wheel, `+` / `-`,
or Shift + drag: Table 1's "dragging the mouse"), lighting; and the help text.

Rotations and translations are sent as increments (radians, scene units); scale is sent as the
absolute value the client keeps, starting at 1; `M` sends "toggle", which the server applies to
the mode it holds. Keys are glfw key names (upper-case letters, "UP", "PAGE_UP", ...), so this
module needs no window to be tested.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.display import LIGHTING_MODES, ROTATION6_PLANES, Control

PLANES = ROTATION6_PLANES
ROTATION_KEYS = {
    "Q": ("xy", 1), "A": ("xy", -1),
    "W": ("xz", 1), "S": ("xz", -1),
    "E": ("xw", 1), "D": ("xw", -1),
    "R": ("yz", 1), "F": ("yz", -1),
    "T": ("yw", 1), "G": ("yw", -1),
    "Y": ("zw", 1), "H": ("zw", -1),
}
TRANSLATION_KEYS = {
    "RIGHT": (0, 1), "LEFT": (0, -1), "UP": (1, 1), "DOWN": (1, -1),
    "PAGE_UP": (2, 1), "PAGE_DOWN": (2, -1), "HOME": (3, 1), "END": (3, -1),
}
ROTATION_STEP = np.radians(5.0)
TRANSLATION_STEP = 0.05
SCALE_STEP = 1.1
DRAG_RADIANS_PER_PIXEL = 0.01
# Shift + drag: the scale doubles for every 200 pixels up (halves for 200 down): fine enough to
# set a size by hand, and a drag across a window (1000 px) still scales by 32.
DRAG_SCALE_DOUBLING_PX = 200.0
# What `L` steps through, in this order (the protocol's list, so both ends agree on it).
LIGHTING = LIGHTING_MODES

HELP_LINES = [
    "hypercave view: keys",
    "Q/A xy  W/S xz  E/D xw  R/F yz  T/G yw  Y/H zw   rotate (both senses)",
    "arrows x/y  PgUp/PgDn z  Home/End w                translate in 4D",
    "M projection/slice   P polygon/wireframe   N next object",
    "L lighting: off, diffuse, specular, shadows, 3d (in turn)   O 4D occlusion on/off",
    "+/- or wheel or Shift+drag up/down   scale",
    "drag: rotate xz/yz (right button: xw/yw)",
    "C legend   F1 or ? this help   Esc quit",
]


@dataclass
class ControlState:
    """What the client remembers: the scale its wheel and drags step.

    Not the mode, the drawing mode or the light: the server holds them (another screen, the
    hand button or `--mode` change them), so a copy here would go stale; `M`, `P`, `L` and `O`
    send "toggle" / "next" and the server steps what it holds.
    """

    token: str | None = None
    scale: float = 1.0

    def _msg(self, **fields) -> Control:
        return Control(token=self.token, **fields)

    def rotation(self, plane: str, angle: float) -> Control:
        """Rotate by `angle` radians in one of the six planes."""
        r = np.zeros(6)
        r[PLANES.index(plane)] = angle
        return self._msg(rotation6=r)

    def key(self, name: str) -> Control | str | None:
        """The control message for a key press, a local action name, or None."""
        if name in ROTATION_KEYS:
            plane, sense = ROTATION_KEYS[name]
            return self.rotation(plane, sense * ROTATION_STEP)
        if name in TRANSLATION_KEYS:
            axis, sense = TRANSLATION_KEYS[name]
            t = np.zeros(4)
            t[axis] = sense * TRANSLATION_STEP
            return self._msg(translation=t)
        if name == "M":
            return self._msg(mode="toggle")
        if name == "P":
            return self._msg(draw_mode="toggle")
        if name == "N":
            return self._msg(object="next")
        if name == "L":
            return self._msg(lighting="next")
        if name == "O":
            return self._msg(occlusion="toggle")
        if name in ("EQUAL", "KP_ADD"):
            return self.wheel(1.0)
        if name in ("MINUS", "KP_SUBTRACT"):
            return self.wheel(-1.0)
        if name in ("F1", "SLASH"):
            return "help"
        if name == "C":
            return "legend"
        if name == "ESCAPE":
            return "quit"
        return None

    def drag(self, dx: float, dy: float, four_d: bool = False,
             shift: bool = False) -> Control | None:
        """Mouse drag by (dx, dy) pixels: left button turns xz / yz, right button xw / yw;
        Shift + left button scales (up bigger, down smaller; sideways does nothing)."""
        if shift and not four_d:
            if dy == 0:
                return None
            # window y grows downward: dragging up (dy < 0) makes the object bigger; the
            # exponent is bounded so a wild jump of the cursor cannot overflow the float
            doublings = float(np.clip(-dy / DRAG_SCALE_DOUBLING_PX, -64.0, 64.0))
            return self._set_scale(self.scale * 2.0 ** doublings)
        if dx == 0 and dy == 0:
            return None
        r = np.zeros(6)
        r[PLANES.index("xw" if four_d else "xz")] = dx * DRAG_RADIANS_PER_PIXEL
        r[PLANES.index("yw" if four_d else "yz")] = dy * DRAG_RADIANS_PER_PIXEL
        return self._msg(rotation6=r)

    def wheel(self, notches: float) -> Control:
        """Scale up (positive notches) or down."""
        return self._set_scale(self.scale * SCALE_STEP ** notches)

    def _set_scale(self, scale: float) -> Control:
        # the server's SCALE_RANGE: beyond it the server would clamp and the two would differ
        self.scale = float(np.clip(scale, 1e-3, 1e3))
        return self._msg(scale=self.scale)
