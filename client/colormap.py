"""Colour maps for scalars (hue by w, by slice depth, by field value) and their legend image.

A map is a range of the HSV hue wheel at full saturation and value, from the hue at the low
end of the scalar's range to the hue at its high end: "hue" runs blue (240 deg) to red (0 deg)
through cyan, green and yellow; "blue-yellow" runs blue to yellow (60 deg) through cyan and
green, never reaching red (Murata's Fig. 9: "blue into yellow as the value x changes").

The same map is evaluated on the GPU (`GLSL_HUE`, the range a uniform so that one compiled
program serves every map) and in numpy (`protocol.display.colormaps`, what a map name means),
which the legend, the tests and `hypercave export --color` use.
"""

from __future__ import annotations

import numpy as np

from protocol.display.colormaps import DEFAULT_MAP, HUE_DEGREES, hue_map, hue_range, scalar_t

__all__ = ["COLOR_MAPS", "DEFAULT_MAP", "GLSL_HUE", "HUE_HIGH", "HUE_LOW", "hue_map", "hue_range",
           "legend_bar", "scalar_t"]

#: The maps by protocol name (hue in degrees at the low and high ends): the protocol's own.
COLOR_MAPS = HUE_DEGREES
# The default map's ends, for callers that predate named maps.
HUE_LOW, HUE_HIGH = COLOR_MAPS[DEFAULT_MAP]

GLSL_HUE = """
uniform vec2 hue_degrees;   // hue at t = 0 and at t = 1: the object's colour map
vec3 hue_map(float t) {
    float h = mix(hue_degrees.x, hue_degrees.y, clamp(t, 0.0, 1.0)) / 60.0;
    return clamp(abs(mod(h + vec3(0.0, 4.0, 2.0), 6.0) - 3.0) - 1.0, 0.0, 1.0);
}
"""


def legend_bar(height: int, width: int, color_map: str = DEFAULT_MAP) -> np.ndarray:
    """An RGBA uint8 image (height, width, 4) of a map, high values at the top."""
    t = np.linspace(1.0, 0.0, height)
    rgb = hue_map(t, color_map)[:, None, :].repeat(width, axis=1)
    rgba = np.concatenate([rgb, np.ones((height, width, 1))], axis=2)
    return (rgba * 255 + 0.5).astype(np.uint8)
