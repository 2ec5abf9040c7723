"""What the scene is told: the `[scene]` and `[light]` settings declared once, and SceneConfig.

`SceneSettings` holds the keys of a server file that reach the scene, each declared by its
field (`protocol.config.setting`: name, check, default, meaning). `ServerConfig` inherits them,
so the file reader, the documentation's table and `--scene`-style overrides all see the same
fields; `SceneConfig` inherits them too and adds what the server derives from the room (the
largest wall's pixels, where the object floats and how big), so `SceneConfig.from_settings`
carries a new setting to the scene with no list to extend.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import Any

from protocol.config import (
    Flag,
    FreeTable,
    Key,
    Number,
    Text,
    Vector,
    declared,
    problem,
    setting,
)
from server.fourd.lighting import LightingParams
from server.fourd.mesh import GeometryError


class SceneError(GeometryError):
    """The scene cannot show what was asked (unknown object, bad level-of-detail settings)."""


#: The walls' light when the server file sets none: Eq. 3 + 6 from above right of the visitor
#: and toward the 4D eye (the sheet a visitor sees), not from straight in front, so the shape
#: shows in the shading; I_0 0.8 so that diffuse and highlight together rarely wash out to
#: white, and a little ambient so the side turned away still shows its shape and hue.
SCREEN_LIGHT = LightingParams(light_dir=(1.0, 1.0, 0.0, 1.0), diffuse=0.8, ambient=0.1)

#: The `[light]` table's keys that are LightingParams (Hanson & Heng Eq. 3 and 6); a file's
#: values replace SCREEN_LIGHT's, key by key. Its `frame` key is SceneSettings.light_frame.
LIGHT_KEYS = (
    Key("direction", Vector(4, nonzero=True), SCREEN_LIGHT.light_dir,
        "toward the light (a light at infinity)", attr="light_dir"),
    Key("position", Vector(4), None, "a point light instead, where it is (wins over direction)",
        attr="light_pos"),
    Key("diffuse", Number(0.0), SCREEN_LIGHT.diffuse, "I_0, the diffuse intensity"),
    Key("specular", Number(0.0), SCREEN_LIGHT.specular, "I_1, the highlight's intensity"),
    Key("shininess", Number(0.0), SCREEN_LIGHT.shininess, "k, the highlight's exponent"),
    Key("ambient", Number(0.0), SCREEN_LIGHT.ambient, "light everywhere, facing or not"),
    Key("two_sided", Flag(), SCREEN_LIGHT.two_sided, "light both sides of a surface"),
)


@dataclass
class SceneSettings:
    """The scene's keys of a server file ([scene], and [light] frame), declared once."""

    object_name: str = setting(Text(), "tesseract", "the 4D object shown first (a shape's "
                               "name, or file:PATH)", name="object", table="scene")
    params: dict[str, Any] = setting(FreeTable(), {}, "the shape's parameters (its builder's "
                                     "keyword arguments)", table="scene")
    resolution: int | None = setting(Number(1, integer=True), None, "a fixed mesh resolution "
                                     "(none: level of detail by on-screen error)",
                                     table="scene")
    max_error_px: float = setting(Number(above=0), 0.5, "level of detail: the error bound on "
                                  "the largest wall", table="scene", unit="px")
    max_cells: int = setting(Number(1, integer=True), 400_000, "the most cells a level of "
                             "detail may take (then the error is reported above the bound)",
                             table="scene")
    display_hz: float | None = setting(Number(above=0), None, "the frame rate every display "
                                       "must keep: the level of detail coarsens until the "
                                       "slowest display draws inside 1 / display_hz",
                                       table="scene", unit="Hz", shown="[server] rate_hz")
    positions_dtype: str = setting(Text(("float16", "float32")), "float32", "the vertex "
                                   "positions' type on the wire", name="positions",
                                   table="scene")
    size_m: float | None = setting(Number(above=0), None, "room metres per object unit (none: "
                                   "each object sized to its share of the view)",
                                   table="scene", unit="m")
    center_m: tuple[float, float, float] | None = setting(
        Vector(3), None, "where the object's origin sits", table="scene", unit="m",
        shown="from the walls")
    # "view": the light's direction/position are in the viewer's frame (x right, y up, z toward
    # the visitor at home, w toward the 4D eye), so it rides with the walker round the 4D sphere
    # and stays put as the hands turn the 3D image: the side the visitor sees stays lit;
    # "world": fixed in the object's space, as in Hanson & Heng's figures (walk to the
    # antipode and it is dark).
    light_frame: str = setting(Text(("view", "world")), "view", "view: the light rides with "
                               "the walker; world: fixed in 4D space", name="frame",
                               table="light")


#: The scene's keys, by table, as SceneSettings declares them.
SCENE_KEYS: tuple[Key, ...] = declared(SceneSettings)


@dataclass
class SceneConfig(SceneSettings):
    """What the scene shows and how it trades detail for speed."""

    px_per_m: float = 1280 / 0.6  # pixels per metre of the largest wall (desk: 1280 px, 0.6 m)
    # Room metres per object unit at scale 1 is `size_m`; None: each object is sized so that
    # it reaches `object_radius_m` from its centre in any view (see `unit_m`).
    object_radius_m: float = 0.136
    # The eye distance of the hands at rest, for the projection's largest extent.
    reference_eye_distance: float = 4.0
    center_m: tuple[float, float, float] = (0.0, 1.17, -0.6)  # where the object's origin sits
    light: LightingParams = SCREEN_LIGHT
    display_hz: float = 80.0  # the server gives its rate_hz where the file sets none
    # The slice depths the hands sweep (low, high): a slice's hue is where its depth lies here.
    slice_depth_range: tuple[float, float] = (-1.0, 1.0)
    hysteresis: float = 4.0
    # the level of detail aims this many times under the bound, and starts a finer mesh once
    # the error passes bound / sqrt(margin): a visitor stepping closer meets the finer mesh
    # before the bound (1: the coarsest mesh under the bound itself)
    lod_margin: float = 1.25

    def __post_init__(self) -> None:
        found = problem(self, SCENE_KEYS)
        if found:
            raise SceneError(found)
        if not (math.isfinite(self.lod_margin) and self.lod_margin >= 1):
            raise SceneError(f"lod_margin must be >= 1, got {self.lod_margin}")
        if not (math.isfinite(self.px_per_m) and self.px_per_m > 0):
            raise SceneError(f"px_per_m must be > 0, got {self.px_per_m}")
        if not (math.isfinite(self.object_radius_m) and self.object_radius_m > 0):
            raise SceneError(f"object_radius_m must be > 0, got {self.object_radius_m}")

    @classmethod
    def from_settings(cls, settings: SceneSettings, **derived: Any) -> SceneConfig:
        """The scene's configuration: every SceneSettings field of `settings` (a server's
        configuration), with what the server derives from the room given by keyword and
        winning."""
        own = {f.name: copy.copy(getattr(settings, f.name)) for f in fields(SceneSettings)}
        return cls(**{**own, **derived})
