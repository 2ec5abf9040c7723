"""The scene: one 4D object seen through the mapping's output, as display-protocol updates.

`Scene.update(MappingOutput)` returns a `SceneUpdate`: the `mesh` messages a screen needs before
this frame (new topology) and one `ObjectUpdate` per part. It recomputes geometry only when the
4D result can differ (view frame, mode, eye distance, slice depth, object, its 4D transform,
lighting, level of detail); a change of rotation3 / scale alone is a new transform, no geometry.
While the topology holds (a projection without near clipping keeps the input's cells) only
positions (and per-vertex intensity / depth) travel; a slice has new topology whenever it moves.

Three parts, called one way: `lod.LevelPolicy` says which level of detail the view needs (cheap
comparisons, every frame); `parts` builds a level (`build_level`, `for_mode`) and computes its
geometry and look for a view (`Geometry`); `revisions.Revisions` turns that into what the
screens need (topology once, transforms every frame, parts to hide). Every build (a new object,
a new level of detail, a level prepared for the other view mode) runs on the `builder` (an
executor: the server's), while the level in use keeps being drawn; the finished one is swapped
in at the first update after it is ready. A new object first shows a quick mesh of about
`lod.QUICK_CELLS` cells; with no builder given, builds run inline, within `update`.

A build that fails is reported up, in `SceneUpdate.refused` (the object asked for: the scene
goes on showing the one it had and asks for that one no more) or `SceneUpdate.level_failed` (a
level of detail of the object shown: the mesh in use stays, no other level is asked for).
"""

from __future__ import annotations

import time
from concurrent.futures import Executor, Future, TimeoutError
from dataclasses import dataclass, replace

import numpy as np

from protocol.display import LIGHTING_MODES, Mesh, ObjectUpdate
from server.fourd.mesh import GeometryError, Mesh3
from server.fourd.shapes import registry
from server.fourd.shapes.base import Shape
from server.fourd.view import View4
from server.lod import QUICK_CELLS, QUICK_WAIT_S, SERVER_DISPLAY, LevelPolicy, Order
from server.mapping.output import MappingOutput
from server.parts import Geometry, Level, build_level, for_mode
from server.revisions import Revisions
from server.scene_config import SceneConfig, SceneError


@dataclass
class SceneStats:
    """What the scene did: geometry recomputed, transform-only frames, topology sent, LOD."""

    updates: int = 0
    recomputed: int = 0
    transform_only: int = 0
    topology_sent: int = 0
    errors: int = 0
    last_compute_ms: float = 0.0
    resolution: int = 0
    error_px: float = 0.0  # the on-screen error of the mesh in use, at the last update
    bound: str = ""  # why the level is what it is: error, cells or fixed (`LevelPolicy.bound`)
    cells: int = 0
    building: bool = False  # a level is being built on the builder
    lod_builds: int = 0  # levels of detail of the object shown, built and swapped in


@dataclass
class SceneUpdate:
    """One frame's worth of scene: new meshes first, then an update per object."""

    meshes: dict[str, Mesh]
    objects: list[ObjectUpdate]
    recomputed: bool
    compute_ms: float
    # (name, why) the first time an object asked for cannot be built: the scene goes on
    # showing the one it had, and asks for that one no more
    refused: tuple[str, str] | None = None
    level_failed: str | None = None  # why a level of detail of the object shown failed


class _Inline(Executor):
    """Runs what is submitted at once: a scene with no builder builds within `update`."""

    def submit(self, fn, /, *args, **kwargs):  # noqa: ANN001, ANN201 - Executor's signature
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to whoever reads the future
            future.set_exception(exc)
        return future


@dataclass
class _Job:
    order: Order
    future: Future


class Scene:
    """Mapping outputs in, display-protocol updates out; see the module docstring."""

    def __init__(self, config: SceneConfig | None = None, builder: Executor | None = None
                 ) -> None:
        self.config = config or SceneConfig()
        self._inline = builder is None
        self._builder: Executor = builder or _Inline()
        self.policy = LevelPolicy(self.config)
        self.drawing = Geometry(self.config)
        self.revisions = Revisions(self.config.positions_dtype)
        self.stats = SceneStats()
        self._level: Level | None = None
        self._installed_at = 0.0  # when the level in use was swapped in
        self._job: _Job | None = None
        self._refused: set[str] = set()  # objects that could not be built: the last one stays
        self._lod_failed: set[str] = set()  # objects whose level of detail failed to build
        self._key: tuple | None = None
        self._shown_mode: str | None = None  # the view mode of the geometry last computed
        self._geometry: dict[str, Mesh3] = {}
        # file objects (`file:NAME`), read by whoever may read files (the server), never here
        self._files: dict[str, Shape] = {}

    # ------------------------------------------------------------------ public

    @property
    def shape(self) -> Shape | None:
        """The shape in use (after the first update that had one ready)."""
        return None if self._level is None else self._level.shape

    @property
    def level(self) -> Level | None:
        """The level of detail in use, with its prepared parts."""
        return self._level

    @property
    def geometry(self) -> dict[str, Mesh3]:
        """The 3D meshes of the last recompute, per object id (object-local coordinates)."""
        return dict(self._geometry)

    @property
    def object_name(self) -> str:
        """The object shown (the configured one before the first)."""
        return self.config.object_name if self._level is None else self._level.name

    def report_render(self, display: int, cells: int, render_ms: float, now: float,
                      mesh_ms: float | None = None) -> None:
        """A display drew a frame of a level of `cells` cells in `render_ms`, `mesh_ms` of it
        not its pixels where it measured that (its frame budget bounds the level of detail:
        `lod.FrameBudget`)."""
        self.policy.budget.report(display, cells, render_ms, now, mesh_ms)

    def update(self, out: MappingOutput, now: float | None = None) -> SceneUpdate:
        """The scene for one MappingOutput (view, object transform, drawing mode, lighting);
        `now` (time.monotonic() by default) dates the displays' frame budget."""
        t0 = time.perf_counter()
        now = time.monotonic() if now is None else now
        self.stats.updates += 1
        view: View4 = out.view
        light = self.light_mode(out.lighting)
        rotation = np.asarray(out.object_rotation, dtype=np.float64)
        translation = np.asarray(out.object_translation, dtype=np.float64)
        refused, failed = self._advance(out.object_name or self.config.object_name, view,
                                        translation, now)
        level = self._level
        meshes: dict[str, Mesh] = {}
        recomputed = False
        if level is not None and view.mode in level.modes:
            key = (level, view.mode, view.frame.tobytes(), float(view.eye_distance),
                   float(view.slice_depth), rotation.tobytes(), translation.tobytes(), light,
                   out.draw_mode, out.occlusion,
                   # a viewer-fixed light shades anew as the hands turn the 3D image
                   view.rotation3.tobytes() if self.drawing.viewer_lit(level, view, light)
                   else None)
            recomputed = key != self._key
            if recomputed:
                t_geometry = time.perf_counter()
                self._geometry = self.drawing.compute(level, view, rotation, translation, light,
                                                      out.occlusion)
                looks = {oid: self.drawing.look(level, m, view, light, out.draw_mode)
                         for oid, m in self._geometry.items()}
                meshes = self.revisions.publish(self._geometry, looks)
                self.stats.topology_sent = self.revisions.topology_sent
                self._key, self._shown_mode = key, view.mode
                if not self._inline:
                    # the server's own frame is drawn to the same budget as the displays': a
                    # level it cannot compute inside the period holds every screen back
                    self.policy.budget.report(SERVER_DISPLAY, level.cells,
                                              (time.perf_counter() - t_geometry) * 1e3, now)
        if recomputed:
            self.stats.recomputed += 1
        else:
            self.stats.transform_only += 1
        # while a level is prepared for a new mode, the last geometry stays where it was
        transform = self.drawing.room_transform(level, view, self._shown_mode)
        objects = self.revisions.frame(transform, recomputed)
        ms = (time.perf_counter() - t0) * 1000.0
        if recomputed:
            self.stats.last_compute_ms = ms
        return SceneUpdate(meshes, objects, recomputed, ms, refused, failed)

    def compute(self, view: View4, rotation: np.ndarray | None = None,
                translation: np.ndarray | None = None, light: str = "diffuse",
                occlusion: bool = False) -> dict[str, Mesh3]:
        """The 3D meshes (object-local image coordinates) of every shown part for this view,
        of the level in use (the configured object's first, built inline if there is none)."""
        rotation = np.eye(4) if rotation is None else rotation
        translation = np.zeros(4) if translation is None else translation
        if self._level is None or view.mode not in self._level.modes:
            self._advance(self.object_name, view, translation, time.monotonic())
        level = self._level
        if level is None or view.mode not in level.modes:
            raise SceneError(f"{self.object_name!r} is still being built")
        return self.drawing.compute(level, view, rotation, translation, light, occlusion)

    def add_file_object(self, name: str, shape: Shape) -> None:
        """Make a file object (`file:NAME`, already read) showable; the four newest are kept."""
        self._files.pop(name, None)
        self._refused.discard(name)  # read now: it may be shown
        shown = self.object_name
        while len(self._files) >= 4:
            oldest = next(iter(self._files))
            if oldest == shown and len(self._files) > 1:
                self._files[oldest] = self._files.pop(oldest)  # in use: keep, drop the next
                continue
            del self._files[oldest]
        self._files[name] = shape

    def has_file_object(self, name: str) -> bool:
        """Whether `add_file_object` gave the scene this file object."""
        return name in self._files

    def wait_for_builds(self, timeout: float | None = None) -> bool:
        """Wait for the level being built (if any); True when none is left pending."""
        job = self._job
        if job is None:
            return True
        try:
            job.future.result(timeout)
        except TimeoutError:
            return False
        except Exception:  # noqa: BLE001 - reported by the update that collects it
            pass
        return True

    @staticmethod
    def light_mode(lighting: str) -> str:
        """One of the protocol's LIGHTING_MODES for the mapping's lighting value (older names
        too)."""
        value = (lighting or "").lower()
        if value in ("off", "none", "flat"):
            return "off"
        if value in LIGHTING_MODES:
            return value
        return "diffuse"  # "4d", "on", ...

    # ------------------------------------------------------------------ levels

    def _advance(self, name: str, view: View4, translation: np.ndarray, now: float
                 ) -> tuple[tuple[str, str] | None, str | None]:
        """Collect a finished build, then order the next one the view needs: (refused object,
        failed level) when a build failed."""
        refused = failed = None
        if name in self._refused:
            name = self.object_name
        for _ in range(4):  # inline, a new object takes a quick build, then its level
            job = self._job
            if job is not None and not job.future.done() and job.order.name != name:
                job.future.cancel()  # another object asked for: its build is moot
                self._job = job = None
            if job is not None:
                if not job.future.done():
                    break
                self._job = None
                problem = self._collect(job, name, view, translation, now)
                if problem is not None and job.order.name == name \
                        and (self._level is None or self._level.name != name):
                    self._refused.add(name)
                    if self._level is None:
                        raise SceneError(problem)  # nothing else to show
                    refused, name = (name, problem), self._level.name
                elif problem is not None:
                    failed = problem
            refusal = self._unknown(name)
            if refusal is not None:
                if self._level is None or name == self._level.name:
                    raise SceneError(refusal)
                self._refused.add(name)
                refused, name = (name, refusal), self._level.name
            order = self._order(name, view, translation, now)
            if order is None:
                break
            self._job = _Job(order, self._builder.submit(self._built, order))
            if not self._inline:
                break
        self._stats(view, translation)
        return refused, failed

    def _unknown(self, name: str) -> str | None:
        """Why `name` cannot be built at all (checked before ordering it), or None."""
        if name.startswith("file:"):
            return None if name in self._files else f"object {name!r} was not read"
        try:
            registry.parse_params(name, {})  # the registry's own word on an unknown name
        except GeometryError as exc:
            return str(exc)
        return None

    def _needed(self, level: Level, view: View4, translation: np.ndarray) -> float:
        """The object-unit error this view allows the level's object."""
        radius = level.radius + float(np.linalg.norm(translation))
        return self.policy.required_error(view, radius, self.drawing.unit_m(level, view.mode))

    def _order(self, name: str, view: View4, translation: np.ndarray, now: float
               ) -> Order | None:
        """What to build for this view, or None when the level in use is right."""
        level = self._level
        policy = self.policy
        if level is None or level.name != name:
            return policy.first(name, view.mode)
        if level.quick and not self._inline and not policy.budget.displays_reported(now) \
                and now - self._installed_at < QUICK_WAIT_S:
            return None  # its level waits for the displays to say what they can draw
        if policy.detailed(name) and name not in self._lod_failed:
            needed = self._needed(level, view, translation)
            why = policy.wanted(level, needed, now)
            if why is not None:
                if why == "budget":
                    policy.budget.changed(now)
                    if policy.over_budget(level, now):
                        policy.fell_behind(level, now)
                cells, by_budget = policy.max_cells(now, level)
                return Order(name, view.mode, aim=policy.aim(needed), base=level,
                             budget_cells=cells if by_budget else None)
        if view.mode not in level.modes:
            return Order(name, view.mode, base=level)
        return None

    def _built(self, order: Order) -> Level:
        """On the builder: the level an order asks for (of the scene's state it reads only the
        file objects and the configuration)."""
        base = order.base
        if base is not None and order.aim is None:
            return for_mode(base, order.mode)
        name, cfg = order.name, self.config
        try:
            if name.startswith("file:"):
                return build_level(name, self._files[name], order.mode)
            params = cfg.params if name == cfg.object_name else {}
            if not self.policy.detailed(name):
                shape = registry.build_cached(name, cfg.resolution, **params)
                return build_level(name, shape, order.mode)
            cap = order.budget_cells or cfg.max_cells
            finest = registry.finest_within(name, cap, **params)
            if order.quick:
                resolution = min(finest, registry.finest_within(name, QUICK_CELLS, **params))
                cap = min(cap, QUICK_CELLS)
            else:
                resolution = finest if order.aim is None else registry.resolution_for_error(
                    name, order.aim, finest=finest, **params)
            if base is not None and resolution == base.resolution and base.cells <= cap:
                return for_mode(replace(base, quick=False, finest=finest,
                                        budget_cells=order.budget_cells,
                                        finer_cells=self._finer_cells(order, resolution, finest,
                                                                      params)), order.mode)
            shape = registry.build_within(name, resolution, cap, **params)
            if shape.resolution < resolution and not order.quick:
                finest = shape.resolution  # the extrapolated finest was past the cap
            finer = self._finer_cells(order, shape.resolution, finest, params)
        except (GeometryError, KeyError) as exc:
            raise SceneError(str(exc)) from exc
        return build_level(name, shape, order.mode, finest, quick=order.quick,
                           budget_cells=order.budget_cells, finer_cells=finer)

    @staticmethod
    def _finer_cells(order: Order, resolution: int, finest: int, params: dict) -> int | None:
        """On the builder, where a display's budget capped the level at `resolution`: the cells
        of the next finer one, built beside it (and kept by build_cached for the refinement),
        since an object's growth between coarse resolutions is no power law to extrapolate."""
        spec = registry.SPECS.get(order.name)
        if order.budget_cells is None or order.quick or resolution < finest or spec is None \
                or resolution >= spec.max_resolution:
            return None
        try:
            return registry.build_cached(order.name, resolution + 1, **params).cells
        except (GeometryError, MemoryError):  # the level itself is built: it refines as before
            return None

    def _collect(self, job: _Job, name: str, view: View4, translation: np.ndarray, now: float
                 ) -> str | None:
        """Install a finished build when it is still what the view needs; why it failed."""
        try:
            level = job.future.result()
        except Exception as exc:  # noqa: BLE001 - a failed build (even MemoryError) must not
            # stop the frames: the level in use stays, and this object is asked for no more
            shown = self._level
            if shown is not None and job.order.name == shown.name:
                self._lod_failed.add(shown.name)
                return (f"level of detail of {shown.name!r}: {exc}; keeping resolution "
                        f"{shown.resolution}")
            return str(exc)
        shown = self._level
        if level.name != name:
            return None  # the view asks for another object now
        other_level = shown is not None and shown.name == name \
            and level.resolution != shown.resolution
        if other_level and self.policy.detailed(name):
            # built for a view (or displays) that moved on: the next order is for this one; a
            # quick mesh gives way to any level but one the displays cannot draw, unless it is
            # fewer cells than the one they draw now
            if self.policy.over_budget(level, now) and level.cells >= shown.cells:
                return None
            if not shown.quick and self.policy.wanted(
                    level, self._needed(level, view, translation), now) is not None:
                return None
        if other_level:
            self.stats.lod_builds += 1
        self._level, self._installed_at = level, now
        return None

    def _stats(self, view: View4, translation: np.ndarray) -> None:
        level = self._level
        # a quick mesh is provisional too: its level is on the way (or waits for a display)
        self.stats.building = self._job is not None or (level is not None and level.quick)
        if level is None:
            return
        needed = self._needed(level, view, translation)
        self.stats.resolution = level.resolution
        self.stats.cells = level.cells
        self.stats.error_px = self.policy.error_px(level.shape.error, needed)
        self.stats.bound = self.policy.bound(level, needed)
