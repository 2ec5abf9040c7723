"""A built object ready to draw (`Level`), and its 3D geometry and look for one view.

Parts. A shape's meshes ("solid" tetrahedra, "faces" triangles, "edges" segments) become objects
with stable ids (the part names). Projection draws the faces and edges of a polytope, or the
triangles of the tetrahedra when the shape has no faces part (a screen draws triangles, and the
boundary of a closed 3-manifold's tetrahedra is empty); slicing cuts every part (tetrahedra to
the section's triangles, triangles to its outline, edges to points). `build_level` prepares a
shape once (normals, only the vertices used) and `for_mode` for a view mode (projection faces
and the light's points, or slice indexes): both run on the scene's builder, never in a frame.

Light. 4D light (Hanson & Heng Eq. 3 + 6 via `server.fourd.lighting.shade`) needs tetrahedra:
the base mesh's normals are computed once; a projection lights the base mesh with the eye and
the light moved into the object's own coordinates (the terms are dot products and lengths, which
a rigid motion keeps), so no moved copy of the vertices or normals is built per frame; for
slices the normal components ride along as interpolated scalars. Faces and edges are coloured by
4D depth.

What travels. A part keeps only the vertices its cells use: a polytope's faces and edges share
the solid's vertex array, most of it interior, and a screen draws no vertex that no cell names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from server.fourd.cues import SLICE_CUE, cue_range, shape_cue
from server.fourd.lighting import (
    LightingParams,
    ShadingPoints,
    shade,
    shade_points,
    toward_light_across,
)
from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import NORMAL_SCALARS, lit_part
from server.fourd.products import matmul_rows
from server.fourd.projection import project
from server.fourd.shadows import SHADOW_RGB, shadow_behind
from server.fourd.shapes.base import Shape
from server.fourd.slicing import SliceIndex, slice_mesh
from server.fourd.view import View4
from server.scene_config import SceneConfig

#: The light modes a part is lit in by the server (the rest: "off", and "3d" on the screens).
LIT = ("diffuse", "specular", "shadows")
#: The scalar of 4D occlusion (`Geometry.facing`): a screen draws a projected solid only where
#: it is positive, the sheet nearer the 4D eye.
FACING = "4D facing"
#: The shadow's opacity (its grey is `shadows.SHADOW_RGB`; Hanson & Heng Figs. 4-5): a surface's
#: shadow is one semi-transparent film; a solid's is many stacked faces, each faint, so that
#: together they build the "darkened, smokelike cloud" the paper describes.
SHADOW_FILM_ALPHA = 110
SHADOW_CLOUD_ALPHA = 14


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


def image_turn(view: View4) -> np.ndarray:
    """The 3D turn the screens give the image: the hands' rotation3 after the presentation."""
    return np.asarray(view.rotation3, dtype=np.float64) @ PRESENTATION_TURN


def unique_faces(tets: np.ndarray) -> np.ndarray:
    """Every triangle of a tetrahedral mesh once (shared faces kept once, oriented as first met)."""
    faces = np.concatenate([tets[:, [0, 2, 1]], tets[:, [0, 1, 3]], tets[:, [0, 3, 2]],
                            tets[:, [1, 2, 3]]])
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return faces[np.sort(first)]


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


@dataclass(frozen=True, eq=False)
class Part:
    """A part of the shape as the scene keeps it: base mesh (with normal scalars), and what a
    view mode needs of it, prepared once."""

    name: str
    base: Mesh4
    normals: np.ndarray | None  # (N, 4) base normals, for tetrahedra
    index: SliceIndex | None = None  # slicing
    faces: np.ndarray | None = None  # projection cells when the part is tetrahedra
    shading: ShadingPoints | None = None  # base vertices and normals, prepared for the light


@dataclass(frozen=True, eq=False)
class Level:
    """One object at one resolution, its parts prepared for the view modes in `modes`."""

    name: str
    shape: Shape
    parts: dict[str, Part]
    modes: frozenset[str] = frozenset()
    radius: float = 1.0  # largest vertex distance from the origin: bounds errors and clipping
    # 90th percentile of it: sizes the object, so that a spike (the pole of 1/z) does not
    # shrink the rest of it to a speck
    size_radius: float = 1.0
    cue_range: tuple[float, float] | None = None  # the shape cue's values, where it has one
    cells: int = 0
    finest: int | None = None  # the finest resolution the cell budget allows (smooth objects)
    quick: bool = False  # a new object's first mesh, shown until its level for the view is built
    budget_cells: int | None = None  # the displays' frame budget that set `finest`, if one did
    # where that budget capped the level: the cells of the next finer resolution (what the
    # budget must hold before the level is refined)
    finer_cells: int | None = None

    @property
    def resolution(self) -> int:
        """The shape's resolution."""
        return self.shape.resolution

    def shown(self, mode: str) -> list[Part]:
        """The parts a view mode draws (a projection draws a polytope's faces, not its solid)."""
        parts = list(self.parts.values())
        if mode == "projection" and "faces" in self.parts:
            return [p for p in parts if p.base.cell_size != 4]
        return parts


def build_level(name: str, shape: Shape, mode: str, finest: int | None = None,
                quick: bool = False, budget_cells: int | None = None,
                finer_cells: int | None = None) -> Level:
    """A shape prepared to draw: base meshes with their normals, only the vertices used, and
    what `mode` needs (see `for_mode`)."""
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
                scalars.update({k: normals[:, i] for i, k in enumerate(NORMAL_SCALARS)})
                base = Mesh4.trusted(mesh.vertices, mesh.cells, scalars, None, mesh.name)
        base, normals = _used_only(base, normals)
        parts[part_name] = Part(part_name, base, normals)
    r = np.concatenate([np.sqrt((m.vertices ** 2).sum(axis=1))
                        for m in shape.meshes.values()] or [np.zeros(1)])
    cue = shape_cue(shape)
    level = Level(name, shape, parts, radius=float(r.max(initial=0.0)),
                  size_radius=float(np.percentile(r, 90)),
                  cue_range=cue_range(shape, cue) if cue is not None else None,
                  cells=shape.cells, finest=finest,
                  quick=quick, budget_cells=budget_cells, finer_cells=finer_cells)
    return for_mode(level, mode)


def for_mode(level: Level, mode: str) -> Level:
    """The level with its parts prepared for `mode` too: a projection's faces of tetrahedra and
    their light points, or a slice's indexes."""
    if mode in level.modes:
        return level
    parts = {}
    for name, part in level.parts.items():
        if mode == "projection" and part.base.cell_size == 4:
            part = replace(part, faces=unique_faces(part.base.cells), shading=None
                           if part.normals is None else
                           ShadingPoints.of(part.base.vertices, part.normals))
        elif mode == "slice" and part.base.cell_size >= 2:
            part = replace(part, index=SliceIndex(part.base))
        parts[name] = part
    return replace(level, parts=parts, modes=level.modes | {mode})


class Geometry:
    """A level's 3D geometry (object-local image coordinates) and look for one view."""

    def __init__(self, config: SceneConfig) -> None:
        self.config = config

    # ------------------------------------------------------------------ placement

    def unit_m(self, level: Level | None, mode: str) -> float:
        """Room metres per object unit at scale 1: the file's size_m, or what brings the
        object's largest extent in `mode` to `object_radius_m`. A slice lies within the object's
        radius r (of 90 % of its vertices); a perspective projection from distance R reaches at
        most r R / sqrt(R^2 - r^2) (the widest point sits at n . P = r^2 / R), over every view."""
        cfg = self.config
        if cfg.size_m is not None:
            return cfg.size_m
        r = level.size_radius if level is not None else 1.0
        if r <= 0:
            return cfg.object_radius_m
        extent = r
        if mode == "projection":
            extent = r / math.sqrt(1.0 - min(r / cfg.reference_eye_distance, 0.95) ** 2)
        return cfg.object_radius_m / extent

    def room_transform(self, level: Level | None, view: View4, mode: str | None = None
                       ) -> np.ndarray:
        """Object-local image coordinates -> room metres: centre + unit * scale * rotation3
        * the presentation turn (the unit of `mode`, default the view's)."""
        m = np.eye(4)
        unit = self.unit_m(level, mode or view.mode)
        m[:3, :3] = (unit * float(view.scale)) * image_turn(view)
        m[:3, 3] = self.config.center_m
        return m

    # ------------------------------------------------------------------ light

    def viewer_lit(self, level: Level, view: View4, light: str) -> bool:
        """Whether a part shown is lit by a light fixed to the viewer (it turns with rotation3)."""
        return light in LIT and self.config.light_frame == "view" and any(
            p.normals is not None for p in level.shown(view.mode))

    def light_params(self, light: str, view: View4) -> LightingParams:
        """The configured light for a light mode, moved into the 4D world for this view."""
        p = self.config.light
        if p.mode != "4d":
            p = LightingParams(mode="4d")
        if light != "specular":
            p = replace(p, specular=0.0)  # Eq. 3 alone
        if self.config.light_frame == "view":
            # viewer -> image: undo the 3D turn the screens give the image (hands, presentation);
            # image -> world: the view frame's rows e1, e2, e3, n
            to_image = np.eye(4)
            to_image[:3, :3] = image_turn(view)  # rows: l @ turn = turn^T l
            frame = to_image @ np.asarray(view.frame, dtype=np.float64)
            if p.light_pos is not None:
                p = replace(p, light_pos=tuple(np.asarray(p.light_pos) @ frame))
            else:
                p = replace(p, light_dir=tuple(np.asarray(p.light_dir) @ frame))
        return p

    # ------------------------------------------------------------------ geometry

    def compute(self, level: Level, view: View4, rotation: np.ndarray, translation: np.ndarray,
                light: str = "diffuse", occlusion: bool = False) -> dict[str, Mesh3]:
        """The 3D meshes of every shown part for this view, per object id.

        Equal, up to rounding, to projecting or slicing the object moved by (rotation,
        translation) with the geometry core directly. `occlusion`: a projected solid also
        carries FACING, where the screens cut away its farther sheet.
        """
        out: dict[str, Mesh3] = {}
        for part in level.shown(view.mode):
            if view.mode == "slice":
                out[part.name] = self._slice_part(level, part, view, rotation, translation,
                                                  light)
            else:
                out[part.name] = self._project_part(level, part, view, rotation, translation,
                                                    light, occlusion)
                if light == "shadows" and part.base.cell_size >= 2:
                    shadow = self._shadow_part(level, part, view, rotation, translation)
                    out[shadow.name] = shadow
        return out

    def _project_part(self, level: Level, part: Part, view: View4, rotation: np.ndarray,
                      translation: np.ndarray, light: str, occlusion: bool) -> Mesh3:
        base = part.base
        cue = shape_cue(level.shape)
        carried = {cue.scalar: base.scalars[cue.scalar]} if cue and cue.scalar in base.scalars \
            else {}  # only the cue rides through the projection
        mesh4 = Mesh4.trusted(base.vertices, base.cells, carried, None, base.name)
        projected = project(mesh4, view, rotation=rotation, translation=translation)
        mesh3 = projected.mesh
        scalars = {"depth": mesh3.scalars["depth4"], **self._cue_scalars(level, mesh3)}
        cells = mesh3.cells
        if base.cell_size == 4:
            kept = projected.topology_preserved
            cells = part.faces if kept and part.faces is not None else unique_faces(mesh3.cells)
            if part.normals is not None and light in LIT and kept:
                scalars["intensity"] = self._shade_base(part, view, rotation, translation, light)
            if part.normals is not None and occlusion and kept:
                scalars[FACING] = self.facing(part, view, rotation, translation)
        return Mesh3.trusted(mesh3.vertices, cells, scalars, None, mesh3.name)

    @staticmethod
    def facing(part: Part, view: View4, rotation: np.ndarray,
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

    def _shade_base(self, part: Part, view: View4, rotation: np.ndarray,
                    translation: np.ndarray, light: str) -> np.ndarray:
        """The part's lighting for the object moved by (rotation, translation), per base vertex.

        A rigid motion x -> R x + t keeps every term of the light (dot products and lengths), so
        the base mesh is lit with the eye and light moved back by its inverse instead.
        """
        params = self.light_params(light, view)
        eye = np.asarray(view.eye_4d, dtype=np.float64)
        if not _rigid(rotation) or part.shading is None:
            world = matmul_rows(part.base.vertices, rotation.T) + translation
            return shade(world, matmul_rows(part.normals, rotation.T), eye, params)
        if params.light_pos is not None:
            params = replace(params, light_pos=tuple(
                (np.asarray(params.light_pos, dtype=np.float64) - translation) @ rotation))
        else:
            params = replace(params, light_dir=tuple(
                np.asarray(params.light_dir, dtype=np.float64) @ rotation))
        return shade_points(part.shading, (eye - translation) @ rotation, params)

    def _slice_part(self, level: Level, part: Part, view: View4, rotation: np.ndarray,
                    translation: np.ndarray, light: str) -> Mesh3:
        # Slice the base mesh (whose index is built once) by the hyperplane moved into the
        # object's own coordinates: n.(R x + t) = d  <=>  (R^T n).x = d - n.t.
        frame = np.asarray(view.frame, dtype=np.float64)
        local = View4(frame=frame @ rotation, mode="slice",
                      slice_depth=float(view.slice_depth) - float(frame[3] @ translation))
        mesh3 = slice_mesh(part.base, local, index=part.index)
        vertices = mesh3.vertices + frame[:3] @ translation
        scalars = self._cue_scalars(level, mesh3)
        if all(k in mesh3.scalars for k in NORMAL_SCALARS) and light in LIT and len(vertices):
            n_local = np.stack([mesh3.scalars[k] for k in NORMAL_SCALARS], axis=1)
            n_world = matmul_rows(n_local, rotation.T)
            n_world /= np.maximum(np.linalg.norm(n_world, axis=1, keepdims=True), 1e-300)
            # The cut points in 4D: frame rows e1, e2, e3 span the section, n at depth d.
            p4 = matmul_rows(vertices, frame[:3]) + float(view.slice_depth) * frame[3]
            params = self.light_params(light, view)
            n_world = toward_light_across(p4, n_world, frame[3], params)
            scalars["intensity"] = shade(p4, n_world, view.eye_4d, params)
        return Mesh3.trusted(vertices, mesh3.cells, scalars, None, mesh3.name)

    @staticmethod
    def _cue_scalars(level: Level, mesh3: Mesh3) -> dict[str, np.ndarray]:
        """The shape's own cue scalar, when its paper colours it by one."""
        cue = shape_cue(level.shape)
        if cue is None or cue.scalar not in mesh3.scalars:
            return {}
        return {cue.label: mesh3.scalars[cue.scalar]}

    def _shadow_part(self, level: Level, part: Part, view: View4, rotation: np.ndarray,
                     translation: np.ndarray) -> Mesh3:
        """The part's 4D shadow (Eq. 2, `shadows.shadow_behind`), projected like the object: of
        a thickened surface, the bare surface's, a thin film as in Figs. 4-5; its "shadow"
        scalar is the film's opacity."""
        params = self.light_params("shadows", view)
        source = part.base
        surface = level.shape.surface
        if surface is not None and part.base.cell_size == 4:
            source = surface
        world = matmul_rows(source.vertices, rotation.T) + translation
        name = f"{part.name}-shadow"
        shadow = shadow_behind(Mesh4.trusted(world, source.cells, {}, None, name), level.radius,
                               params.light_pos, params.light_dir, name=name)
        mesh3 = project(shadow, view).mesh
        solid = mesh3.cell_size == 4
        cells = unique_faces(mesh3.cells) if solid else mesh3.cells
        alpha = (SHADOW_CLOUD_ALPHA if solid else SHADOW_FILM_ALPHA) / 255.0
        return Mesh3.trusted(mesh3.vertices, cells,
                             {"shadow": np.full(len(mesh3.vertices), alpha)}, None, name)

    # ------------------------------------------------------------------ look

    def look(self, level: Level, mesh3: Mesh3, view: View4, light: str, draw_mode: str
             ) -> Look:
        """How one part is drawn: the papers' cues as colours and scalars, its draw mode."""
        if "shadow" in mesh3.scalars:
            alpha = np.round(mesh3.scalars["shadow"] * 255).astype(np.uint8)[:, None]
            grey = np.tile(np.asarray(SHADOW_RGB, np.uint8), (len(mesh3.vertices), 1))
            return Look({}, "flat", None, "hue", "transparent", colors=np.hstack([grey, alpha]))
        scalars, coloring, color_range, color_map = self._colouring(level, mesh3, view, light)
        clip = FACING if FACING in mesh3.scalars else None
        if clip:
            scalars[clip] = mesh3.scalars[clip]
        return Look({k: np.asarray(v, np.float32) for k, v in scalars.items()}, coloring,
                    color_range, color_map, _draw_mode(mesh3, view, draw_mode), clip_scalar=clip)

    def _colouring(self, level: Level, mesh3: Mesh3, view: View4, light: str,
                   ) -> tuple[dict[str, np.ndarray], str, tuple[float, float] | None, str]:
        """(scalars to send, coloring, hue range, colour map) of one part: the papers' cues.
        Lit parts carry their intensity; a slice is hued by its depth, a shape with a cue by
        its value (times the light where it is on); the rest by 4D depth."""
        n = len(mesh3.vertices)
        scalars = {}
        if "intensity" in mesh3.scalars:
            scalars["intensity"] = mesh3.scalars["intensity"]
        cue = shape_cue(level.shape)
        if light == "3d":
            return {}, "lit3d", None, "hue"
        if view.mode == "slice":
            scalars[SLICE_CUE.label] = np.full(n, float(view.slice_depth))
            return scalars, "scalar", self.config.slice_depth_range, SLICE_CUE.color_map
        if cue is not None and cue.label in mesh3.scalars:
            scalars[cue.label] = mesh3.scalars[cue.label]
            return scalars, "scalar", level.cue_range, cue.color_map
        if "intensity" in scalars:
            return scalars, "lighting", None, "hue"
        return {"depth": mesh3.scalars["depth"]}, "w_depth", None, "hue"


def _draw_mode(mesh: Mesh3, view: View4, draw_mode: str) -> str:
    if draw_mode == "wireframe" or mesh.cell_size == 2:
        return "wireframe"
    if mesh.cell_size == 1:
        return "points"
    return "transparent" if view.mode == "projection" else "solid"


@dataclass(frozen=True)
class Look:
    """How one object is drawn, apart from its geometry: what `ObjectUpdate` says of it."""

    scalars: dict[str, np.ndarray]
    coloring: str
    color_range: tuple[float, float] | None
    color_map: str
    draw_mode: str
    colors: np.ndarray | None = None  # per-vertex RGBA, where the coloring is "flat"
    clip_scalar: str | None = None
