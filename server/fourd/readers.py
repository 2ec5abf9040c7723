"""Mesh file readers: Geomview 4OFF and nOFF (ND mode, Euclidean x y z w), Stella-style 4OFF
with a cells section, and Wavefront OBJ (3D, for time series). Errors name the file and line.

Telling the OFF dialects apart: Geomview's counts line has three numbers (vertices, faces,
edges); Stella4D's has four (vertices, faces, edges, cells) and is followed, after the faces,
by one line per cell listing the indices of its faces.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.shapes.base import Shape, orient_outward


class MeshFileError(GeometryError):
    """A mesh file that cannot be read; the message names the file and the line."""


@dataclass(frozen=True)
class Mesh3Data:
    """A 3D triangle mesh read from a file: (N, 3) vertices and (M, 3) triangles."""

    vertices: np.ndarray
    triangles: np.ndarray


_HEADER = re.compile(r"^(ST)?(C)?(N)?(4)?(n)?OFF$")


def _lines(text: str) -> list[tuple[int, list[str]]]:
    """(line number, tokens) of every line that has content once '#' comments are removed."""
    out = []
    for number, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split("#", 1)[0].split()
        if tokens:
            out.append((number, tokens))
    return out


def _read_text(path: str | Path) -> str:
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MeshFileError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshFileError(f"{p}: not a text file (binary OFF is not supported)") from exc


def _numbers(where: str, tokens: list[str], count: int, kind: type, what: str) -> list:
    if len(tokens) < count:
        raise MeshFileError(f"{where}: expected {count} numbers for {what}, got {len(tokens)}")
    try:
        values = [kind(t) for t in tokens[:count]]
    except ValueError:
        raise MeshFileError(f"{where}: {what} must be {kind.__name__} numbers, got "
                            f"{' '.join(tokens[:count])!r}") from None
    if kind is float and not all(np.isfinite(values)):
        raise MeshFileError(f"{where}: {what} has a non-finite value")
    return values


def _index_rows(lines: list[tuple[int, list[str]]], cursor: int, source: str, count: int,
                what: str, min_size: int, item: str, limit: int) -> tuple[list[list[int]], int]:
    """`count` rows 'SIZE i0 i1 ...' (faces of vertices, cells of faces) from lines[cursor:],
    each index checked against 0..limit-1; the rows and the cursor after them."""
    rows: list[list[int]] = []
    of_items = "" if item == "vertex" else f" {item}"  # "face 0 indices", "cell 0 face indices"
    for i in range(count):
        if cursor >= len(lines):
            raise MeshFileError(f"{source}: file ends after {i} of {count} {what}s")
        number, toks = lines[cursor]
        cursor += 1
        where = f"{source}:{number}"
        (size,) = _numbers(where, toks, 1, int, f"{what} {i} size")
        if size < min_size:
            raise MeshFileError(f"{where}: {what} {i} has no vertices" if min_size == 1 else
                                f"{where}: {what} {i} needs at least {min_size}{of_items}s, "
                                f"got {size}")
        idx = _numbers(where, toks[1:], size, int, f"{what} {i}{of_items} indices")
        bad = [j for j in idx if not 0 <= j < limit]
        if bad:
            raise MeshFileError(f"{where}: {what} {i} uses {item} {bad[0]}, outside "
                                f"0..{limit - 1}")
        rows.append(idx)
    return rows, cursor


def parse_off(text: str, source: str = "<text>") -> Shape:
    """Parse 4D OFF text (Geomview 4OFF / nOFF with N = 4, or Stella 4OFF with cells)."""
    lines = _lines(text)
    if not lines:
        raise MeshFileError(f"{source}: empty file")
    number, tokens = lines[0]
    match = _HEADER.match(tokens[0])
    if not match:
        raise MeshFileError(f"{source}:{number}: expected an OFF header such as 4OFF or nOFF, "
                            f"got {tokens[0]!r}")
    if tokens[1:2] == ["BINARY"]:
        raise MeshFileError(f"{source}:{number}: binary OFF is not supported")
    st, colour, normal, four, ndim_flag = match.groups()
    rest = tokens[1:]
    cursor = 1
    if ndim_flag:
        if not rest:
            if cursor >= len(lines):
                raise MeshFileError(f"{source}: missing the dimension after nOFF")
            number, rest = lines[cursor]
            cursor += 1
        (ndim,) = _numbers(f"{source}:{number}", rest, 1, int, "the dimension")
        rest = rest[1:]
    else:
        ndim = 3
    components = ndim + (1 if four else 0) if ndim_flag else (4 if four else 3)
    homogeneous = bool(four) and bool(ndim_flag)
    space = components - (1 if homogeneous else 0)
    if space != 4:
        raise MeshFileError(f"{source}:{number}: {tokens[0]} gives {space}D vertices; only 4D "
                            "(4OFF, or nOFF with dimension 4) can be read")
    if not rest:
        if cursor >= len(lines):
            raise MeshFileError(f"{source}: missing the counts line")
        number, rest = lines[cursor]
        cursor += 1
    where = f"{source}:{number}"
    if len(rest) not in (3, 4):
        raise MeshFileError(f"{where}: the counts line must have 3 numbers (Geomview: vertices "
                            f"faces edges) or 4 (Stella: vertices faces edges cells), got "
                            f"{len(rest)}")
    counts = _numbers(where, rest, len(rest), int, "the counts")
    if min(counts) < 0:
        raise MeshFileError(f"{where}: counts must not be negative")
    n_vert, n_face = counts[0], counts[1]
    n_cell = counts[3] if len(counts) == 4 else 0
    extra = (3 if normal else 0) + (4 if colour else 0) + (2 if st else 0)
    # Every vertex, face and cell takes a line: a count beyond the lines left is a bad header,
    # caught before anything is allocated for it (a declared 10^12 vertices must not be tried).
    left = len(lines) - cursor
    if n_vert > left:
        raise MeshFileError(f"{where}: file ends after {left} of {n_vert} vertices (the counts "
                            "line declares more than the file holds)")

    verts = np.empty((n_vert, 4))
    for i in range(n_vert):
        if cursor >= len(lines):
            raise MeshFileError(f"{source}: file ends after {i} of {n_vert} vertices")
        number, toks = lines[cursor]
        cursor += 1
        values = _numbers(f"{source}:{number}", toks, components, float, f"vertex {i}")
        if len(toks) < components + extra:
            raise MeshFileError(f"{source}:{number}: vertex {i} lacks its {extra} extra values")
        if homogeneous:
            if values[-1] == 0:
                raise MeshFileError(f"{source}:{number}: vertex {i} is at infinity (w = 0)")
            values = [v / values[-1] for v in values[:-1]]
        verts[i] = values

    faces, cursor = _index_rows(lines, cursor, source, n_face, "face", 1, "vertex", n_vert)
    cells, cursor = _index_rows(lines, cursor, source, n_cell, "cell", 4, "face", n_face)
    return _shape_from_polytope(verts, faces, cells, Path(source).name)


def _fan(poly: list[int]) -> list[list[int]]:
    return [[poly[0], poly[k], poly[k + 1]] for k in range(1, len(poly) - 1)]


def _shape_from_polytope(verts: np.ndarray, faces: list[list[int]], cells: list[list[int]],
                         name: str) -> Shape:
    """Meshes of a read polytope: 'solid' (cells coned to their centroids), 'faces', 'edges',
    'points' for the parts present."""
    tris = [t for f in faces if len(f) >= 3 for t in _fan(f)]
    edge_set = set()
    for f in faces:
        if len(f) >= 2:
            for a, b in zip(f, f[1:] + f[:1], strict=True):
                if a != b:
                    edge_set.add((min(a, b), max(a, b)))
    meshes: dict[str, Mesh4] = {}
    scalars = {"w": verts[:, 3].copy()}
    if cells:
        centres = []
        tets = []
        for c in cells:
            ids = sorted({v for fi in c for v in faces[fi]})
            apex = len(verts) + len(centres)
            centres.append(verts[ids].mean(axis=0))
            for fi in c:
                for t in _fan(faces[fi]):
                    tets.append(t + [apex])
        all_v = np.concatenate([verts, np.array(centres)])
        tet_arr = np.array(tets, dtype=np.int64)
        # orientation by the side away from the polytope's centre (right for star-shaped ones)
        direction = all_v[tet_arr].mean(axis=1) - all_v.mean(axis=0)
        tet_arr = orient_outward(all_v, tet_arr, direction)
        meshes["solid"] = Mesh4(all_v, tet_arr, {"w": all_v[:, 3].copy()}, name=name)
    if tris:
        meshes["faces"] = Mesh4(verts, np.array(tris), scalars, name=f"{name} faces")
    if edge_set:
        meshes["edges"] = Mesh4(verts, np.array(sorted(edge_set)), scalars,
                                name=f"{name} edges")
    if not meshes:
        meshes["points"] = Mesh4(verts, np.arange(len(verts)).reshape(-1, 1), scalars, name=name)
    return Shape(name, meshes, 0.0, 1, {}, smooth=False, error_kind="exact")


def read_off(path: str | Path) -> Shape:
    """Read a 4D OFF file (see `parse_off`)."""
    return parse_off(_read_text(path), str(path))


def read_shape(path: str | Path) -> Shape:
    """Read a 4D mesh file by its contents (OFF dialects)."""
    return read_off(path)


def parse_obj(text: str, source: str = "<text>") -> Mesh3Data:
    """Parse OBJ text: 'v x y z' and 'f a b c ...' (a, a/t, a/t/n, a//n; negative = relative);
    polygons are fanned into triangles; other statements are ignored."""
    verts: list[list[float]] = []
    tris: list[list[int]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        toks = raw.split("#", 1)[0].split()
        if not toks:
            continue
        where = f"{source}:{number}"
        if toks[0] == "v":
            verts.append(_numbers(where, toks[1:], 3, float, "vertex"))
        elif toks[0] == "f":
            if len(toks) < 4:
                raise MeshFileError(f"{where}: a face needs at least 3 vertices")
            idx = []
            for tok in toks[1:]:
                try:
                    k = int(tok.split("/", 1)[0])
                except ValueError:
                    raise MeshFileError(f"{where}: bad face index {tok!r}") from None
                k = k - 1 if k > 0 else len(verts) + k
                if not 0 <= k < len(verts):
                    raise MeshFileError(f"{where}: face index {tok} outside 1..{len(verts)}")
                idx.append(k)
            tris.extend(_fan(idx))
    if not verts or not tris:
        raise MeshFileError(f"{source}: no vertices or no faces")
    return Mesh3Data(np.array(verts), np.array(tris, dtype=np.int64))


def read_obj(path: str | Path) -> Mesh3Data:
    """Read a Wavefront OBJ triangle mesh (3D)."""
    return parse_obj(_read_text(path), str(path))
