"""What a `color_map` name means: a range of the HSV hue wheel, and a scalar's colour on it.

A map runs at full saturation and value from the hue at the low end of the scalar's range to
the hue at its high end: "hue" runs blue (240 deg) to red (0 deg) through cyan, green and
yellow; "blue-yellow" runs blue to yellow (60 deg) through cyan and green, never reaching red
(Murata's Fig. 9: "blue into yellow as the value x changes"). Screens evaluate it on the GPU
(`client.colormap.GLSL_HUE`); files written by `hypercave export --color` and the legends use
these numpy functions, so every picture of one value has one colour.
"""

from __future__ import annotations

import numpy as np

#: Hue in degrees at t = 0 (low) and t = 1 (high) of each map, by its protocol name.
HUE_DEGREES: dict[str, tuple[float, float]] = {
    "hue": (240.0, 0.0),
    "blue-yellow": (240.0, 60.0),
}
DEFAULT_MAP = "hue"


def hue_range(color_map: str) -> tuple[float, float]:
    """The (low, high) hues in degrees of a map; an unknown name gets the default map."""
    # A newer server may name a map this reader lacks: a hue cue of the wrong palette still
    # shows the ordering, which is better than refusing the object.
    return HUE_DEGREES.get(color_map, HUE_DEGREES[DEFAULT_MAP])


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
