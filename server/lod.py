"""Level of detail: the on-screen error of a mesh, and when the scene wants another level.

For smooth objects the scene takes the coarsest resolution whose stated error (the registry's
bound, in object units) maps to less than `max_error_px` on the largest wall:
px = error * magnification * scale * unit_m * px_per_m, magnification R / (R - r) for a
perspective projection from distance R of an object of radius r (1 for a slice). A coarser mesh
is taken again only once it would be `hysteresis` times finer than needed (no flicker); the
finer one aims `lod_margin` under the bound and is asked for before the bound is crossed; never
more than `max_cells` cells (then the error achieved is reported, above the bound, and the level
is "cells"-bound). The decisions here are cheap comparisons, made every frame; the search for a
resolution (`registry.resolution_for_error`) and every build run on the scene's builder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from server.fourd.shapes import registry
from server.fourd.view import View4
from server.parts import Level
from server.scene_config import SceneConfig

#: Cells of the mesh a new object shows first while its level of detail is built beside it.
QUICK_CELLS = 30_000


@dataclass(frozen=True)
class Order:
    """A level the scene asks its builder for: the object, the view mode to prepare it for, and
    its resolution as an error to meet (`aim`), a quick first mesh, or the configured one."""

    name: str
    mode: str
    aim: float | None = None  # object units; None: the configured resolution, or quick
    quick: bool = False
    # the level shown: with no aim, prepared for `mode` as well; with one, kept (no longer
    # quick) where the aim's resolution is its own
    base: Level | None = None


class LevelPolicy:
    """Which level of detail a view needs, from the scene's configuration."""

    def __init__(self, config: SceneConfig) -> None:
        self.config = config

    def detailed(self, name: str) -> bool:
        """Whether the object's resolution follows the view (a smooth object, no fixed one)."""
        spec = registry.SPECS.get(name)
        return self.config.resolution is None and spec is not None and spec.smooth

    def required_error(self, view: View4, radius: float, unit_m: float) -> float:
        """The object-unit error that maps to max_error_px on the largest wall for this view."""
        cfg = self.config
        mag = 1.0
        if view.mode == "projection":
            eye = float(view.eye_distance)
            # Points nearer the eye are magnified more; clipping caps the factor at 1 / 1 %.
            mag = eye / max(eye - radius, 0.01 * eye)
        return cfg.max_error_px / (mag * float(view.scale) * unit_m * cfg.px_per_m)

    def error_px(self, error: float, needed: float) -> float:
        """An object-unit error in pixels, for a view whose bound is `needed` object units."""
        return error * self.config.max_error_px / needed

    def first(self, name: str, mode: str, quick: bool) -> Order:
        """The order for an object not shown yet: quick (when the builder runs beside the
        frames), else its level for the view straight away (`aim` filled in by `wanted`)."""
        if not self.detailed(name):
            return Order(name, mode)
        return Order(name, mode, quick=quick)

    def too_coarse(self, level: Level, needed: float) -> bool:
        """Its error past the bound / sqrt(lod_margin), so that the finer mesh is under way
        before the bound itself is crossed; unless the cell budget already caps it."""
        capped = level.finest is not None and level.resolution >= level.finest
        return level.shape.error > needed / math.sqrt(self.config.lod_margin) and not capped

    def too_fine(self, level: Level, needed: float) -> bool:
        """Hysteresis times under what a new level would aim for."""
        return (level.shape.error * self.config.hysteresis * self.config.lod_margin < needed
                and level.resolution > 1)

    def wanted(self, level: Level, needed: float) -> bool:
        """Whether the level shown should be replaced by one nearer the bound (a quick first
        mesh always is)."""
        return level.quick or self.too_coarse(level, needed) or self.too_fine(level, needed)

    def aim(self, needed: float) -> float:
        """The error a new level is built for: the margin under the bound."""
        return needed / self.config.lod_margin

    def bound(self, level: Level, needed: float) -> str:
        """Why the level is what it is: "error" (its error bound), "cells" (the cell budget
        caps it above the bound) or "fixed" (the object has one resolution)."""
        if not self.detailed(level.name):
            return "fixed"
        if level.shape.error > needed and level.finest is not None \
                and level.resolution >= level.finest:
            return "cells"
        return "error"
