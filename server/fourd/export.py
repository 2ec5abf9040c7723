"""One projection or section of an object, as 3D geometry files: OBJ and PLY writers and the
pipeline behind `hypercave export`.

Writers take Mesh3 parts: triangles become faces, segments become lines (OBJ `l`, PLY `edge`),
points become bare vertices (OBJ `p`); tetrahedra (a projected solid) are written as their
faces, each shared face once. A per-vertex intensity (from the lighting) is written when given
or when a mesh carries the scalar "intensity": PLY gets a float `intensity` (as computed, not
clipped: Eq. 3 + Eq. 6 can reach I_0 + I_1) plus a grey vertex colour (clipped to [0, 1]), OBJ
gets the common `v x y z r g b` colour extension (clipped). Parts that carry the scalars
`COLOR_SCALARS` (red, green, blue in [0, 1]: `export_object(..., color=...)`) are written in
those colours instead of grey, the intensity still beside them in PLY.

Colour (`color`, `hypercave export --color cue|depth|none`): 'cue' is the papers' cue
(`cues`): a slice hued by its depth over the object's extent along the normal, the Gaussian
graph by w, 1/z blue to yellow by x, any other projection by 4D depth; 'depth' is 4D depth for
a projection and slice depth for a slice. Where the object is lit the hue's brightness is the
intensity (clipped to [0, 1]): hue from the cue, brightness from the light, as on the walls.

Light (`export_object(..., light=LightingParams, shadows=...)`, `hypercave export --light
off|diffuse|specular|shadows|3d`, the walls' five modes; '4d' is 'specular'): 4D light lights
the object in 4D before projecting (its 3-manifold parts, thickened first where the object has
none) or lights each section vertex with the 4D normal interpolated to the cut
point (the normals are the scene's, `normals.lit_part`: exact where the object has a closed
form, the tesseract's cubes flat, else averaged); '3d' projects (or slices) first and lights
the 3D result with 3D light (the bare surface of a tube, the paper's comparison; two-sided
from the command, as a one-sided surface has no outside). `shadows` adds the object's 4D
shadow (Eq. 2, `shadows.shadow_behind`) as one more part, projected, in `shadows.SHADOW_RGB`
(the walls' grey). The camera
is the 4D eye (projection) or the 4D eye of the default view, (0, 0, 0, 4) in the slice's frame
(slices).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.display.colormaps import hue_map, scalar_t
from server.fourd.cues import DEPTH_CUE, SLICE_CUE, cue_range, shape_cue
from server.fourd.lighting import (
    INTENSITY,
    LightingParams,
    light_mesh3,
    light_mesh4,
    shade,
    toward_light_across,
)
from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import NORMAL_SCALARS, lit_part, mesh_normals
from server.fourd.projection import project
from server.fourd.refine import ImplicitFunction, moved_implicit, refine_section
from server.fourd.shadows import SHADOW_RGB, shadow_behind
from server.fourd.shapes import build, build_for_error
from server.fourd.slicing import slice_hyperplane
from server.fourd.thicken import thicken
from server.fourd.transforms import frame_from_normal, parse_rotations, transform_mesh
from server.fourd.view import View4

#: Per-vertex colour of a written part, each in [0, 1].
COLOR_SCALARS = ("red", "green", "blue")
COLORS = ("none", "cue", "depth")


@dataclass(frozen=True)
class Combined:
    """Parts merged into one vertex array: triangles, lines, points and optional intensity."""

    vertices: np.ndarray
    triangles: np.ndarray
    lines: np.ndarray
    points: np.ndarray
    intensity: np.ndarray | None
    colors: np.ndarray | None = None  # (N, 3) in [0, 1]


def tetra_faces(cells: np.ndarray) -> np.ndarray:
    """The distinct faces of tetrahedra (each shared face once), wound as in the first cell."""
    faces = np.concatenate([cells[:, [1, 2, 3]], cells[:, [0, 3, 2]], cells[:, [0, 1, 3]],
                            cells[:, [0, 2, 1]]])
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return faces[np.sort(first)]


def combine(meshes: Sequence[Mesh3], intensity: Sequence[np.ndarray | None] | None = None
            ) -> Combined:
    """Merge parts, offsetting indices; intensity per part (or its "intensity" scalar)."""
    verts, tris, lines, points, light, colors = [], [], [], [], [], []
    offset = 0
    want_light = intensity is not None or any("intensity" in m.scalars for m in meshes)
    want_colors = bool(meshes) and all(all(k in m.scalars for k in COLOR_SCALARS)
                                       for m in meshes)
    for i, m in enumerate(meshes):
        cells = m.cells + offset
        k = m.cell_size
        if k == 4:
            tris.append(tetra_faces(cells))
        elif k == 3:
            tris.append(cells)
        elif k == 2:
            lines.append(cells)
        else:
            points.append(cells[:, 0])
        verts.append(m.vertices)
        if want_light:
            value = intensity[i] if intensity is not None else m.scalars.get("intensity")
            value = np.ones(len(m.vertices)) if value is None else np.asarray(value, float)
            if value.shape != (len(m.vertices),):
                raise GeometryError(f"intensity for part {i} must have shape "
                                    f"({len(m.vertices)},), got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise GeometryError(f"intensity for part {i} has non-finite values")
            light.append(value)
        if want_colors:
            colors.append(np.clip(np.stack([m.scalars[k] for k in COLOR_SCALARS], 1), 0, 1))
        offset += len(m.vertices)

    def cat(parts: list, width: int) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros((0, width), dtype=np.int64)

    vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
    if not np.all(np.isfinite(vertices)):
        raise GeometryError("refusing to write non-finite vertex coordinates")
    return Combined(vertices, cat(tris, 3), cat(lines, 2),
                    np.concatenate(points) if points else np.zeros(0, dtype=np.int64),
                    np.concatenate(light) if want_light else None,
                    np.concatenate(colors) if want_colors else None)


def write_obj(path: str | Path, meshes: Sequence[Mesh3],
              intensity: Sequence[np.ndarray | None] | None = None) -> Combined:
    """Write parts as a Wavefront OBJ file (1-based indices)."""
    c = combine(meshes, intensity)
    with open(path, "w", encoding="ascii") as out:
        out.write("# hypercave export\n")
        rgb = _rgb(c)
        if rgb is None:
            np.savetxt(out, c.vertices, fmt="v %.9g %.9g %.9g")
        else:
            np.savetxt(out, np.hstack([c.vertices, rgb]), fmt="v %.9g %.9g %.9g %.6g %.6g %.6g")
        if len(c.triangles):
            np.savetxt(out, c.triangles + 1, fmt="f %d %d %d")
        if len(c.lines):
            np.savetxt(out, c.lines + 1, fmt="l %d %d")
        if len(c.points):
            np.savetxt(out, c.points[:, None] + 1, fmt="p %d")
    return c


def _rgb(c: Combined) -> np.ndarray | None:
    """The colour written per vertex: the parts' colours, else grey by the intensity."""
    if c.colors is not None:
        return c.colors
    if c.intensity is not None:
        return np.repeat(np.clip(c.intensity, 0.0, 1.0)[:, None], 3, axis=1)
    return None


def write_ply(path: str | Path, meshes: Sequence[Mesh3],
              intensity: Sequence[np.ndarray | None] | None = None) -> Combined:
    """Write parts as a binary little-endian PLY file (faces, plus an edge element for lines)."""
    c = combine(meshes, intensity)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", "comment hypercave export",
              f"element vertex {len(c.vertices)}", "property float x", "property float y",
              "property float z"]
    rgb = _rgb(c)
    if c.intensity is not None:
        fields.append(("intensity", "<f4"))
        header.append("property float intensity")
    if rgb is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header += [f"element face {len(c.triangles)}", "property list uchar int vertex_indices"]
    if len(c.lines):
        header += [f"element edge {len(c.lines)}", "property int vertex1", "property int vertex2"]
    header.append("end_header")
    vert = np.zeros(len(c.vertices), dtype=fields)
    vert["x"], vert["y"], vert["z"] = c.vertices.T
    if c.intensity is not None:
        vert["intensity"] = c.intensity
    if rgb is not None:
        vert["red"], vert["green"], vert["blue"] = np.round(rgb * 255).astype(np.uint8).T
    face = np.zeros(len(c.triangles), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = c.triangles
    with open(path, "wb") as out:
        out.write(("\n".join(header) + "\n").encode("ascii"))
        out.write(vert.tobytes())
        out.write(face.tobytes())
        if len(c.lines):
            out.write(c.lines.astype("<i4").tobytes())
    return c


def write_mesh_file(path: str | Path, meshes: Sequence[Mesh3],
                    intensity: Sequence[np.ndarray | None] | None = None) -> Combined:
    """Write OBJ or PLY by the file's suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        return write_obj(path, meshes, intensity)
    if suffix == ".ply":
        return write_ply(path, meshes, intensity)
    raise GeometryError(f"output {path} must end in .obj or .ply")


def parse_vector(text: str, what: str) -> np.ndarray:
    """'a,b,c,d' -> a finite 4-vector."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise GeometryError(f"{what} {text!r} must be four numbers a,b,c,d") from None
    if len(values) != 4 or not np.all(np.isfinite(values)):
        raise GeometryError(f"{what} {text!r} must be four finite numbers a,b,c,d")
    return np.array(values)


def _lit_solids(parts: dict[str, Mesh4]) -> dict[str, Mesh4]:
    """The object's 3-manifold parts, or its other parts thickened when it has none."""
    solids = {k: m for k, m in parts.items() if m.kind == "tetrahedra"}
    return solids or {k: thicken(m) for k, m in parts.items()}


def _shares_vertices(a: Mesh4, b: Mesh4) -> bool:
    return a.vertices.shape == b.vertices.shape and (
        np.shares_memory(a.vertices, b.vertices) or np.array_equal(a.vertices, b.vertices))


def _project_4d_lit(parts: dict[str, Mesh4], view: View4, light: LightingParams,
                    orthographic: bool) -> list[Mesh3]:
    """4D light first, then projection: intensities ride along as a scalar (Eq. 3 + Eq. 6)."""
    lit = {k: light_mesh4(m, view, light) for k, m in _lit_solids(parts).items()}
    # A polytope is drawn by its faces and edges: they take the intensity of the lit solid
    # on the same vertices (the tesseract), else the lit solid itself is drawn
    drawn = []
    for key in ("faces", "edges"):
        m = parts.get(key)
        source = next((s for s in lit.values() if _shares_vertices(s, m)), None) \
            if m is not None else None
        if source is not None:
            scalars = dict(m.scalars, **{INTENSITY: source.scalars[INTENSITY]})
            drawn.append(Mesh4(m.vertices, m.cells, scalars, None, m.name))
    drawn = drawn or list(lit.values())
    return [project(m, view, orthographic=orthographic).mesh for m in drawn]


def _slice_4d_lit(parts: dict[str, Mesh4], normal: np.ndarray, depth: float,
                  light: LightingParams, implicit: ImplicitFunction | None = None
                  ) -> list[Mesh3]:
    """Sections lit at their cut points with the 4D normal interpolated there (renormalised);
    with `implicit`, at their points moved onto the exact object with its exact 4D normal."""
    frame = frame_from_normal(normal)
    eye = 4.0 * frame[3]
    out = []
    for m in _lit_solids(parts).values():
        normals = mesh_normals(m)
        scalars = dict(m.scalars, **{k: normals[:, i] for i, k in enumerate(NORMAL_SCALARS)})
        section = slice_hyperplane(Mesh4(m.vertices, m.cells, scalars, None, m.name), normal,
                                   depth, frame)
        if not len(section.cells):
            continue
        if implicit is not None:
            section = refine_section(section, implicit, frame, depth)
        n4 = np.stack([section.scalars.pop(k) for k in NORMAL_SCALARS], axis=1)
        p4 = section.vertices @ frame[:3] + depth * frame[3]
        if implicit is not None:
            n4 = implicit(p4)[1]
        length = np.linalg.norm(n4, axis=1, keepdims=True)
        n4 = toward_light_across(p4, n4 / np.where(length > 0, length, 1.0), normal, light)
        scalars = dict(section.scalars, **{INTENSITY: shade(p4, n4, eye, light)})
        out.append(Mesh3(section.vertices, section.cells, scalars, None, section.name))
    return out


def export_object(name: str, params: dict, mode: str, *, normal: np.ndarray | None = None,
                  depth: float = 0.0, eye: np.ndarray | None = None, orthographic: bool = False,
                  rotate: str = "", resolution: int | None = None,
                  max_error: float | None = None, light: LightingParams | None = None,
                  exact: bool = False, shadows: bool = False, color: str = "none"
                  ) -> list[Mesh3]:
    """Build an object, rotate it in 4D, then project it (eye, default (0, 0, 0, 4)) or slice it
    (unit normal, default (0, 0, 0, 1), at `depth` along it): the 3D parts to write.

    Projection draws an object's faces and edges where it has them (the tesseract), else its
    main part; slicing cuts every part (cells -> faces, faces -> lines, lines -> points).
    `light` (mode '4d' or '3d') adds the scalar "intensity", `shadows` the 4D shadow's part,
    `color` ('cue', 'depth') the COLOR_SCALARS (see the module docstring).
    `exact` (slices of objects with an exact form): the section's vertices are moved onto the
    object and get its exact normals (`refine.refine_section`); the flat triangles' chord error
    between them remains.
    """
    if exact and mode != "slice":
        raise GeometryError("--exact moves a section's vertices: it needs --mode slice")
    if color not in COLORS:
        raise GeometryError(f"color must be one of {', '.join(COLORS)}, got {color!r}")
    if shadows and (mode != "project" or light is None or light.mode != "4d"):
        raise GeometryError("4D shadows are cast in a projection under 4D light: use "
                            "--mode project with --light shadows")
    if max_error is not None:
        shape = build_for_error(name, max_error, **params)
    else:
        shape = build(name, resolution, **params)
    mode_light = "none" if light is None else light.mode
    transform = parse_rotations(rotate) if rotate else None
    implicit = None
    if exact:
        if shape.implicit is None:
            raise GeometryError(f"{name} has no exact form to move a section onto (--exact: "
                                f"3-sphere, superquadric, gaussian, flat-torus with radius > 0)")
        implicit = shape.implicit if transform is None else moved_implicit(
            shape.implicit, transform.linear, transform.offset)
    meshes = dict(shape.meshes)
    if mode_light == "3d" and shape.surface is not None:
        meshes = {"surface": shape.surface}  # the paper's comparison lights the bare surface
    elif mode_light == "4d":  # the scene's normals (`lit_part`), carried through the rotation
        meshes = {k: lit_part(shape, k)[0] if m.kind == "tetrahedra" else m
                  for k, m in meshes.items()}
    parts = {k: transform_mesh(m, transform) if transform else m for k, m in meshes.items()}
    out: list[Mesh3] = []
    if mode == "project":
        e = np.array([0.0, 0, 0, 4]) if eye is None else np.asarray(eye, dtype=np.float64)
        distance = float(np.linalg.norm(e))
        if distance < 1e-9:
            raise GeometryError("the eye cannot be at the origin")
        view = View4(frame=frame_from_normal(e / distance), eye_distance=distance)
        if mode_light == "4d":
            out = _project_4d_lit(parts, view, light, orthographic)
        else:
            chosen = [parts[k] for k in ("faces", "edges") if k in parts]
            chosen = chosen or [next(iter(parts.values()))]
            out = [project(m, view, orthographic=orthographic).mesh for m in chosen]
        if shadows:
            # of a thickened surface, the bare surface's shadow: a thin film (Figs. 4-5)
            surface = shape.surface
            if surface is not None and transform:
                surface = transform_mesh(surface, transform)
            out += _shadow_parts({"surface": surface} if surface is not None else parts, view,
                                 light, orthographic)
    elif mode == "slice":
        n = np.array([0.0, 0, 0, 1]) if normal is None else np.asarray(normal, dtype=np.float64)
        length = float(np.linalg.norm(n))
        if length < 1e-12:
            raise GeometryError("the slicing normal cannot be zero")
        n = n / length
        view = View4(frame=frame_from_normal(n), mode="slice", slice_depth=depth)
        if mode_light == "4d":
            out = _slice_4d_lit(parts, n, depth, light, implicit)
            if all(m.kind == "tetrahedra" for m in _lit_solids(parts).values()):
                # the other parts' sections (the tesseract's wireframe) come unlit: intensity 1
                for m in parts.values():
                    if m.kind != "tetrahedra":
                        section = slice_hyperplane(m, n, depth)
                        if len(section.cells):
                            out.append(section)
        else:
            for m in parts.values():
                section = slice_hyperplane(m, n, depth)
                if implicit is not None and m.kind == "tetrahedra":  # the object's 3-manifold
                    section = refine_section(section, implicit, view.frame, depth)
                if len(section.cells):
                    out.append(section)
    else:
        raise GeometryError(f"mode must be 'project' or 'slice', got {mode!r}")
    if mode_light == "3d":
        out = [_light3(m, view, light) for m in out]
    if color != "none":
        out = _coloured(out, shape, parts, view, color)
    return out


def _shadow_parts(parts: dict[str, Mesh4], view: View4, light: LightingParams,
                  orthographic: bool) -> list[Mesh3]:
    """The 4D shadows of the solids (or of the surface given), projected, marked by the
    scalar "shadow"."""
    out = []
    casters = parts if "surface" in parts else _lit_solids(parts)
    for key, m in casters.items():
        radius = float(np.linalg.norm(m.vertices, axis=1).max(initial=0.0))
        shadow = shadow_behind(Mesh4(m.vertices, m.cells, name=f"{key}-shadow"), radius,
                               light.light_pos, light.light_dir, name=f"{key}-shadow")
        if len(shadow.cells):
            out.append(project(shadow, view, orthographic=orthographic).mesh)
    return out


def _coloured(out: list[Mesh3], shape, parts: dict[str, Mesh4], view: View4,
              color: str) -> list[Mesh3]:
    """The parts with COLOR_SCALARS: the cue's hue over its range, times the light."""
    cue = shape_cue(shape) if color == "cue" else None
    if view.mode == "slice":
        along = np.concatenate([m.vertices @ view.frame[3] for m in parts.values()])
        lo_hi, color_map = (float(along.min()), float(along.max())), SLICE_CUE.color_map
        values = [np.full(len(m.vertices), float(view.slice_depth)) for m in out]
    elif cue is not None and all(cue.scalar in m.scalars for m in out
                                 if "shadow" not in m.scalars):
        lo_hi, color_map = cue_range(shape, cue), cue.color_map
        values = [m.scalars.get(cue.scalar) for m in out]
    else:
        depth = [m.scalars["depth4"] for m in out if "shadow" not in m.scalars]
        lo_hi = (float(min(d.min(initial=np.inf) for d in depth)),
                 float(max(d.max(initial=-np.inf) for d in depth)))
        color_map = DEPTH_CUE.color_map
        values = [m.scalars.get("depth4") for m in out]
    coloured = []
    for m, v in zip(out, values, strict=True):
        if "shadow" in m.scalars:
            rgb = np.tile(np.asarray(SHADOW_RGB) / 255.0, (len(m.vertices), 1))
        else:
            rgb = hue_map(scalar_t(v, *lo_hi), color_map)
            if INTENSITY in m.scalars:  # hue from the cue, brightness from the light
                rgb = rgb * np.clip(m.scalars[INTENSITY], 0.0, 1.0)[:, None]
        scalars = dict(m.scalars, **{k: rgb[:, i] for i, k in enumerate(COLOR_SCALARS)})
        coloured.append(Mesh3(m.vertices, m.cells, scalars, None, m.name))
    return coloured


def _light3(mesh3: Mesh3, view: View4, light: LightingParams) -> Mesh3:
    """3D light on a drawable result; curves and points (no 3D normal) keep intensity 0."""
    if mesh3.cell_size in (3, 4):
        return light_mesh3(mesh3, view, light)
    return Mesh3(mesh3.vertices, mesh3.cells, dict(mesh3.scalars,
                                                    **{INTENSITY: np.zeros(len(mesh3.vertices))}),
                 None, mesh3.name)
