"""What a scene shows and how it trades detail for speed: `SceneConfig`, and the walls' light."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from server.fourd.lighting import LightingParams
from server.fourd.mesh import GeometryError

#: The walls' light when the server file sets none: Eq. 3 + 6 from above right of the visitor
#: and toward the 4D eye (the sheet a visitor sees), not from straight in front, so the shape
#: shows in the shading; I_0 0.8 so that diffuse and highlight together rarely wash out to
#: white, and a little ambient so the side turned away still shows its shape and hue.
SCREEN_LIGHT = LightingParams(light_dir=(1.0, 1.0, 0.0, 1.0), diffuse=0.8, ambient=0.1)


class SceneError(GeometryError):
    """The scene cannot show what was asked (unknown object, bad level-of-detail settings)."""


@dataclass
class SceneConfig:
    """What the scene shows and how it trades detail for speed."""

    object_name: str = "tesseract"
    params: dict[str, Any] = field(default_factory=dict)
    resolution: int | None = None  # fixed resolution; None: level of detail by on-screen error
    max_error_px: float = 0.5
    px_per_m: float = 1280 / 0.6  # pixels per metre of the largest wall (desk: 1280 px, 0.6 m)
    # Room metres per object unit at scale 1; None: each object is sized so that it reaches
    # `object_radius_m` from its centre in any view (see `parts.unit_m`).
    size_m: float | None = None
    object_radius_m: float = 0.136
    # The eye distance of the hands at rest, for the projection's largest extent.
    reference_eye_distance: float = 4.0
    center_m: tuple[float, float, float] = (0.0, 1.17, -0.6)  # where the object's origin sits
    max_cells: int = 400_000  # the bench capacity_lod's first table says what holds 80 Hz
    # the frame rate every display must keep: the level of detail coarsens until the slowest
    # display draws a frame inside 1 / display_hz (see `lod.FrameBudget`)
    display_hz: float = 80.0
    positions_dtype: str = "float32"  # or "float16" (see bench_frame_bytes for its error)
    light: LightingParams = SCREEN_LIGHT
    # The slice depths the hands sweep (low, high): a slice's hue is where its depth lies here.
    slice_depth_range: tuple[float, float] = (-1.0, 1.0)
    # "view": the light's direction/position are in the viewer's frame (x right, y up, z toward
    # the visitor at home, w toward the 4D eye), so it rides with the walker round the 4D sphere
    # and stays put as the hands turn the 3D image: the side the visitor sees stays lit;
    # "world": fixed in the object's space, as in Hanson & Heng's figures (walk to the
    # antipode and it is dark).
    light_frame: str = "view"
    hysteresis: float = 4.0
    # the level of detail aims this many times under the bound, and starts a finer mesh once
    # the error passes bound / sqrt(margin): a visitor stepping closer meets the finer mesh
    # before the bound (1: the coarsest mesh under the bound itself)
    lod_margin: float = 1.25

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_error_px) and self.max_error_px > 0):
            raise SceneError(f"max_error_px must be > 0, got {self.max_error_px}")
        if not (math.isfinite(self.lod_margin) and self.lod_margin >= 1):
            raise SceneError(f"lod_margin must be >= 1, got {self.lod_margin}")
        if self.light_frame not in ("view", "world"):
            raise SceneError(f"light_frame must be 'view' or 'world', got {self.light_frame!r}")
        if not (math.isfinite(self.px_per_m) and self.px_per_m > 0):
            raise SceneError(f"px_per_m must be > 0, got {self.px_per_m}")
        if self.size_m is not None and not (math.isfinite(self.size_m) and self.size_m > 0):
            raise SceneError(f"size_m must be > 0, got {self.size_m}")
        if not (math.isfinite(self.object_radius_m) and self.object_radius_m > 0):
            raise SceneError(f"object_radius_m must be > 0, got {self.object_radius_m}")
        if not (math.isfinite(self.display_hz) and self.display_hz > 0):
            raise SceneError(f"display_hz must be > 0, got {self.display_hz}")
        if self.positions_dtype not in ("float16", "float32"):
            raise SceneError(f"positions_dtype must be float16 or float32, got "
                             f"{self.positions_dtype!r}")
