"""The displays' frame budget bounds the level of detail: coarser when the slowest display falls
behind, finer when it catches up, steady in between (server.lod.FrameBudget)."""

import asyncio
import time

import numpy as np
import pytest

from server.fourd.shapes import registry
from server.fourd.view import View4
from server.lod import CEILING_S, SERVER_DISPLAY, FrameBudget
from server.scene import Scene
from server.scene_config import SceneConfig
from tests.display_probe import DisplayProbe
from tests.server.test_scene import HeldExecutor, output
from tests.tracked_server import tracked_server

NEAR = output(View4(frame=np.eye(4), eye_distance=4.0, scale=2.0), name="3-sphere")


def budget_scene() -> Scene:
    """A 3-sphere whose error bound alone asks for a fine mesh, at 80 Hz."""
    return Scene(SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1,
                             max_error_px=0.5, display_hz=80.0))


def run(scene: Scene, t0: float, seconds: float, ms_per_cell: float, *, display: int = 1,
        rate: float = 20.0) -> list[int]:
    """Updates at `rate` for `seconds` from t0, a display reporting each frame's draw at
    `ms_per_cell` of the level shown: the resolutions seen."""
    seen = []
    for k in range(int(seconds * rate)):
        now = t0 + k / rate
        if scene.level is not None:
            scene.report_render(display, scene.level.cells, ms_per_cell * scene.level.cells, now)
        scene.update(NEAR, now=now)
        seen.append(scene.stats.resolution)
    return seen


def test_with_no_reports_the_error_bound_alone_chooses():
    scene = budget_scene()
    scene.update(NEAR, now=0.0)
    assert scene.stats.bound == "error" and scene.stats.error_px <= 0.5


def test_a_slow_display_gets_a_coarser_level_said_budget_bound_then_finer_again():
    scene = budget_scene()
    scene.update(NEAR, now=0.0)
    fine, fine_cells = scene.stats.resolution, scene.stats.cells
    slow = 12.5 / (fine_cells / 10)  # this display fills 12.5 ms with a tenth of the cells
    seen = run(scene, 1.0, 4.0, slow)
    assert scene.stats.bound == "budget" and scene.stats.resolution < fine
    assert scene.stats.cells <= 0.75 * fine_cells / 10 * 1.5  # under the period, with headroom
    assert scene.stats.error_px > 0.5  # above the bound, and it says why
    # steady reports: the level settles and stays (no oscillation)
    assert len(set(seen[-40:])) == 1
    # the display catches up: back to the error bound's level
    run(scene, 6.0, 4.0, slow / 100)
    assert scene.stats.resolution == fine and scene.stats.bound == "error"


def test_the_slowest_display_sets_the_budget_and_a_silent_one_is_forgotten():
    budget = FrameBudget(12.5, window_s=1.0, forget_s=5.0)
    budget.report(1, 1000, 1.0, now=0.0)
    budget.report(2, 1000, 10.0, now=0.0)
    assert budget.full_cells(0.5) == pytest.approx(1250)  # the slow one: 10 ms per 1000 cells
    budget.report(1, 1000, 1.0, now=3.0)
    # slower than the window: its newest report still counts
    assert budget.full_cells(3.0) == pytest.approx(1250)
    assert budget.full_cells(5.5) == pytest.approx(12500)  # silent for 5 s: forgotten
    assert budget.full_cells(9.0) is None
    budget.report(1, 0, 1.0, now=9.0)  # nothing to learn from
    budget.report(1, 10, float("nan"), now=9.0)
    assert budget.full_cells(9.0) is None


def test_a_display_s_fixed_cost_is_not_the_mesh_s():
    """Two sizes of mesh tell the fixed cost from the cost per cell; the mesh gets what the
    period leaves, and at least half of it."""
    budget = FrameBudget(12.5)
    for k, cells in enumerate((1000, 4000, 1000, 4000)):
        budget.report(1, cells, 5.0 + 0.001 * cells, now=0.1 * k)
    assert budget.full_cells(0.4) == pytest.approx((12.5 - 5.0) / 0.001)
    slow = FrameBudget(12.5)  # a fixed cost past the period: half the period for the mesh
    for k, cells in enumerate((1000, 4000)):
        slow.report(1, cells, 20.0 + 0.001 * cells, now=0.1 * k)
    assert slow.full_cells(0.2) == pytest.approx(6.25 / 0.001)


def test_a_display_too_slow_for_the_coarsest_level_gets_it_and_the_builds_stop():
    """A budget under the coarsest mesh's cells (a tube, its cells ~ n^2): the scene shows the
    coarsest level, says it is budget-bound, and orders no more builds (it once rebuilt and
    refused the coarsest level every frame, holding the builder's cores)."""
    builder = HeldExecutor()
    scene = Scene(SceneConfig(object_name="knotted-sphere", px_per_m=500.0, size_m=0.5,
                              max_error_px=1.0, display_hz=30.0), builder=builder)
    tube = output(View4(frame=np.eye(4), eye_distance=4.0, scale=1.0), name="knotted-sphere")
    builds = []
    for k in range(120):  # 4 s at 30 Hz, each build done before the next frame
        now = k / 30.0
        if scene.level is not None:  # 50 ms a frame for the quick mesh's 9000-odd cells
            scene.report_render(1, scene.level.cells, 0.005 * scene.level.cells, now)
        scene.update(tube, now=now)
        builds.append(len(builder.jobs))
        builder.finish()
    coarsest = registry.SPECS["knotted-sphere"].min_resolution
    assert scene.stats.resolution == coarsest and scene.stats.bound == "budget"
    assert not scene.stats.building
    assert sum(builds[-60:]) == 0  # the last two seconds: no build at all


def test_a_budget_bound_tube_is_refined_once_its_next_level_fits():
    """A tube's next level is barely bigger (the knotted sphere: 6584 cells at its coarsest,
    7232 and 9088 at the next two): a display that slowed the level to the coarsest, then got
    faster, is sent a finer level once the budget holds the next one with room, not only once
    it is twice the coarsest (which kept the demo's knot at its coarsest), and it stays."""
    builder = HeldExecutor()
    scene = Scene(SceneConfig(object_name="knotted-sphere", px_per_m=500.0, size_m=0.5,
                              max_error_px=1.0, display_hz=30.0), builder=builder)
    tube = output(View4(frame=np.eye(4), eye_distance=4.0, scale=1.0), name="knotted-sphere")
    period = 1000.0 / 30
    seen = []
    for k in range(300):  # 10 s at 30 Hz: 3 s at a budget of 7000 cells, then 14000
        now = k / 30.0
        full = 7000 if now < 3.0 else 14000
        if scene.level is not None:
            scene.report_render(1, scene.level.cells, period * scene.level.cells / full, now)
        scene.update(tube, now=now)
        builder.finish()
        seen.append((scene.stats.resolution, scene.stats.bound))
    coarsest = registry.SPECS["knotted-sphere"].min_resolution
    assert (coarsest, "budget") in seen[:90]  # the slow display: the coarsest, said so
    assert scene.stats.resolution > coarsest and scene.stats.bound == "budget"
    assert scene.stats.cells <= 0.75 * 14000  # inside the period, with headroom
    assert len(set(seen[-120:])) == 1  # the last 4 s: one level


def test_a_next_level_that_cannot_be_counted_leaves_the_old_rule(monkeypatch):
    """The next finer resolution is built only to count it: where that build fails, the level
    is kept without the count, and refined once the budget is twice its cells."""
    from dataclasses import replace

    from server.fourd.mesh import GeometryError
    from server.lod import Order

    scene = Scene(SceneConfig(object_name="knotted-sphere"))
    order = Order("knotted-sphere", "projection", aim=1e-9, budget_cells=6800)
    level = scene._built(order)
    assert level.finer_cells == registry.build("knotted-sphere", level.resolution + 1).cells

    def failing(*args, **kwargs):
        raise GeometryError("no room for it")

    monkeypatch.setattr(registry, "build_cached", failing)
    assert scene._finer_cells(order, level.resolution, level.resolution, {}) is None
    uncounted = replace(level, finer_cells=None)
    period = 1000.0 / scene.config.display_hz
    # a display that fills its period with `full` cells: the target is 3/4 of them
    for full, without_count in ((1.8 * level.finer_cells, False), (4 * level.cells, True)):
        budget = scene.policy.budget = type(scene.policy.budget)(period)
        budget.report(1, level.cells, period * level.cells / full, now=10.0)
        assert scene.policy.under_budget(level, 1e-9, 10.0)  # holds the next one 1.25x over
        assert scene.policy.under_budget(uncounted, 1e-9, 10.0) == without_count  # 2x its own


def test_a_level_holds_to_its_cell_budget_whatever_the_object_s_growth():
    """finest_within extrapolates from the object's measured growth (a volume's cells ~ n^3,
    a tube's ~ n^2); build_within holds the mesh to the count itself."""
    for name, budget in (("3-sphere", 20_000), ("knotted-sphere", 20_000),
                         ("flat-torus", 5_000), ("complex", 3_000)):
        resolution = registry.finest_within(name, budget)
        shape = registry.build_within(name, resolution, budget)
        assert shape.cells <= budget, name
        finer = registry.build(name, shape.resolution + 1)
        assert finer.cells > 0.6 * budget, name  # the budget is used, not wasted
    assert registry.build_within("knotted-sphere", 40, 1).resolution == \
        registry.SPECS["knotted-sphere"].min_resolution  # no mesh is that small: the coarsest


def test_a_display_that_measured_its_mesh_s_part_is_not_charged_its_pixels():
    """30 ms frames of which 6 ms are the mesh's (a display filling translucent layers): the
    mesh gets what the pixels leave of the period, at its own cost per cell."""
    period = 1000.0 / 30
    told = FrameBudget(period)
    told.report(1, 6000, 30.0, now=0.0, mesh_ms=6.0)
    assert told.full_cells(0.0) == pytest.approx((period - 24.0) / (6.0 / 6000))
    told.report(1, 6000, 36.0, now=0.1, mesh_ms=6.0)  # pixels past the period: a quarter of
    told.report(1, 6000, 36.0, now=0.2, mesh_ms=6.0)  # it is the mesh's (median fixed 30 ms)
    assert told.full_cells(0.2) == pytest.approx(0.25 * period / (6.0 / 6000))
    untold = FrameBudget(period)
    untold.report(1, 6000, 30.0, now=0.0)  # all of it charged to the cells
    assert untold.full_cells(0.0) == pytest.approx(6000 * period / 30.0)
    untold.report(1, 6000, 30.0, now=0.1, mesh_ms=float("nan"))  # a bad figure: not used
    assert untold.full_cells(0.1) == pytest.approx(6000 * period / 30.0)


def test_a_fill_bound_display_keeps_a_finer_level_once_it_says_so():
    """The same display, its pixels past the period (20 ms of 12.5) and 1 ms of mesh: told,
    the scene keeps the error bound's level throughout; untold, the budget coarsens it once,
    sees the coarser mesh cost the same, and refines it for good (it once hunted: charged every
    cell again as soon as the coarser mesh left the window, it coarsened again)."""
    seen = {}
    for told in (False, True):
        scene = budget_scene()
        scene.update(NEAR, now=0.0)
        fine = scene.stats.cells
        seen[told] = []
        for k in range(200):  # 10 s at 20 Hz: each frame 20 ms of pixels plus the mesh's
            now = 1.0 + k / 20
            cells = scene.level.cells
            mesh = 1.0 * cells / fine  # 1 ms for the error bound's level
            scene.report_render(1, cells, 20.0 + mesh, now, mesh if told else None)
            scene.update(NEAR, now=now)
            seen[told].append((scene.stats.cells, scene.stats.bound))
    assert set(seen[True]) == {(fine, "error")}
    untold = seen[False]
    assert any(bound == "budget" for _, bound in untold)
    changes = sum(a != b for a, b in zip(untold, untold[1:], strict=False))
    assert changes <= 2  # down once, up once
    assert set(untold[-120:]) == {(fine, "error")}  # the last 6 s at the error bound's level


def test_two_sizes_drawn_outweigh_a_display_s_own_split_of_its_frame():
    """A display whose probe sees half its mesh's cost (a CPU renderer bins each triangle
    into every tile it covers; its small probe target has few): its frames are 4 ms plus 1 us
    a cell, it says 0.5 us a cell is the mesh's. Its own split had the level hunt between two
    resolutions every second, the finer one past its period; what two sizes drew holds one
    level that fits."""
    scene = budget_scene()
    scene.update(NEAR, now=0.0)
    seen = []
    for k in range(400):  # 10 s at 40 Hz
        now = 1.0 + k / 40
        cells = scene.level.cells
        scene.report_render(1, cells, 4.0 + 1e-3 * cells, now, 0.5e-3 * cells)
        scene.update(NEAR, now=now)
        seen.append((scene.stats.cells, scene.stats.bound))
    changes = sum(a != b for a, b in zip(seen, seen[1:], strict=False))
    assert changes <= 2
    assert len(set(seen[-200:])) == 1  # the last 5 s at one level
    cells, bound = seen[-1]
    assert bound == "budget" and 4.0 + 1e-3 * cells <= 12.5  # inside the display's period


def test_of_two_sizes_and_a_display_s_own_split_the_fewer_cells_win():
    """Two sizes drawn in the same 20 ms (the noise floor makes the cells nearly free) by a
    display that measured 1 us a cell of mesh: its own count holds; a display whose own split
    says less than two sizes show gets the two sizes' count."""
    period = 12.5
    flat = FrameBudget(period)
    flat.report(1, 1000, 20.0, now=0.0, mesh_ms=1.0)
    flat.report(1, 4000, 20.0, now=0.1, mesh_ms=4.0)
    assert flat.full_cells(0.1) == pytest.approx(0.25 * period / 0.001)
    steep = FrameBudget(period)
    steep.report(1, 1000, 5.0, now=0.0, mesh_ms=0.5)  # 4 ms + 1 us a cell; it says 0.5 us
    steep.report(1, 4000, 8.0, now=0.1, mesh_ms=2.0)
    assert steep.full_cells(0.1) == pytest.approx((period - 4.0) / 0.001)


def test_a_level_the_displays_fell_behind_drawing_caps_its_object_for_a_while():
    """Its cells bound the object's levels for CEILING_S, whatever the estimates say, unless
    the budget grows to twice them (a display that really got faster)."""
    scene = budget_scene()
    scene.update(NEAR, now=0.0)
    level, policy = scene.level, scene.policy
    cells = level.cells
    policy.fell_behind(level, now=0.0)
    policy.budget.report(1, cells, 12.5 / 1.5, now=1.0)  # the estimate: 1.5x its cells fit
    assert policy.ceiling(level.name, 1.0) == cells
    assert policy.max_cells(1.0, level) == (cells - 1, True)
    assert policy.ceiling("tesseract", 1.0) is None  # another object's levels are its own
    policy.budget.report(1, cells, 12.5 / 1.5, now=CEILING_S + 1)
    assert policy.ceiling(level.name, CEILING_S + 1) is None  # tried again after a while
    policy.fell_behind(level, now=100.0)
    policy.budget.report(1, cells, 12.5 / 2.5, now=101.0)  # 2.5x: the display got faster
    assert policy.ceiling(level.name, 101.0) is None


def test_a_display_s_cost_per_cell_outlives_the_window_of_its_two_sizes():
    """Two sizes gave the fixed cost and the cost per cell; with one size left in the window
    the fit stays while the draws agree with it (all of it was once charged to the cells), and
    a display whose draws no longer do is charged all of them again."""
    budget = FrameBudget(12.5, window_s=1.0)
    budget.report(1, 1000, 6.0, now=0.0)
    budget.report(1, 4000, 9.0, now=0.1)  # 1 us a cell, 5 ms fixed
    assert budget.full_cells(0.1) == pytest.approx((12.5 - 5.0) / 0.001)
    budget.report(1, 4000, 10.0, now=2.0)  # the 1000-cell draw has left the window
    assert budget.full_cells(2.0) == pytest.approx((12.5 - 5.0) / 0.001)
    budget.report(1, 4000, 20.0, now=4.0)  # twice the fit's draw: the display changed
    assert budget.full_cells(4.0) == pytest.approx(12.5 / (20.0 / 4000))
    same = FrameBudget(12.5)  # two sizes that cost the same: the mesh is not the cost
    same.report(1, 1000, 20.0, now=0.0)
    same.report(1, 4000, 20.0, now=0.1)
    assert same.full_cells(0.1) == pytest.approx(6.25 / (0.02 * 20.0 / 3000))
    assert same.full_cells(0.1) > 4 * 4000


async def until(predicate, timeout: float = 30.0) -> bool:
    """Poll `predicate` until it holds (True) or the timeout passes (False)."""
    end = asyncio.get_running_loop().time() + timeout
    while not predicate():
        if asyncio.get_running_loop().time() > end:
            return False
        await asyncio.sleep(0.05)
    return True


async def test_a_slow_display_on_a_real_server_is_sent_a_coarser_mesh():
    async with tracked_server(object_name="3-sphere", max_error_px=0.5) as (_, app):
        async with DisplayProbe(app.url, "slow", report=True, render_ms=400.0) as slow, \
                DisplayProbe(app.url, "monitor", role="monitor") as monitor:
            assert await until(lambda: app.read_figures().lod_bound == "budget")
            assert "budget" in app.read_figures().line()
            assert await monitor.wait_for(lambda s: any(
                m.extra.get("lod_bound") == "budget" for m in s.statuses), timeout=5.0)
            coarse = app.scene.stats.cells
            assert coarse < 30_000  # far under the error bound's level: 400 ms is far behind
            slow.render_ms = 0.01  # the display caught up
            assert await until(lambda: app.scene.stats.cells > coarse)


async def test_a_display_lowering_its_own_quality_is_not_sent_a_coarser_mesh():
    """Its slow frames are its pixels' to fix (client.quality): the budget leaves them out
    until it says it can lower its quality no more; the welcome tells it the period to hold."""
    async with tracked_server(object_name="3-sphere", max_error_px=0.5, display_hz=30.0
                              ) as (_, app):
        async with DisplayProbe(app.url, "adapting", report=True, render_ms=400.0,
                                adapting=True) as display:
            assert display.state.welcome.display_hz == 30.0
            assert await until(lambda: app.read_figures().frame_id > 100)
            assert app.read_figures().lod_bound == "error"
            assert not app.scene.policy.budget.displays_reported(time.monotonic())
            display.adapting = False  # at its lowest quality, still 400 ms: the mesh's turn
            assert await until(lambda: app.read_figures().lod_bound == "budget")


def test_the_server_s_own_geometry_counts_in_the_budget_but_is_no_display():
    budget = FrameBudget(12.5)
    budget.report(SERVER_DISPLAY, 1000, 25.0, now=0.0)  # the server computes 1000 cells in 25 ms
    assert budget.full_cells(0.0) == pytest.approx(500) and not budget.displays_reported(0.0)
    budget.report(3, 1000, 1.0, now=0.0)
    assert budget.full_cells(0.0) == pytest.approx(500) and budget.displays_reported(0.0)


def test_a_server_scene_reports_its_own_compute_time():
    scene = Scene(SceneConfig(object_name="tesseract"), builder=(held := HeldExecutor()))
    home = output(View4(frame=np.eye(4), eye_distance=4.0))
    scene.update(home, now=0.0)
    held.finish()
    scene.update(home, now=0.1)
    assert scene.geometry and scene.policy.budget.full_cells(0.1) is not None
    inline = Scene(SceneConfig(object_name="tesseract"))  # a scene with no builder: no server
    inline.update(home, now=0.0)
    assert inline.geometry and inline.policy.budget.full_cells(0.0) is None
