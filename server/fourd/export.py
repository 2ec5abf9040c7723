"""One projection or section of an object, as 3D geometry files: OBJ and PLY writers and the
pipeline behind `hypercave export`.

Writers take Mesh3 parts: triangles become faces, segments become lines (OBJ `l`, PLY `edge`),
points become bare vertices (OBJ `p`); tetrahedra (a projected solid) are written as their
faces, each shared face once. A per-vertex intensity (from the lighting, in [0, 1]) is written
when given or when a mesh carries the scalar "intensity": PLY gets a float `intensity` plus a
grey vertex colour, OBJ gets the common `v x y z r g b` colour extension.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from server.fourd.mesh import GeometryError, Mesh3
from server.fourd.projection import project
from server.fourd.shapes import build, build_for_error
from server.fourd.slicing import slice_hyperplane
from server.fourd.transforms import frame_from_normal, parse_rotations, transform_mesh
from server.fourd.view import View4


@dataclass(frozen=True)
class Combined:
    """Parts merged into one vertex array: triangles, lines, points and optional intensity."""

    vertices: np.ndarray
    triangles: np.ndarray
    lines: np.ndarray
    points: np.ndarray
    intensity: np.ndarray | None


def tetra_faces(cells: np.ndarray) -> np.ndarray:
    """The distinct faces of tetrahedra (each shared face once), wound as in the first cell."""
    faces = np.concatenate([cells[:, [1, 2, 3]], cells[:, [0, 3, 2]], cells[:, [0, 1, 3]],
                            cells[:, [0, 2, 1]]])
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return faces[np.sort(first)]


def combine(meshes: Sequence[Mesh3], intensity: Sequence[np.ndarray | None] | None = None
            ) -> Combined:
    """Merge parts, offsetting indices; intensity per part (or its "intensity" scalar)."""
    verts, tris, lines, points, light = [], [], [], [], []
    offset = 0
    want_light = intensity is not None or any("intensity" in m.scalars for m in meshes)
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
            light.append(np.clip(value, 0.0, 1.0))
        offset += len(m.vertices)

    def cat(parts: list, width: int) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros((0, width), dtype=np.int64)

    vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
    if not np.all(np.isfinite(vertices)):
        raise GeometryError("refusing to write non-finite vertex coordinates")
    return Combined(vertices, cat(tris, 3), cat(lines, 2),
                    np.concatenate(points) if points else np.zeros(0, dtype=np.int64),
                    np.concatenate(light) if want_light else None)


def write_obj(path: str | Path, meshes: Sequence[Mesh3],
              intensity: Sequence[np.ndarray | None] | None = None) -> Combined:
    """Write parts as a Wavefront OBJ file (1-based indices)."""
    c = combine(meshes, intensity)
    with open(path, "w", encoding="ascii") as out:
        out.write("# hypercave export\n")
        if c.intensity is None:
            np.savetxt(out, c.vertices, fmt="v %.9g %.9g %.9g")
        else:
            grey = np.repeat(c.intensity[:, None], 3, axis=1)
            np.savetxt(out, np.hstack([c.vertices, grey]), fmt="v %.9g %.9g %.9g %.6g %.6g %.6g")
        if len(c.triangles):
            np.savetxt(out, c.triangles + 1, fmt="f %d %d %d")
        if len(c.lines):
            np.savetxt(out, c.lines + 1, fmt="l %d %d")
        if len(c.points):
            np.savetxt(out, c.points[:, None] + 1, fmt="p %d")
    return c


def write_ply(path: str | Path, meshes: Sequence[Mesh3],
              intensity: Sequence[np.ndarray | None] | None = None) -> Combined:
    """Write parts as a binary little-endian PLY file (faces, plus an edge element for lines)."""
    c = combine(meshes, intensity)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", "comment hypercave export",
              f"element vertex {len(c.vertices)}", "property float x", "property float y",
              "property float z"]
    if c.intensity is not None:
        fields += [("intensity", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property float intensity", "property uchar red", "property uchar green",
                   "property uchar blue"]
    header += [f"element face {len(c.triangles)}", "property list uchar int vertex_indices"]
    if len(c.lines):
        header += [f"element edge {len(c.lines)}", "property int vertex1", "property int vertex2"]
    header.append("end_header")
    vert = np.zeros(len(c.vertices), dtype=fields)
    vert["x"], vert["y"], vert["z"] = c.vertices.T
    if c.intensity is not None:
        vert["intensity"] = c.intensity
        grey = np.round(c.intensity * 255).astype(np.uint8)
        vert["red"] = vert["green"] = vert["blue"] = grey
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


def export_object(name: str, params: dict, mode: str, *, normal: np.ndarray | None = None,
                  depth: float = 0.0, eye: np.ndarray | None = None, orthographic: bool = False,
                  rotate: str = "", resolution: int | None = None,
                  max_error: float | None = None) -> list[Mesh3]:
    """Build an object, rotate it in 4D, then project it (eye, default (0, 0, 0, 4)) or slice it
    (unit normal, default (0, 0, 0, 1), at `depth` along it): the 3D parts to write.

    Projection draws an object's faces and edges where it has them (the tesseract), else its
    main part; slicing cuts every part (cells -> faces, faces -> lines, lines -> points).
    """
    if max_error is not None:
        shape = build_for_error(name, max_error, **params)
    else:
        shape = build(name, resolution, **params)
    transform = parse_rotations(rotate) if rotate else None
    parts = {k: transform_mesh(m, transform) if transform else m for k, m in shape.meshes.items()}
    out: list[Mesh3] = []
    if mode == "project":
        e = np.array([0.0, 0, 0, 4]) if eye is None else np.asarray(eye, dtype=np.float64)
        distance = float(np.linalg.norm(e))
        if distance < 1e-9:
            raise GeometryError("the eye cannot be at the origin")
        view = View4(frame=frame_from_normal(e / distance), eye_distance=distance)
        chosen = [parts[k] for k in ("faces", "edges") if k in parts]
        chosen = chosen or [next(iter(parts.values()))]
        for m in chosen:
            out.append(project(m, view, orthographic=orthographic).mesh)
    elif mode == "slice":
        n = np.array([0.0, 0, 0, 1]) if normal is None else np.asarray(normal, dtype=np.float64)
        length = float(np.linalg.norm(n))
        if length < 1e-12:
            raise GeometryError("the slicing normal cannot be zero")
        for m in parts.values():
            section = slice_hyperplane(m, n / length, depth)
            if len(section.cells):
                out.append(section)
    else:
        raise GeometryError(f"mode must be 'project' or 'slice', got {mode!r}")
    return out
