"""The scene: one 4D object seen through the mapping's output, as display-protocol updates.

`Scene.update(MappingOutput)` returns a `SceneUpdate`: the `mesh` messages a screen needs before
this frame (new topology) and one `ObjectUpdate` per part. It recomputes geometry only when the
4D result can differ (view frame, mode, eye distance, slice depth, object, its 4D transform,
lighting, level of detail); a change of rotation3 / scale alone is a new transform, no geometry.
While the topology holds (a projection without near clipping keeps the input's cells) only
positions (and per-vertex intensity / depth) travel; a slice has new topology whenever it moves.

Parts. A shape's meshes ("solid" tetrahedra, "faces" triangles, "edges" segments) become objects
with stable ids (the part names). Projection draws the faces and edges of a polytope, or the
triangles of the tetrahedra when the shape has no faces part (a screen draws triangles, and the
boundary of a closed 3-manifold's tetrahedra is empty); slicing cuts every part (tetrahedra to
the section's triangles, triangles to its outline, edges to points).

Level of detail. For smooth objects the scene takes the coarsest resolution whose stated error
(the registry's bound, in object units) maps to less than `max_error_px` on the largest wall:
px = error * magnification * scale * unit_m * px_per_m, magnification R / (R - r) for a
perspective projection from distance R of an object of radius r (1 for a slice). A coarser mesh
is taken again only once it would be 4x finer than needed (hysteresis: no flicker); the finer
one aims `lod_margin` under the bound and is started before the bound is crossed; never
more than `max_cells` cells (then the error achieved is reported, above the bound). Given a
`builder` (an executor: the server's), a new level of detail of the object in use is searched
for and built there, with its normals, faces, light preparation and slice index, while the
current mesh keeps being drawn; it is swapped in at the first update after it is ready (a 384k
cell 3-sphere takes 1.5 s to build, a 1M cell superquadric 7 s: screens would freeze that long).
A new object is then shown at once with a quick mesh of about QUICK_CELLS cells until its level
is ready.

Light. 4D light (Hanson & Heng Eq. 3 + 6 via `server.fourd.lighting.shade`) needs tetrahedra:
the base mesh's normals are computed once; a projection lights the base mesh with the eye and
the light moved into the object's own coordinates (the terms are dot products and lengths, which
a rigid motion keeps), so no moved copy of the vertices or normals is built per frame; for
slices the normal components ride along as interpolated scalars. Faces and edges are coloured by
4D depth.

What travels. A part keeps only the vertices its cells use: a polytope's faces and edges share
the solid's vertex array, most of it interior (tesseract res 20: the faces use 9288 of 64160
vertices, the edges 624), and a screen draws no vertex that no cell names.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Executor, Future, TimeoutError
from dataclasses import dataclass, replace

import numpy as np

from protocol.display import Mesh, ObjectUpdate
from server.fourd.cues import SLICE_CUE, cue_range, shape_cue
from server.fourd.lighting import (
    LightingParams,
    ShadingPoints,
    shade,
    shade_points,
    toward_light_across,
)
from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import lit_part
from server.fourd.products import matmul_rows
from server.fourd.projection import project
from server.fourd.shadows import SHADOW_RGB, shadow_behind
from server.fourd.shapes import registry
from server.fourd.shapes.base import Shape
from server.fourd.slicing import SliceIndex, slice_mesh
from server.fourd.view import View4
from server.mapping.output import MappingOutput
from server.scene_config import SceneConfig, SceneError

#: The normal components that ride through slicing as scalars (then lit at the cut points).
_NORMAL_SCALARS = ("_n0", "_n1", "_n2", "_n3")
#: The light modes, as Hanson & Heng define them (the `L` key cycles them): none; diffuse 4D
#: light (Eq. 3); diffuse + specular (Eq. 3 + 6); diffuse with the object's 4D shadow (Eq. 2)
#: on a shadow hyperplane; and the comparison: two-sided 3D light on the projected surface,
#: computed by the screens.
LIGHT_MODES = ("off", "diffuse", "specular", "shadows", "3d")
_LIT = ("diffuse", "specular", "shadows")
#: The scalar of 4D occlusion (`Scene._facing`): a screen draws a projected solid only where
#: it is positive, the sheet nearer the 4D eye.
FACING = "4D facing"
#: The shadow's opacity (its grey is `shadows.SHADOW_RGB`; Hanson & Heng Figs. 4-5): a surface's
#: shadow is one semi-transparent film; a solid's is many stacked faces, each faint, so that
#: together they build the "darkened, smokelike cloud" the paper describes.
SHADOW_FILM_ALPHA = 110
SHADOW_CLOUD_ALPHA = 14


#: Cells of the mesh a new object shows at once while its level of detail is built beside it.
QUICK_CELLS = 30_000
#: Hidden parts of a previous object keep being told "invisible" this many frames, so that a
#: screen which skipped frames still hides them.
_HIDE_FRAMES = 160


def _image_turn(view: View4) -> np.ndarray:
    """The 3D turn the screens give the image: the hands' rotation3 after the presentation."""
    return np.asarray(view.rotation3, dtype=np.float64) @ PRESENTATION_TURN


def _presentation_turn(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """A turn about the room's +y by yaw, after one about +x by pitch."""
    y, p = math.radians(yaw_deg), math.radians(pitch_deg)
    turn_y = np.array([[math.cos(y), 0.0, math.sin(y)], [0.0, 1.0, 0.0],
                       [-math.sin(y), 0.0, math.cos(y)]])
    turn_x = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)],
                       [0.0, math.sin(p), math.cos(p)]])
    return turn_y @ turn_x


#: The 3D image is shown turned a little, as in the papers' figures: seen straight on, the
#: tesseract's projection is a flat square in a square; turned, a cube within a cube with
#: depth (Murata Fig. 7). The hands' rotation3 turns it further.
PRESENTATION_TURN = _presentation_turn(-30.0, 20.0)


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
    error_px: float = 0.0  # the on-screen error of the mesh in use, at the last recompute
    cells: int = 0
    building: bool = False  # a level of detail is being built in the background
    lod_builds: int = 0  # levels of detail built in the background and swapped in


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


def _used_only(mesh: Mesh4, normals: np.ndarray | None) -> tuple[Mesh4, np.ndarray | None]:
    """The mesh (and its normals) restricted to the vertices its cells use, cells renumbered."""
    used = np.unique(mesh.cells)
    if len(used) == len(mesh.vertices):
        return mesh, normals
    renumber = np.zeros(len(mesh.vertices), dtype=mesh.cells.dtype)
    renumber[used] = np.arange(len(used), dtype=mesh.cells.dtype)
    scalars = {k: np.ascontiguousarray(v[used]) for k, v in mesh.scalars.items()}
    own = None if mesh.normals is None else np.ascontiguousarray(mesh.normals[used])
    kept = Mesh4.trusted(np.ascontiguousarray(mesh.vertices[used]), renumber[mesh.cells],
                         scalars, own, mesh.name)
    return kept, None if normals is None else np.ascontiguousarray(normals[used])


def _rigid(rotation: np.ndarray) -> bool:
    """Whether the object rotation is orthonormal (then lighting can run in object space)."""
    return bool(np.allclose(rotation @ rotation.T, np.eye(4), atol=1e-9))


def _unique_faces(tets: np.ndarray) -> np.ndarray:
    """Every triangle of a tetrahedral mesh once (shared faces kept once, oriented as first met)."""
    faces = np.concatenate([tets[:, [0, 2, 1]], tets[:, [0, 1, 3]], tets[:, [0, 3, 2]],
                            tets[:, [1, 2, 3]]])
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return faces[np.sort(first)]


@dataclass
class _Part:
    """A part of the shape as the scene keeps it: base mesh (with normal scalars), caches."""

    name: str
    base: Mesh4
    normals: np.ndarray | None  # (N, 4) base normals, for tetrahedra
    index: SliceIndex | None = None
    faces: np.ndarray | None = None  # projection cells when the part is tetrahedra
    shading: ShadingPoints | None = None  # base vertices and normals, prepared for the light


class Scene:
    """Mapping outputs in, display-protocol updates out; see the module docstring."""

    def __init__(self, config: SceneConfig | None = None, builder: Executor | None = None
                 ) -> None:
        self.config = config or SceneConfig()
        self._builder = builder
        # (object name, future of (resolution, cap, shape, parts)): a level of detail being
        # built on the builder
        self._pending: tuple[str, Future] | None = None
        self._lod_failed: set[str] = set()  # objects whose background build failed
        self.stats = SceneStats()
        self._shapes: dict[tuple[str, int | None], Shape] = {}
        self._parts: dict[str, _Part] = {}
        self._shape: Shape | None = None
        self._cue_range: tuple[float, float] | None = None  # the shape cue's values
        self._name: str | None = None
        self._refused: set[str] = set()  # objects that could not be built: the last one stays
        self._revision: dict[str, int] = {}
        self._cells: dict[str, np.ndarray] = {}  # the cells screens hold, per object id
        self._hidden: dict[str, int] = {}  # object id -> frames left to send "invisible"
        self._key: tuple | None = None
        self._objects: list[ObjectUpdate] = []
        self._geometry: dict[str, Mesh3] = {}
        self._capped: dict[str, int] = {}  # finest resolution the cell budget allows
        # per object: (default resolution, its cells, its error), the level of detail's yardstick
        self._references: dict[str, tuple[int, int, float]] = {}
        self._errors: dict[tuple[str, int], float] = {}  # stated error per (object, resolution)
        self._radii: dict[int, tuple[Shape, tuple[float, float]]] = {}
        # file objects (`file:NAME`), read by whoever may read files (the server), never here
        self._files: dict[str, Shape] = {}

    # ------------------------------------------------------------------ public

    @property
    def shape(self) -> Shape | None:
        """The shape in use (after the first update)."""
        return self._shape

    @property
    def geometry(self) -> dict[str, Mesh3]:
        """The 3D meshes of the last recompute, per object id (object-local coordinates)."""
        return dict(self._geometry)

    def update(self, out: MappingOutput) -> SceneUpdate:
        """The scene for one MappingOutput (view, object transform, drawing mode, lighting)."""
        t0 = time.perf_counter()
        self.stats.updates += 1
        view: View4 = out.view
        name = out.object_name or self.config.object_name
        light = self.light_mode(out.lighting)
        rotation = np.asarray(out.object_rotation, dtype=np.float64)
        translation = np.asarray(out.object_translation, dtype=np.float64)
        refused = None
        if name in self._refused:
            name = self._name  # type: ignore[assignment]
        try:
            self._select(name, view, translation)
        except SceneError as exc:
            if self._shape is None or name == self._name:
                raise  # nothing else to show, or the object shown itself failed
            self._refused.add(name)
            refused, name = (name, str(exc)), self._name
            self._select(name, view, translation)
        key = (name, self.stats.resolution, view.mode, view.frame.tobytes(),
               float(view.eye_distance), float(view.slice_depth), rotation.tobytes(),
               translation.tobytes(), light, out.draw_mode, out.occlusion,
               # a viewer-fixed light shades anew as the hands turn the 3D image
               view.rotation3.tobytes() if self._viewer_lit(view, light) else None)
        meshes: dict[str, Mesh] = {}
        recomputed = key != self._key
        if recomputed:
            self._geometry = self.compute(view, rotation, translation, light, out.occlusion)
            meshes = self._objects_for(view, out.draw_mode, light)
            self._key = key
            self.stats.recomputed += 1
        else:
            self.stats.transform_only += 1
        transform = self.room_transform(view)
        objects = [self._with_transform(o, transform, recomputed) for o in self._objects]
        objects += self._hide_updates()
        ms = (time.perf_counter() - t0) * 1000.0
        if recomputed:
            self.stats.last_compute_ms = ms
        return SceneUpdate(meshes, objects, recomputed, ms, refused)

    def needs_rebuild(self, out: MappingOutput) -> bool:
        """Whether `update(out)` will build something (a shape, a slice index, projection faces,
        a new level of detail): a cheap forecast, so the caller can run that frame off the loop.
        """
        name = out.object_name or self.config.object_name
        shape = self._shape
        if shape is None or name != self._name:
            return True
        view = out.view
        for part in self._shown_parts(view.mode):
            if view.mode == "slice" and part.index is None and part.base.cell_size >= 2:
                return True
            if view.mode == "projection" and part.base.cell_size == 4 and part.faces is None:
                return True
        spec = registry.SPECS.get(name)
        if self.config.resolution is not None or spec is None or not spec.smooth:
            return False
        if self._builder is not None:
            return False  # a new level of detail is built on the builder, not in the frame
        translation = np.asarray(out.object_translation, dtype=np.float64)
        needed = self.required_error(view, self._radius(shape) + float(np.linalg.norm(
            translation)))
        return self._wants_other_level(shape, name, needed)

    def compute(self, view: View4, rotation: np.ndarray | None = None,
                translation: np.ndarray | None = None, light: str = "diffuse",
                occlusion: bool = False) -> dict[str, Mesh3]:
        """The 3D meshes (object-local image coordinates) of every shown part for this view.

        Equal, up to rounding, to projecting or slicing the object moved by (rotation,
        translation) with the geometry core directly. `occlusion`: a projected solid also
        carries FACING, where the screens cut away its farther sheet.
        """
        rotation = np.eye(4) if rotation is None else rotation
        translation = np.zeros(4) if translation is None else translation
        if self._shape is None:
            self._select(self.config.object_name, view, translation)
        out: dict[str, Mesh3] = {}
        for part in self._shown_parts(view.mode):
            if view.mode == "slice":
                out[part.name] = self._slice_part(part, view, rotation, translation, light)
            else:
                out[part.name] = self._project_part(part, view, rotation, translation, light,
                                                    occlusion)
                if light == "shadows" and part.base.cell_size >= 2:
                    shadow = self._shadow_part(part, view, rotation, translation)
                    out[shadow.name] = shadow
        return out

    def unit_m(self, mode: str) -> float:
        """Room metres per object unit at scale 1 for the shape in use: the file's size_m, or
        what brings the object's largest extent in `mode` to `object_radius_m`. A slice lies
        within the object's radius r (of 90 % of its vertices); a perspective projection from
        distance R reaches at most r R / sqrt(R^2 - r^2) (the widest point sits at
        n . P = r^2 / R), over every view."""
        cfg = self.config
        if cfg.size_m is not None:
            return cfg.size_m
        r = self._radii_of(self._shape)[1] if self._shape is not None else 1.0
        if r <= 0:
            return cfg.object_radius_m
        extent = r
        if mode == "projection":
            extent = r / math.sqrt(1.0 - min(r / cfg.reference_eye_distance, 0.95) ** 2)
        return cfg.object_radius_m / extent

    def room_transform(self, view: View4) -> np.ndarray:
        """Object-local image coordinates -> room metres: centre + unit * scale * rotation3
        * the presentation turn."""
        m = np.eye(4)
        m[:3, :3] = (self.unit_m(view.mode) * float(view.scale)) * _image_turn(view)
        m[:3, 3] = self.config.center_m
        return m

    def required_error(self, view: View4, radius: float) -> float:
        """The object-unit error that maps to max_error_px on the largest wall for this view."""
        cfg = self.config
        mag = 1.0
        if view.mode == "projection":
            eye = float(view.eye_distance)
            # Points nearer the eye are magnified more; clipping caps the factor at 1 / 1 %.
            mag = eye / max(eye - radius, 0.01 * eye)
        return cfg.max_error_px / (mag * float(view.scale) * self.unit_m(view.mode)
                                   * cfg.px_per_m)

    def error_px(self, error: float, view: View4, radius: float) -> float:
        """An object-unit error in pixels on the largest wall for this view."""
        return error * self.config.max_error_px / self.required_error(view, radius)

    @property
    def object_name(self) -> str:
        """The object shown (the configured one before the first update)."""
        return self._name or self.config.object_name

    def add_file_object(self, name: str, shape: Shape) -> None:
        """Make a file object (`file:NAME`, already read) showable; the four newest are kept."""
        self._files.pop(name, None)
        self._refused.discard(name)  # read now: it may be shown
        while len(self._files) >= 4:
            oldest = next(iter(self._files))
            if oldest == self._name and len(self._files) > 1:
                self._files[oldest] = self._files.pop(oldest)  # in use: keep, drop the next
                continue
            del self._files[oldest]
        self._files[name] = shape

    def has_file_object(self, name: str) -> bool:
        """Whether `add_file_object` gave the scene this file object."""
        return name in self._files

    # ------------------------------------------------------------------ level of detail

    def _build(self, name: str, resolution: int | None) -> Shape:
        if name.startswith("file:"):
            try:
                return self._files[name]
            except KeyError:
                raise SceneError(f"object {name!r} was not read") from None
        key = (name, resolution)
        shape = self._shapes.get(key)
        if shape is None:
            try:
                shape = registry.build(name, resolution, **self.config.params) \
                    if name == self.config.object_name else registry.build(name, resolution)
            except GeometryError as exc:
                raise SceneError(str(exc)) from exc
            self._remember(key, shape)
        return shape

    def _remember(self, key: tuple[str, int | None], shape: Shape) -> None:
        """Keep a built shape for reuse (the six newest)."""
        if len(self._shapes) >= 6:
            self._shapes.pop(next(iter(self._shapes)))
        self._shapes[key] = shape

    def _select(self, name: str, view: View4, translation: np.ndarray) -> None:
        """Pick the object's resolution for this view; rebuild the parts when it changes."""
        cfg = self.config
        shape = self._shape
        spec = registry.SPECS.get(name)
        detailed = cfg.resolution is None and spec is not None and spec.smooth
        if shape is None or name != self._name:
            if detailed and self._builder is not None:
                # a new object is shown at once, coarse; its level of detail follows from the
                # builder (the right level can take seconds to build: screens would wait)
                self._pending = None
                shape = self._build(name, self._quick_resolution(name, spec))
                self._use(name, shape)
            else:
                shape = self._build(name, cfg.resolution)
        radius = self._radius(shape) + float(np.linalg.norm(translation))
        if detailed:
            needed = self.required_error(view, radius)
            aim = needed / cfg.lod_margin
            wants = self._wants_other_level(shape, name, needed)
            if name != self._name or self._builder is None:
                if wants or name != self._name:
                    shape = self._build(name, self._resolution_for(name, aim, spec))
            elif wants and name not in self._lod_failed:
                shape = self._from_builder(name, needed, aim, spec, view.mode)
            else:
                self._pending = None  # the view came back: whatever is being built is moot
        if shape is not self._shape:
            self._use(name, shape)
        self.stats.resolution = shape.resolution
        self.stats.error_px = self.error_px(shape.error, view, radius)
        self.stats.building = self._pending is not None

    def _quick_resolution(self, name: str, spec: registry.ShapeSpec) -> int:
        """A resolution of about QUICK_CELLS cells (extrapolated as n^3 from the coarsest
        mesh), quick to build: what a new object shows while its level of detail builds."""
        cells = max(len(self._build(name, spec.min_resolution).primary.cells), 1)
        n = int(spec.min_resolution * (QUICK_CELLS / cells) ** (1.0 / 3.0))
        return max(spec.min_resolution, min(spec.max_resolution, n))

    def _wants_other_level(self, shape: Shape, name: str, needed: float) -> bool:
        """Whether the mesh in use should be replaced: too coarse (its error past the bound /
        sqrt(lod_margin), so the finer one is under way before the bound itself is crossed;
        unless the cell budget caps it) or too fine (hysteresis times under what a new level
        would aim for)."""
        capped = self._capped.get(name)
        margin = self.config.lod_margin
        too_coarse = shape.error > needed / math.sqrt(margin) and not (
            capped is not None and shape.resolution >= capped)
        return too_coarse or (shape.error * self.config.hysteresis * margin < needed
                              and shape.resolution > 1)

    def _from_builder(self, name: str, needed: float, aim: float, spec: registry.ShapeSpec,
                      mode: str) -> Shape:
        """The shape to draw while a level of detail for the error `aim` (the bound `needed`
        over the margin) is built on the builder: the built one once it is ready (installed
        here) and still right for the bound, else the one in use."""
        pending = self._pending
        if pending is not None and pending[1].done():
            self._pending = None
            try:
                resolution, cap, shape, parts = pending[1].result()
            except Exception as exc:  # noqa: BLE001 - a failed build (even MemoryError) must
                # not stop the frames: keep the mesh in use, ask for no other level of this
                # object again, and say so once
                self._lod_failed.add(pending[0])
                raise SceneError(f"level of detail of {pending[0]!r}: {exc}; keeping "
                                 f"resolution {self._shape.resolution}") from exc
            self._capped[name] = cap
            if pending[0] == name and not self._wants_other_level(shape, name, needed):
                self._remember((name, resolution), shape)
                self._install(name, shape, parts)
                self.stats.lod_builds += 1
                return shape
            pending = None  # built for a view that has moved on: build again for this one
        if pending is None:
            self._pending = (name, self._builder.submit(self._build_level, name, aim, spec,
                                                        mode))
        return self._shape

    def _build_level(self, name: str, needed: float, spec: registry.ShapeSpec, mode: str
                     ) -> tuple[int, int, Shape, dict[str, _Part]]:
        """On the builder: the resolution for `needed`, its shape and parts, prepared for
        `mode` (projection faces and light, or slice indexes); of the scene's state it touches
        only the per-object reference sizes (`_level_for`), never what a frame reads."""
        resolution, cap, shape = self._level_for(name, needed, spec)
        if shape is None:
            params = self.config.params if name == self.config.object_name else {}
            try:
                shape = registry.build(name, resolution, **params)
            except GeometryError as exc:
                raise SceneError(str(exc)) from exc
        parts = self._prepare(shape)
        for part in parts.values():
            if part.base.cell_size == 4 and mode == "projection":
                part.faces = _unique_faces(part.base.cells)
                if part.normals is not None:
                    part.shading = ShadingPoints.of(part.base.vertices, part.normals)
            elif mode == "slice" and part.base.cell_size >= 2:
                part.index = SliceIndex(part.base)
        return resolution, cap, shape, parts

    def wait_for_builds(self, timeout: float | None = None) -> bool:
        """Wait for the level of detail being built (if any); True when none is left pending."""
        pending = self._pending
        if pending is None:
            return True
        try:
            pending[1].result(timeout)
        except TimeoutError:
            return False
        except GeometryError:
            pass  # reported by the update that installs it
        return True

    def _resolution_for(self, name: str, needed: float, spec: registry.ShapeSpec) -> int:
        """The coarsest resolution with error <= needed, within the cell budget (see
        `_level_for`), its cap remembered."""
        resolution, self._capped[name], shape = self._level_for(name, needed, spec)
        if shape is not None:
            self._remember((name, resolution), shape)  # built by the search: not again
        return resolution

    def _level_for(self, name: str, needed: float, spec: registry.ShapeSpec
                   ) -> tuple[int, int, Shape | None]:
        """(The coarsest resolution with error <= needed within the cell budget, that budget's
        finest resolution, the shape at it when the search had to build it to read its error).

        Cells and error are measured at the shape's default resolution and extrapolated (cells
        ~ n^3, error ~ n^-order), then the guess is checked against the registry's stated error
        and moved a step at a time, so a change costs one or two builds. For a surface (cells ~
        n^2) the cube root under-uses the cap, on purpose: a surface projected with the eye
        close is clipped, and a clipped frame resends its topology (the complex graph's clipped
        frames were the slowest of the capacity bench).
        """
        params = self.config.params if name == self.config.object_name else {}
        reference = self._references.get(name)
        if reference is None:  # the default resolution's size and error, measured once
            try:
                ref = self._shapes.get((name, None)) or registry.build(name, None, **params)
            except GeometryError as exc:
                raise SceneError(str(exc)) from exc
            reference = (max(ref.resolution, 1), max(len(ref.primary.cells), 1), ref.error)
            self._references[name] = reference
        n0, cells0, error0 = reference
        cap = int(n0 * (self.config.max_cells / cells0) ** (1.0 / 3.0))
        cap = max(spec.min_resolution, min(spec.max_resolution, cap))
        if error0 <= 0:
            return spec.min_resolution, cap, None
        guess = math.ceil(n0 * (error0 / needed) ** (1.0 / spec.order))
        n = max(spec.min_resolution, min(cap, guess))
        built: dict[int, Shape] = {}
        try:
            while n < cap and self._stated_error(name, n, params, built) > needed:
                n += 1
            while n > spec.min_resolution and \
                    self._stated_error(name, n - 1, params, built) <= needed:
                n -= 1
        except GeometryError as exc:
            raise SceneError(str(exc)) from exc
        return n, cap, built.get(n)

    def _stated_error(self, name: str, resolution: int, params: dict,
                      built: dict[int, Shape]) -> float:
        """The registry's stated error of `name` at `resolution`, remembered; where reading it
        means building the mesh (no cheap `error_of`), the mesh goes into `built` so that the
        level chosen is not built twice."""
        key = (name, resolution)
        error = self._errors.get(key)
        if error is None:
            spec = registry.SPECS[name]
            if spec.error_of is not None:
                error = registry.error_at(name, resolution, **params)
            else:
                shape = self._shapes.get(key) or registry.build(name, resolution, **params)
                for other in [r for r in built if abs(r - resolution) > 1]:
                    del built[other]  # the search moves one step at a time: keep its neighbours
                built[resolution] = shape
                error = shape.error
            self._errors[key] = error
        return error

    def _radius(self, shape: Shape) -> float:
        return self._radii_of(shape)[0]

    def _radii_of(self, shape: Shape) -> tuple[float, float]:
        """(largest, 90th percentile) distance of a shape's vertices from the origin: the
        first bounds errors and clipping; the second sizes the object, so that a spike (the
        pole of 1/z) does not shrink the rest of it to a speck."""
        cached = self._radii.get(id(shape))
        if cached is None or cached[0] is not shape:
            r = np.concatenate([np.sqrt((m.vertices ** 2).sum(axis=1))
                                for m in shape.meshes.values()] or [np.zeros(1)])
            cached = (shape, (float(r.max(initial=0.0)), float(np.percentile(r, 90))))
            if len(self._radii) > 16:
                self._radii.clear()
            self._radii[id(shape)] = cached
        return cached[1]

    def _use(self, name: str, shape: Shape) -> None:
        self._install(name, shape, self._prepare(shape))

    @staticmethod
    def _prepare(shape: Shape) -> dict[str, _Part]:
        """The parts of a shape: base meshes with their normals, only the vertices used."""
        parts = {}
        for part_name, mesh in shape.meshes.items():
            normals = None
            base = mesh
            if mesh.cell_size == 4:
                try:
                    mesh, normals = lit_part(shape, part_name)
                except GeometryError:
                    normals = None
                if normals is not None:
                    scalars = dict(mesh.scalars)
                    scalars.update({k: normals[:, i] for i, k in enumerate(_NORMAL_SCALARS)})
                    base = Mesh4.trusted(mesh.vertices, mesh.cells, scalars, None, mesh.name)
            base, normals = _used_only(base, normals)
            parts[part_name] = _Part(part_name, base, normals)
        return parts

    def _install(self, name: str, shape: Shape, parts: dict[str, _Part]) -> None:
        self._parts = parts
        self._shape = shape
        self._name = name
        self.stats.cells = sum(len(m.cells) for m in shape.meshes.values())
        self._key = None
        cue = shape_cue(shape)
        self._cue_range = cue_range(shape, cue) if cue is not None else None

    def _shown_parts(self, mode: str) -> list[_Part]:
        parts = list(self._parts.values())
        if mode == "projection" and "faces" in self._parts:
            return [p for p in parts if p.base.cell_size != 4]
        return parts

    # ------------------------------------------------------------------ geometry

    def _viewer_lit(self, view: View4, light: str) -> bool:
        """Whether a part shown is lit by a light fixed to the viewer (it turns with rotation3)."""
        return light in _LIT and self.config.light_frame == "view" and any(
            p.normals is not None for p in self._shown_parts(view.mode))

    @staticmethod
    def light_mode(lighting: str) -> str:
        """One of LIGHT_MODES for the mapping's lighting value (older names too)."""
        value = (lighting or "").lower()
        if value in ("off", "none", "flat"):
            return "off"
        if value in LIGHT_MODES:
            return value
        return "diffuse"  # "4d", "on", ...

    def _params(self, light: str, view: View4) -> LightingParams:
        p = self.config.light
        if p.mode != "4d":
            p = LightingParams(mode="4d")
        if light != "specular":
            p = replace(p, specular=0.0)  # Eq. 3 alone
        if self.config.light_frame == "view":
            # viewer -> image: undo the 3D turn the screens give the image (hands, presentation);
            # image -> world: the view frame's rows e1, e2, e3, n
            to_image = np.eye(4)
            to_image[:3, :3] = _image_turn(view)  # rows: l @ turn = turn^T l
            frame = to_image @ np.asarray(view.frame, dtype=np.float64)
            if p.light_pos is not None:
                p = replace(p, light_pos=tuple(np.asarray(p.light_pos) @ frame))
            else:
                p = replace(p, light_dir=tuple(np.asarray(p.light_dir) @ frame))
        return p

    def _project_part(self, part: _Part, view: View4, rotation: np.ndarray,
                      translation: np.ndarray, light: str, occlusion: bool = False) -> Mesh3:
        base = part.base
        cue = shape_cue(self._shape)
        carried = {cue.scalar: base.scalars[cue.scalar]} if cue and cue.scalar in base.scalars \
            else {}  # only the cue rides through the projection
        mesh4 = Mesh4.trusted(base.vertices, base.cells, carried, None, base.name)
        projected = project(mesh4, view, rotation=rotation, translation=translation)
        mesh3 = projected.mesh
        scalars = {"depth": mesh3.scalars["depth4"], **self._cue_scalars(mesh3)}
        cells = mesh3.cells
        if base.cell_size == 4:
            if projected.topology_preserved:
                if part.faces is None:
                    part.faces = _unique_faces(base.cells)
                cells = part.faces
            else:
                cells = _unique_faces(mesh3.cells)
            if part.normals is not None and light in _LIT and projected.topology_preserved:
                scalars["intensity"] = self._shade_base(part, view, rotation, translation, light)
            if part.normals is not None and occlusion and projected.topology_preserved:
                scalars[FACING] = self._facing(part, view, rotation, translation)
        return Mesh3.trusted(mesh3.vertices, cells, scalars, None, mesh3.name)

    @staticmethod
    def _facing(part: _Part, view: View4, rotation: np.ndarray,
                translation: np.ndarray) -> np.ndarray:
        """Per base vertex, the cosine between its outward 4D normal and the line to the 4D eye.

        Hanson & Heng's w-buffer keeps, on each line of sight, the point nearest the eye. On a
        closed solid a line of sight enters through the sheet that faces the eye (FACING > 0)
        and leaves through one that faces away, so cutting the image where FACING < 0 leaves
        exactly the w-buffer's sheet of a convex solid, and of every tube the half of its
        circles toward the eye. A screen interpolates it across each face, so the cut follows
        the fold contour inside the triangles rather than along their edges.
        """
        eye = np.asarray(view.eye_4d, dtype=np.float64)
        points, normals = part.base.vertices, part.normals
        if _rigid(rotation):
            eye = (eye - translation) @ rotation  # the eye moved back into the object's frame
        else:
            points = matmul_rows(points, rotation.T) + translation
            normals = matmul_rows(normals, np.linalg.inv(rotation))  # inverse transpose
        to_eye = eye - points
        dots = np.einsum("ij,ij->i", normals, to_eye)
        lengths = np.linalg.norm(to_eye, axis=1) * np.linalg.norm(normals, axis=1)
        return dots / np.maximum(lengths, 1e-300)

    def _shade_base(self, part: _Part, view: View4, rotation: np.ndarray,
                    translation: np.ndarray, light: str) -> np.ndarray:
        """The part's lighting for the object moved by (rotation, translation), per base vertex.

        A rigid motion x -> R x + t keeps every term of the light (dot products and lengths), so
        the base mesh is lit with the eye and light moved back by its inverse instead.
        """
        params = self._params(light, view)
        eye = np.asarray(view.eye_4d, dtype=np.float64)
        if not _rigid(rotation):
            world = matmul_rows(part.base.vertices, rotation.T) + translation
            return shade(world, matmul_rows(part.normals, rotation.T), eye, params)
        if params.light_pos is not None:
            params = replace(params, light_pos=tuple(
                (np.asarray(params.light_pos, dtype=np.float64) - translation) @ rotation))
        else:
            params = replace(params, light_dir=tuple(
                np.asarray(params.light_dir, dtype=np.float64) @ rotation))
        if part.shading is None:
            part.shading = ShadingPoints.of(part.base.vertices, part.normals)
        return shade_points(part.shading, (eye - translation) @ rotation, params)

    def _slice_part(self, part: _Part, view: View4, rotation: np.ndarray,
                    translation: np.ndarray, light: str) -> Mesh3:
        # Slice the base mesh (whose index is built once) by the hyperplane moved into the
        # object's own coordinates: n.(R x + t) = d  <=>  (R^T n).x = d - n.t.
        frame = np.asarray(view.frame, dtype=np.float64)
        local = View4(frame=frame @ rotation, mode="slice",
                      slice_depth=float(view.slice_depth) - float(frame[3] @ translation))
        if part.index is None and part.base.cell_size >= 2:
            part.index = SliceIndex(part.base)
        mesh3 = slice_mesh(part.base, local, index=part.index)
        vertices = mesh3.vertices + frame[:3] @ translation
        scalars = self._cue_scalars(mesh3)
        if all(k in mesh3.scalars for k in _NORMAL_SCALARS) and light in _LIT and len(vertices):
            n_local = np.stack([mesh3.scalars[k] for k in _NORMAL_SCALARS], axis=1)
            n_world = matmul_rows(n_local, rotation.T)
            n_world /= np.maximum(np.linalg.norm(n_world, axis=1, keepdims=True), 1e-300)
            # The cut points in 4D: frame rows e1, e2, e3 span the section, n at depth d.
            p4 = matmul_rows(vertices, frame[:3]) + float(view.slice_depth) * frame[3]
            params = self._params(light, view)
            n_world = toward_light_across(p4, n_world, frame[3], params)
            scalars["intensity"] = shade(p4, n_world, view.eye_4d, params)
        return Mesh3.trusted(vertices, mesh3.cells, scalars, None, mesh3.name)

    def _cue_scalars(self, mesh3: Mesh3) -> dict[str, np.ndarray]:
        """The shape's own cue scalar, when its paper colours it by one."""
        cue = shape_cue(self._shape)
        if cue is None or cue.scalar not in mesh3.scalars:
            return {}
        return {cue.label: mesh3.scalars[cue.scalar]}

    def _shadow_part(self, part: _Part, view: View4, rotation: np.ndarray,
                     translation: np.ndarray) -> Mesh3:
        """The part's 4D shadow (Eq. 2, `shadows.shadow_behind`), projected like the object: of
        a thickened surface, the bare surface's, a thin film as in Figs. 4-5; its "shadow"
        scalar is the film's opacity."""
        params = self._params("shadows", view)
        source = part.base
        surface = self._shape.surface if self._shape is not None else None
        if surface is not None and part.base.cell_size == 4:
            source = surface
        world = matmul_rows(source.vertices, rotation.T) + translation
        radius = self._radius(self._shape) if self._shape is not None else 1.0
        name = f"{part.name}-shadow"
        shadow = shadow_behind(Mesh4.trusted(world, source.cells, {}, None, name), radius,
                               params.light_pos, params.light_dir, name=name)
        mesh3 = project(shadow, view).mesh
        solid = mesh3.cell_size == 4
        cells = _unique_faces(mesh3.cells) if solid else mesh3.cells
        alpha = (SHADOW_CLOUD_ALPHA if solid else SHADOW_FILM_ALPHA) / 255.0
        return Mesh3.trusted(mesh3.vertices, cells,
                             {"shadow": np.full(len(mesh3.vertices), alpha)}, None, name)

    # ------------------------------------------------------------------ protocol objects

    def _draw_mode(self, mesh: Mesh3, view: View4, draw_mode: str) -> str:
        if draw_mode == "wireframe":
            return "wireframe"
        if mesh.cell_size == 2:
            return "wireframe"
        if mesh.cell_size == 1:
            return "points"
        return "transparent" if view.mode == "projection" else "solid"

    def _colouring(self, mesh3: Mesh3, view: View4, light: str,
                   ) -> tuple[dict[str, np.ndarray], str, tuple[float, float] | None, str]:
        """(scalars to send, coloring, hue range, colour map) of one part: the papers' cues.
        Lit parts carry their intensity; a slice is hued by its depth, a shape with a cue by
        its value (times the light where it is on); the rest by 4D depth."""
        n = len(mesh3.vertices)
        scalars = {}
        if "intensity" in mesh3.scalars:
            scalars["intensity"] = mesh3.scalars["intensity"]
        cue = shape_cue(self._shape)
        if light == "3d":
            return {}, "lit3d", None, "hue"
        if view.mode == "slice":
            scalars[SLICE_CUE.label] = np.full(n, float(view.slice_depth))
            return scalars, "scalar", self.config.slice_depth_range, SLICE_CUE.color_map
        if cue is not None and cue.label in mesh3.scalars:
            scalars[cue.label] = mesh3.scalars[cue.label]
            return scalars, "scalar", self._cue_range, cue.color_map
        if "intensity" in scalars:
            return scalars, "lighting", None, "hue"
        return {"depth": mesh3.scalars["depth"]}, "w_depth", None, "hue"

    def _objects_for(self, view: View4, draw_mode: str, light: str) -> dict[str, Mesh]:
        dtype = np.float16 if self.config.positions_dtype == "float16" else np.float32
        meshes: dict[str, Mesh] = {}
        objects: list[ObjectUpdate] = []
        for oid, mesh3 in self._geometry.items():
            positions = mesh3.vertices.astype(dtype)
            shadow = "shadow" in mesh3.scalars
            if shadow:
                scalars, coloring, color_range, color_map = {}, "flat", None, "hue"
                alpha = np.round(mesh3.scalars["shadow"] * 255).astype(np.uint8)[:, None]
                grey = np.tile(np.asarray(SHADOW_RGB, np.uint8), (len(positions), 1))
                colors = np.hstack([grey, alpha])
            else:
                scalars, coloring, color_range, color_map = self._colouring(mesh3, view, light)
                colors = None
            clip = FACING if FACING in mesh3.scalars else None
            if clip:
                scalars[clip] = mesh3.scalars[clip]
            scalars = {k: np.asarray(v, np.float32) for k, v in scalars.items()}
            held = self._cells.get(oid)
            same = held is not None and (held is mesh3.cells or (
                held.shape == mesh3.cells.shape and np.array_equal(held, mesh3.cells)))
            revision = self._revision.get(oid, 0)
            if not same:
                revision += 1
                self._revision[oid] = revision
                self._cells[oid] = mesh3.cells
                index_dtype = np.uint16 if len(positions) < 65536 else np.uint32
                meshes[oid] = Mesh(object_id=oid, revision=revision,
                                   cells=mesh3.cells.astype(index_dtype), positions=positions,
                                   colors=colors, scalars=scalars, name=mesh3.name)
                self.stats.topology_sent += 1
            objects.append(ObjectUpdate(
                object_id=oid, revision=revision,
                positions=None if not same else positions,
                colors=None if not same else colors,
                scalars={} if not same else scalars,
                draw_mode="transparent" if shadow else self._draw_mode(mesh3, view, draw_mode),
                coloring=coloring, color_map=color_map,
                color_range=None if color_range is None else np.asarray(color_range, float),
                clip_scalar=clip,
            ))
            self._hidden.pop(oid, None)
        for oid in list(self._cells):
            if oid not in self._geometry:
                self._hidden[oid] = _HIDE_FRAMES
                del self._cells[oid]
        self._objects = objects
        return meshes

    def _with_transform(self, obj: ObjectUpdate, transform: np.ndarray,
                        recomputed: bool) -> ObjectUpdate:
        if recomputed:
            return replace(obj, transform=transform)
        return ObjectUpdate(obj.object_id, obj.revision, transform=transform,
                            draw_mode=obj.draw_mode, coloring=obj.coloring,
                            color_range=obj.color_range, color_map=obj.color_map,
                            clip_scalar=obj.clip_scalar)

    def _hide_updates(self) -> list[ObjectUpdate]:
        out = []
        for oid in list(self._hidden):
            out.append(ObjectUpdate(oid, self._revision.get(oid, 0), visible=False))
            self._hidden[oid] -= 1
            if self._hidden[oid] <= 0:
                del self._hidden[oid]
        return out
