"""Colour maps for scalars (hue by w, by slice depth, by field value) and their legend image.

A map is a range of the HSV hue wheel at full saturation and value, from the hue at the low
end of the scalar's range to the hue at its high end: "hue" runs blue (240 deg) to red (0 deg)
through cyan, green and yellow; "blue-yellow" runs blue to yellow (60 deg) through cyan and
green, never reaching red (Murata's Fig. 9: "blue into yellow as the value x changes").

The same map is evaluated on the GPU (`GLSL_HUE`, the range a uniform so that one compiled
program serves every map) and here in numpy, which the legend and the tests use.
"""

from __future__ import annotations

import numpy as np

#: Hue in degrees at t = 0 (low) and t = 1 (high) of each map, by its protocol name.
COLOR_MAPS: dict[str, tuple[float, float]] = {
    "hue": (240.0, 0.0),
    "blue-yellow": (240.0, 60.0),
}
DEFAULT_MAP = "hue"
# The default map's ends, for callers that predate named maps.
HUE_LOW, HUE_HIGH = COLOR_MAPS[DEFAULT_MAP]

GLSL_HUE = """
uniform vec2 hue_degrees;   // hue at t = 0 and at t = 1: the object's colour map
vec3 hue_map(float t) {
    float h = mix(hue_degrees.x, hue_degrees.y, clamp(t, 0.0, 1.0)) / 60.0;
    return clamp(abs(mod(h + vec3(0.0, 4.0, 2.0), 6.0) - 3.0) - 1.0, 0.0, 1.0);
}
"""


def hue_range(color_map: str) -> tuple[float, float]:
    """The (low, high) hues in degrees of a map; an unknown name gets the default map."""
    # A newer server may name a map this client lacks: a hue cue of the wrong palette still
    # shows the ordering, which is better than refusing the object.
    return COLOR_MAPS.get(color_map, COLOR_MAPS[DEFAULT_MAP])


def scalar_t(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Scalars normalised to the map's t (0 at lo, 1 at hi; 0.5 everywhere when lo == hi)."""
    v = np.asarray(values, np.float64)
    span = hi - lo
    # A degenerate range (one constant value, no sweep) sits mid-map rather than at an end.
    return (v - lo) / span if span != 0 else np.full_like(v, 0.5)


def hue_map(t: np.ndarray, color_map: str = DEFAULT_MAP) -> np.ndarray:
    """RGB in [0, 1] (shape (..., 3)) of a map for normalised scalars t (clamped to [0, 1])."""
    low, high = hue_range(color_map)
    t = np.clip(np.asarray(t, np.float64), 0.0, 1.0)
    h = (low + (high - low) * t)[..., None] / 60.0
    return np.clip(np.abs(np.mod(h + np.array([0.0, 4.0, 2.0]), 6.0) - 3.0) - 1.0, 0.0, 1.0)


def legend_bar(height: int, width: int, color_map: str = DEFAULT_MAP) -> np.ndarray:
    """An RGBA uint8 image (height, width, 4) of a map, high values at the top."""
    t = np.linspace(1.0, 0.0, height)
    rgb = hue_map(t, color_map)[:, None, :].repeat(width, axis=1)
    rgba = np.concatenate([rgb, np.ones((height, width, 1))], axis=2)
    return (rgba * 255 + 0.5).astype(np.uint8)
