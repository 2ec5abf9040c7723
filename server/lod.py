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

The frame budget bounds it too (`FrameBudget`): displays report how long each frame took to
draw (`stats.render_ms`) and the server knows how many cells that frame had, so the slowest
display's cost (fixed, and per cell) says how many cells it draws inside its frame period. A
level that makes it fall behind (its cells past what fills the period) is replaced by one
`headroom` under the period; a budget-bound level is refined only once the budget holds the
next finer resolution `room` times over (its cells counted by the builder beside the level:
a tube's next level may be barely bigger than it, a volume's much bigger), or, where that
count is not known, has grown `grow` times past the level; budget-driven changes are
`settle_s` apart, so the level does not oscillate. A refinement climbs to the next resolution
(or to `grow` times under the period, whichever is more), drawn and measured before the next,
while a display that falls behind is answered at once; and the cells of a level the displays
fell behind drawing cap its object's refinements for `CEILING_S`, unless the budget grows `grow`
times past them: the estimates can err by more than the step between a tube's levels.
A display that is lowering its own render quality to hold the period (`client.quality`, the
page's `quality.js`: its pixels, not the mesh, cost the frame) marks those frames `adapting`,
and they are left out: the mesh is coarsened for a display only once it can make its frames no
cheaper itself.
A display that measured which part of its frames its pixels do not cost (`stats.mesh_ms`)
has its cost per cell from that part alone: its pixels are not charged to the cells; once it
has drawn two sizes, what they cost apart bounds the cells too (its measure can miss a part of
the mesh's cost that grows with the picture).
The server's own geometry counts as one more display (its compute time per recomputed frame),
so a level the server cannot compute inside the period is not chosen either. Such a level is
"budget"-bound: a display that cannot show a finer mesh is never sent one.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from server.fourd.shapes import registry
from server.fourd.view import View4
from server.parts import Level
from server.scene_config import SceneConfig

#: Cells of the mesh a new object shows first while its level of detail is built beside it.
QUICK_CELLS = 10_000
#: How long a quick mesh waits for the displays' first report of drawing it before its level
#: is ordered (with a builder beside the frames): a level ordered in the dark may be one no
#: display can draw, and would hold its screens for seconds a frame until the budget catches up.
QUICK_WAIT_S = 1.0
#: The budget's reporter id for the server's own geometry (displays' are client ids, >= 0).
SERVER_DISPLAY = -1
#: The share of a draw two mesh sizes may differ by before the difference is the mesh's cost.
NOISE = 0.02
#: How near (a share of the draw) one size's draws must stay to a display's last two-size fit
#: for the fit to still be the display's.
AGREE = 0.25
#: How long the cells of a level the displays fell behind drawing bound the budget's
#: refinements of its object (s): a level seen to fail outweighs an estimate that it fits.
CEILING_S = 30.0


@dataclass(frozen=True)
class Order:
    """A level the scene asks its builder for: the object, the view mode to prepare it for, and
    its resolution as an error to meet (`aim`), a quick first mesh, or the configured one."""

    name: str
    mode: str
    aim: float | None = None  # object units; None: the configured resolution, or quick
    quick: bool = False
    budget_cells: int | None = None  # the displays' frame budget, where it is below max_cells
    # the level shown: with no aim, prepared for `mode` as well; with one, kept (no longer
    # quick) where the aim's resolution is its own
    base: Level | None = None


class FrameBudget:
    """How many cells the slowest display draws inside its frame period; see the module
    docstring. Time is passed in (seconds, any monotonic clock).

    A display's draw is modelled as a fixed cost plus a cost per cell: through the median
    draw of its smallest and largest mesh among its reports of the last `window_s` (its newest
    report is kept however old, so a display slower than the window still counts), the fixed
    cost (clearing, the legend, the swap) not the mesh's to fix: the mesh gets what the period
    leaves of it, and at least half the period. The fit of the last two sizes seen stays the
    display's while it draws one size and its draws agree with the fit (within `AGREE`): a
    display whose pixels, not its mesh, cost the frame is coarsened once, seen to gain nothing,
    and refined for good, not charged again for every cell the moment the coarser mesh leaves
    the window. Where the display measured which part of its frames its pixels do not cost
    (`mesh_ms`, from `client.quality.MeshProbe`), that gives a second count, the mesh getting
    what its pixels leave of the period and at least a quarter of it, and the fewer cells of
    the two wins (a translucent tube refined on the probe's word alone hunted between levels:
    on a CPU renderer the probe misses part of the mesh's cost). With neither, all of the
    draw is charged to the cells (a display that became slower or faster, too, until two
    sizes fit it anew). A display is forgotten after `forget_s` of silence.
    """

    def __init__(self, period_ms: float, *, headroom: float = 0.75, grow: float = 2.0,
                 room: float = 1.25, window_s: float = 1.0, settle_s: float = 1.0,
                 forget_s: float = 5.0) -> None:
        self.period_ms = period_ms
        self.headroom = headroom
        self.grow = grow
        self.room = room
        self.window_s = window_s
        self.settle_s = settle_s
        self.forget_s = forget_s
        # display -> (time, cells, render ms, mesh ms or None) of its reports
        self._reports: dict[int, deque[tuple[float, int, float, float | None]]] = {}
        self._fits: dict[int, tuple[float, float]] = {}  # display -> its last two sizes' fit
        self._changed_at = -math.inf
        self._full: tuple[float, float | None] | None = None  # (now, full_cells) since a report

    def report(self, display: int, cells: int, render_ms: float, now: float,
               mesh_ms: float | None = None) -> None:
        """A display drew a frame of `cells` cells in `render_ms`, `mesh_ms` of it not its
        pixels where it measured that."""
        if cells <= 0 or not (math.isfinite(render_ms) and render_ms > 0):
            return
        if mesh_ms is not None and not (math.isfinite(mesh_ms) and 0 < mesh_ms):
            mesh_ms = None
        self._reports.setdefault(display, deque(maxlen=256)).append(
            (now, cells, render_ms, mesh_ms))
        self._full = None

    def _fit(self, display: int, reports: deque[tuple[float, int, float, float | None]]
             ) -> float:
        """The cells one display draws in a period, from its reports (newest last)."""
        by_size: dict[int, list[float]] = {}
        for _, cells, ms, _ in reports:
            by_size.setdefault(cells, []).append(ms)
        # the median draw per mesh size: a frame slowed by the machine is not the mesh's cost
        sizes = sorted(by_size)
        small, big = sizes[0], sizes[-1]
        ms_small, ms_big = (float(np.median(by_size[n])) for n in (small, big))
        if big >= 1.5 * small:  # two sizes tell fixed and per cell apart
            # a difference within NOISE of the draw is the machine's, not the mesh's cost
            per_cell = max(ms_big - ms_small, NOISE * ms_big) / (big - small)
            self._fits[display] = (max(ms_small - per_cell * small, 0.0), per_cell)
        counts = []
        fit = self._fits.get(display)
        if fit is not None and fit[1] <= ms_big / big \
                and abs(fit[0] + fit[1] * big - ms_big) <= AGREE * ms_big:
            fixed, per_cell = fit
            counts.append(max(self.period_ms - fixed, 0.5 * self.period_ms) / per_cell)
        told = [(cells, ms, min(mesh, ms)) for _, cells, ms, mesh in reports
                if mesh is not None]
        if told:  # the display measured its mesh's part: the rest is pixels, whatever the mesh
            fixed = float(np.median([ms - mesh for _, ms, mesh in told]))
            per_cell = float(np.median([mesh / cells for cells, _, mesh in told]))
            counts.append(max(self.period_ms - fixed, 0.25 * self.period_ms) / per_cell)
        # Both can err on the mesh's side: the display's own split misses a part of the mesh's
        # cost that grows with the picture (a CPU renderer bins each triangle into every tile
        # it covers; the probe's small target has few), and two nearby sizes whose draws
        # differ by the noise floor let a fill-bound display's cells look nearly free. The
        # fewer cells wins.
        if counts:
            return min(counts)
        # no fit, one that charges the cells more than the whole draw, or the display changed:
        # all of it the cells'
        return self.period_ms * big / ms_big

    def full_cells(self, now: float) -> float | None:
        """The cells that fill the slowest display's frame period; None when none report.
        A frame asks several times (over, under, target): the fits run once per `now`."""
        if self._full is not None and self._full[0] == now:
            return self._full[1]
        slowest = None
        for display, reports in list(self._reports.items()):
            if now - reports[-1][0] > self.forget_s:
                del self._reports[display]
                self._fits.pop(display, None)
                continue
            while len(reports) > 1 and now - reports[0][0] > self.window_s:
                reports.popleft()
            full = self._fit(display, reports)
            slowest = full if slowest is None else min(slowest, full)
        self._full = (now, slowest)
        return slowest

    def displays_reported(self, now: float) -> bool:
        """Whether a display (not the server itself) has reported lately."""
        return any(d != SERVER_DISPLAY and now - r[-1][0] <= self.forget_s
                   for d, r in self._reports.items())

    def target_cells(self, now: float) -> int | None:
        """The cells a new level may have: `headroom` under the full period."""
        full = self.full_cells(now)
        return None if full is None else max(1, int(self.headroom * full))

    def settled(self, now: float) -> bool:
        """Whether the last budget-driven change is `settle_s` behind."""
        return now - self._changed_at >= self.settle_s

    def changed(self, now: float) -> None:
        """A level was ordered because of the budget."""
        self._changed_at = now


class LevelPolicy:
    """Which level of detail a view needs, from the scene's configuration."""

    def __init__(self, config: SceneConfig) -> None:
        self.config = config
        self.budget = FrameBudget(1000.0 / config.display_hz)
        self._ceilings: dict[str, tuple[int, float]] = {}  # object -> (cells, since when)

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

    def first(self, name: str, mode: str) -> Order:
        """The order for an object not shown yet: a quick mesh when its resolution follows the
        view (its level comes next, for the view and the budget), else its one resolution."""
        return Order(name, mode, quick=self.detailed(name))

    def too_coarse(self, level: Level, needed: float) -> bool:
        """Its error past the bound / sqrt(lod_margin), so that the finer mesh is under way
        before the bound itself is crossed; unless the cell budget already caps it."""
        return level.shape.error > needed / math.sqrt(self.config.lod_margin) \
            and not _capped(level)

    def too_fine(self, level: Level, needed: float) -> bool:
        """Hysteresis times under what a new level would aim for."""
        return (level.shape.error * self.config.hysteresis * self.config.lod_margin < needed
                and _coarser_exists(level))

    def over_budget(self, level: Level, now: float) -> bool:
        """Whether the slowest display falls behind drawing it (and the budget has settled)."""
        full = self.budget.full_cells(now)
        return full is not None and level.cells > full and _coarser_exists(level) \
            and self.budget.settled(now)

    def under_budget(self, level: Level, needed: float, now: float) -> bool:
        """Whether a budget-bound level above the error bound may now be refined: the displays'
        budget holds the next finer resolution's cells `room` times over (where the builder
        counted them), else has grown `grow` times past the level's; and that resolution is
        under the object's ceiling (`fell_behind`)."""
        target = self.budget.target_cells(now)
        if level.budget_cells is None or not _capped(level) or level.shape.error <= needed:
            return False
        ceiling = self.ceiling(level.name, now)
        if ceiling is not None and (level.finer_cells is None or level.finer_cells >= ceiling):
            return False  # the next level reaches the one that failed (or may: not counted)
        budget = self.budget
        wanted = budget.grow * level.cells if level.finer_cells is None \
            else budget.room * level.finer_cells
        return (target is None or target >= wanted) and budget.settled(now)

    def fell_behind(self, level: Level, now: float) -> None:
        """The displays fell behind drawing the level: for `CEILING_S` its cells bound the
        refinements of its object (the estimates of what a display draws err by more than the
        step between a tube's levels, and refined on them it hunted), unless the budget grows
        `grow` times past them (a display that got faster)."""
        ceiling = self.ceiling(level.name, now)
        self._ceilings[level.name] = (min(level.cells, ceiling or level.cells), now)

    def ceiling(self, name: str, now: float) -> int | None:
        """The cells no level of the object may reach now (`fell_behind`), or None."""
        entry = self._ceilings.get(name)
        if entry is None:
            return None
        cells, since = entry
        full = self.budget.full_cells(now)
        if now - since > CEILING_S or (full is not None and full >= self.budget.grow * cells):
            del self._ceilings[name]
            return None
        return cells

    def wanted(self, level: Level, needed: float, now: float = 0.0) -> str | None:
        """Why the level shown should be replaced, or None: "quick" (a quick first mesh always
        is), "budget" (the displays fall behind, or could now draw a finer one), "error" (too
        coarse or too fine for the bound)."""
        if level.quick:
            return "quick"
        if self.over_budget(level, now) or self.under_budget(level, needed, now):
            return "budget"
        if self.too_coarse(level, needed) or self.too_fine(level, needed):
            return "error"
        return None

    def max_cells(self, now: float, level: Level | None = None) -> tuple[int, bool]:
        """The cells a level to replace `level` may have, and whether the displays' budget (not
        the configured `max_cells`) sets it: their frame period, the object's ceiling, and
        from a budget-bound level the next resolution or `grow` times under the period,
        whichever is more (a step up is drawn and measured before the next, since an estimate
        may be far off; a display that falls behind is answered at once)."""
        target = self.budget.target_cells(now)
        ceiling = None if level is None else self.ceiling(level.name, now)
        if ceiling is not None:
            target = ceiling - 1 if target is None else min(target, ceiling - 1)
        if level is not None and level.finer_cells is not None and target is not None:
            target = min(target, max(level.finer_cells, int(target / self.budget.grow)))
        if target is not None and target < self.config.max_cells:
            return max(target, 1), True
        return self.config.max_cells, False

    def aim(self, needed: float) -> float:
        """The error a new level is built for: the margin under the bound."""
        return needed / self.config.lod_margin

    def bound(self, level: Level, needed: float) -> str:
        """Why the level is what it is: "error" (its error bound), "cells" (the configured
        max_cells caps it above the bound), "budget" (the slowest display's frame budget does)
        or "fixed" (the object has one resolution)."""
        if not self.detailed(level.name):
            return "fixed"
        if level.shape.error > needed and _capped(level):
            return "cells" if level.budget_cells is None else "budget"
        return "error"


def _coarser_exists(level: Level) -> bool:
    """Whether the object has a resolution coarser than the level's."""
    spec = registry.SPECS.get(level.name)
    return spec is not None and level.resolution > spec.min_resolution


def _capped(level: Level) -> bool:
    """Whether the level is at the finest resolution its cell budget allowed."""
    return level.finest is not None and level.resolution >= level.finest
