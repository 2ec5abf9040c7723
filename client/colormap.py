"""Colour maps for scalars (hue by w, by slice depth, by field value) and their legend image.

The same map is evaluated on the GPU (GLSL in `client.renderer`) and here in numpy, which the
legend and the tests use; both are the HSV hue wheel from blue (low) to red (high) at full
saturation and value.
"""

from __future__ import annotations

import numpy as np

# Hue in degrees at t = 0 (low) and t = 1 (high): blue to red through cyan, green and yellow.
HUE_LOW, HUE_HIGH = 240.0, 0.0

GLSL_HUE = f"""
vec3 hue_map(float t) {{
    float h = mix({HUE_LOW:.1f}, {HUE_HIGH:.1f}, clamp(t, 0.0, 1.0)) / 60.0;
    vec3 k = clamp(abs(mod(h + vec3(0.0, 4.0, 2.0), 6.0) - 3.0) - 1.0, 0.0, 1.0);
    return k;
}}
"""


def hue_map(t: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] (shape (..., 3)) for normalised scalars t (clamped to [0, 1])."""
    t = np.clip(np.asarray(t, np.float64), 0.0, 1.0)
    h = (HUE_LOW + (HUE_HIGH - HUE_LOW) * t)[..., None] / 60.0
    return np.clip(np.abs(np.mod(h + np.array([0.0, 4.0, 2.0]), 6.0) - 3.0) - 1.0, 0.0, 1.0)


def legend_bar(height: int, width: int) -> np.ndarray:
    """An RGBA uint8 image (height, width, 4) of the map, high values at the top."""
    t = np.linspace(1.0, 0.0, height)
    rgb = hue_map(t)[:, None, :].repeat(width, axis=1)
    rgba = np.concatenate([rgb, np.ones((height, width, 1))], axis=2)
    return (rgba * 255 + 0.5).astype(np.uint8)
