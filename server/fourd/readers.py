"""Mesh file readers: Geomview 4OFF and nOFF (ND mode, Euclidean x y z w), Stella-style 4OFF
with a cells section, and Wavefront OBJ (3D, for time series). Errors name the file and line.

Telling the OFF dialects apart: Geomview's counts line has three numbers (vertices, faces,
edges); Stella4D's has four (vertices, faces, edges, cells) and is followed, after the faces,
by one line per cell listing the indices of its faces.

A Stella polytope's solid is its cells coned to a centre each (the vertex centroid, or for a
non-convex cell a point that sees all its faces), oriented by propagation across shared faces
(`orient_tetrahedra`), so non-convex and non-star-shaped polychora, hollow ones and 4D tori
come out with outward normals; a complex that is not a closed orientable 3-manifold is oriented
as far as it can be and logged in one warning line.
"""

from __future__ import annotations

import itertools
import logging
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.normals import coherent_flips, connected_labels, face_incidence
from server.fourd.shapes.base import Shape
from server.fourd.transforms import cross4

log = logging.getLogger(__name__)


#: The largest mesh file read unless the caller says otherwise: a 4OFF of 10^5 cells is about
#: 10 MB, and parsing takes some ten times its size in memory.
MAX_FILE_BYTES = 64 << 20


class MeshFileError(GeometryError):
    """A mesh file that cannot be read; the message names the file and the line.

    `content`, when given, is the piece of the file the message quotes (at its end);
    `without_content` is the message without it, for a file someone other than the operator
    named (the log must not show what such a file holds).
    """

    def __init__(self, message: str, content: str | None = None) -> None:
        super().__init__(message if content is None else f"{message} {content!r}")
        self.without_content = message if content is None else f"{message} (not quoted)"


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


def read_file_bytes(path: str | Path, max_bytes: int = MAX_FILE_BYTES,
                    expect: os.stat_result | None = None) -> bytes:
    """The bytes of a regular file of at most `max_bytes`, checked on the open file itself.

    A FIFO, a device (/dev/zero) or a directory is refused without a read that could block or
    never end; the size is checked before reading and again while reading (a file that grows).
    `expect`, when given, is the stat of the path the caller checked: a file swapped for
    another since (a symlink race) is refused.
    """
    p = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(p, flags)
    except OSError as exc:
        raise MeshFileError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise MeshFileError(f"{p}: not a regular file")
        if expect is not None and (st.st_dev, st.st_ino) != (expect.st_dev, expect.st_ino):
            raise MeshFileError(f"{p}: changed while it was being opened")
        if st.st_size > max_bytes:
            raise MeshFileError(f"{p}: {st.st_size} bytes, over the limit of {max_bytes}")
        os.set_blocking(fd, True)
        chunks, total = [], 0
        while chunk := os.read(fd, min(1 << 20, max_bytes + 1 - total)):
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise MeshFileError(f"{p}: grew past the limit of {max_bytes} bytes while "
                                    "being read")
        return b"".join(chunks)
    except OSError as exc:
        raise MeshFileError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    finally:
        os.close(fd)


def _decode_text(data: bytes, source: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshFileError(f"{source}: not a text file (binary OFF is not supported)") from exc


def _read_text(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    return _decode_text(read_file_bytes(path, max_bytes), str(path))


def _numbers(where: str, tokens: list[str], count: int, kind: type, what: str) -> list:
    if len(tokens) < count:
        raise MeshFileError(f"{where}: expected {count} numbers for {what}, got {len(tokens)}")
    try:
        values = [kind(t) for t in tokens[:count]]
    except ValueError:
        raise MeshFileError(f"{where}: {what} must be {kind.__name__} numbers, got",
                            " ".join(tokens[:count])) from None
    if kind is float and not all(np.isfinite(values)):
        raise MeshFileError(f"{where}: {what} has a non-finite value")
    return values


def _index_rows(lines: list[tuple[int, list[str]]], cursor: int, source: str, count: int,
                what: str, min_size: int, item: str, limit: int
                ) -> tuple[list[list[int]], list[int], int]:
    """`count` rows 'SIZE i0 i1 ...' (faces of vertices, cells of faces) from lines[cursor:],
    each index checked against 0..limit-1; the rows, their line numbers and the cursor after."""
    rows: list[list[int]] = []
    numbers: list[int] = []
    of_items = "" if item == "vertex" else f" {item}"  # "face 0 indices", "cell 0 face indices"
    for i in range(count):
        if cursor >= len(lines):
            raise MeshFileError(f"{source}: file ends after {i} of {count} {what}s")
        number, toks = lines[cursor]
        cursor += 1
        try:  # the common, well-formed row without the per-number checks' cost
            size = int(toks[0])
            idx = [int(t) for t in toks[1:size + 1]]
            if size >= min_size and len(idx) == size and min(idx) >= 0 and max(idx) < limit:
                rows.append(idx)
                numbers.append(number)
                continue
        except ValueError:
            pass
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
        numbers.append(number)
    return rows, numbers, cursor


def _vertex_block(rows: list[tuple[int, list[str]]], components: int, extra: int,
                  homogeneous: bool) -> np.ndarray | None:
    """All vertex rows at once as (N, 4), or None when any row is short, not a number, not
    finite or at infinity (then the row-by-row reader names it)."""
    if any(len(toks) < components + extra for _, toks in rows):
        return None
    try:
        values = np.array([toks[:components] for _, toks in rows], dtype=np.float64)
    except ValueError:
        return None
    values = values.reshape(len(rows), components)
    if not np.isfinite(values).all():
        return None
    if homogeneous:
        if (values[:, -1] == 0).any():
            return None
        values = values[:, :-1] / values[:, -1:]
    return values


def parse_off(text: str, source: str = "<text>") -> Shape:
    """Parse 4D OFF text (Geomview 4OFF / nOFF with N = 4, or Stella 4OFF with cells)."""
    lines = _lines(text)
    if not lines:
        raise MeshFileError(f"{source}: empty file")
    number, tokens = lines[0]
    match = _HEADER.match(tokens[0])
    if not match:
        raise MeshFileError(f"{source}:{number}: expected an OFF header such as 4OFF or nOFF, "
                            "got", tokens[0])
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

    verts = _vertex_block(lines[cursor:cursor + n_vert], components, extra, homogeneous)
    if verts is not None:
        cursor += n_vert
    else:  # row by row, for the message naming the first bad line
        verts = np.empty((n_vert, 4))
        for i in range(n_vert):
            if cursor >= len(lines):
                raise MeshFileError(f"{source}: file ends after {i} of {n_vert} vertices")
            number, toks = lines[cursor]
            cursor += 1
            values = _numbers(f"{source}:{number}", toks, components, float, f"vertex {i}")
            if len(toks) < components + extra:
                raise MeshFileError(f"{source}:{number}: vertex {i} lacks its {extra} extra "
                                    "values")
            if homogeneous:
                if values[-1] == 0:
                    raise MeshFileError(f"{source}:{number}: vertex {i} is at infinity (w = 0)")
                values = [v / values[-1] for v in values[:-1]]
            verts[i] = values

    faces, face_lines, cursor = _index_rows(lines, cursor, source, n_face, "face", 1, "vertex",
                                            n_vert)
    cells, cell_lines, cursor = _index_rows(lines, cursor, source, n_cell, "cell", 4, "face",
                                            n_face)
    return _shape_from_polytope(verts, faces, cells, source, face_lines, cell_lines)


def _fan(poly: list[int]) -> list[list[int]]:
    return [[poly[0], poly[k], poly[k + 1]] for k in range(1, len(poly) - 1)]


_PAIRS = np.triu_indices(4, 1)
_MAX_KERNEL_PLANES = 60  # a cell's centre is searched among the triples of its face planes


def _wedge(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The bivector u ^ v of (..., 4) vectors as (..., 6) components (i < j)."""
    i, j = _PAIRS
    return u[..., i] * v[..., j] - u[..., j] * v[..., i]


@dataclass(frozen=True)
class OrientationReport:
    """What orienting a tetrahedral 3-complex found; all zero but `components` when it is a
    closed oriented 3-manifold (or several nested or disjoint ones)."""

    tetrahedra: int
    components: int
    open_triangles: int = 0  # facets bounding one tetrahedron: the complex is not closed there
    nonmanifold_triangles: int = 0  # facets bounding three or more tetrahedra
    nonorientable_components: int = 0
    flat_components: int = 0  # closed components enclosing no 4-volume: no outward side
    inner_components: int = 0  # closed components inside an odd number of others (cavities)

    @property
    def problems(self) -> list[str]:
        """One phrase per defect found, empty for a clean closed complex."""
        out = []
        if self.open_triangles:
            out.append(f"{self.open_triangles} triangles bound only one tetrahedron (not closed)")
        if self.nonmanifold_triangles:
            out.append(f"{self.nonmanifold_triangles} triangles bound three or more tetrahedra "
                       "(not a manifold)")
        if self.nonorientable_components:
            out.append(f"{self.nonorientable_components} of {self.components} components are "
                       "not orientable")
        if self.flat_components:
            out.append(f"{self.flat_components} closed components enclose no 4-volume")
        return out


def _triangulate_faces(verts: np.ndarray, faces: list[list[int]], source: str,
                       face_lines: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (T, 3) of every face with 3 or more vertices, each in its face's winding, and
    the face each comes from: a fan where the fan tiles the face, ear clipping where it does not
    (a non-convex face); triangles that repeat a vertex are dropped."""
    sizes = np.array([len(f) for f in faces], dtype=np.int64)
    tri_parts, owner_parts = [], []
    for k in np.unique(sizes[sizes >= 3]):
        ids = np.flatnonzero(sizes == k)
        face = np.array([faces[i] for i in ids], dtype=np.int64)
        j = np.arange(1, k - 1)
        fan = np.stack([np.repeat(face[:, :1], k - 2, axis=1), face[:, j], face[:, j + 1]],
                       axis=-1)
        fan_ok = np.ones(len(ids), dtype=bool)
        if k > 3:
            # a fan tiles a planar polygon when every fan triangle turns the way the polygon's
            # area bivector does (sum of the fan's bivectors, whatever the fan's start)
            p = verts[face]
            b = _wedge(p[:, 1:-1] - p[:, :1], p[:, 2:] - p[:, :1])
            area = b.sum(axis=1)
            dots = np.einsum("nkc,nc->nk", b, area)
            fan_ok = np.all(dots > 1e-9 * np.linalg.norm(area, axis=1)[:, None]
                            * np.linalg.norm(b, axis=2), axis=1)
        tri_parts.append(fan[fan_ok].reshape(-1, 3))
        owner_parts.append(np.repeat(ids[fan_ok], k - 2))
        for i in ids[~fan_ok]:
            clipped = _ear_clip_face(verts, faces[i])
            if clipped is None:
                raise MeshFileError(f"{source}:{face_lines[i]}: face {i} is not a simple planar "
                                    "polygon (its edges cross or it has no area), so it cannot "
                                    "be split into triangles")
            tri_parts.append(clipped)
            owner_parts.append(np.full(len(clipped), i, dtype=np.int64))
    if not tri_parts:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    tris = np.concatenate(tri_parts)
    owner = np.concatenate(owner_parts)
    keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    order = np.argsort(owner[keep], kind="stable")  # each face's triangles together, in order
    return tris[keep][order], owner[keep][order]


def _ear_clip_face(verts: np.ndarray, face: list[int]) -> np.ndarray | None:
    """Triangles of one planar polygon in 4D by ear clipping in its own plane, in the polygon's
    winding; None when it is not a simple polygon."""
    p = verts[face]
    centred = p - p.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    if sv[1] <= 1e-12 * max(sv[0], 1e-300):
        return None
    xy = centred @ vt[:2].T
    x, y = xy[:, 0], xy[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:
        xy[:, 1] = -y  # counter-clockwise in the plane's coordinates: ears turn left
    eps = 1e-12 * sv[0] ** 2

    def turn(a: int, b: int, c: int) -> float:
        return float((xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1])
                     - (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0]))

    left = list(range(len(face)))
    out = []
    while len(left) > 3:
        n = len(left)
        for t in range(n):
            a, b, c = left[t - 1], left[t], left[(t + 1) % n]
            if turn(a, b, c) <= eps:
                continue
            others = np.array([m for m in left if m not in (a, b, c)])
            q = xy[others]
            # an ear holds no other corner, not even on its diagonal
            inside = np.ones(len(q), dtype=bool)
            for s, e in ((a, b), (b, c), (c, a)):
                inside &= ((xy[e, 0] - xy[s, 0]) * (q[:, 1] - xy[s, 1])
                           - (xy[e, 1] - xy[s, 1]) * (q[:, 0] - xy[s, 0])) >= -eps
            if inside.any():
                continue
            out.append((face[a], face[b], face[c]))
            del left[t]
            break
        else:
            return None
    if turn(*left) <= eps:
        return None
    out.append(tuple(face[m] for m in left))
    return np.array(out, dtype=np.int64)


def _cone_cells(verts: np.ndarray, faces: list[list[int]], cells: list[list[int]],
                tris: np.ndarray, tri_face: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every cell coned from a new apex vertex (its vertex centroid) over its faces' triangles:
    vertices with the apexes appended, tetrahedra (a, b, c, apex) and the cell of each."""
    n_v, n_f, n_c = len(verts), len(faces), len(cells)
    cf_face = np.fromiter((f for c in cells for f in c), dtype=np.int64)
    cf_cell = np.repeat(np.arange(n_c), [len(c) for c in cells])

    def expand(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
        offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        return np.repeat(starts, counts) + offsets

    face_size = np.array([len(f) for f in faces], dtype=np.int64)
    face_flat = np.fromiter((v for f in faces for v in f), dtype=np.int64)
    pair_cell = np.repeat(cf_cell, face_size[cf_face])
    pair_vert = face_flat[expand((np.cumsum(face_size) - face_size)[cf_face], face_size[cf_face])]
    key = np.unique(pair_cell * n_v + pair_vert)
    cell_of, vert_of = key // n_v, key % n_v
    centres = np.stack([np.bincount(cell_of, verts[vert_of, k], minlength=n_c)
                        for k in range(4)], axis=1)
    centres /= np.maximum(np.bincount(cell_of, minlength=n_c), 1)[:, None]

    n_tri = np.bincount(tri_face, minlength=n_f)
    counts = n_tri[cf_face]
    tri_idx = expand((np.cumsum(n_tri) - n_tri)[cf_face], counts)
    tet_cell = np.repeat(cf_cell, counts)
    tets = np.column_stack([tris[tri_idx], n_v + tet_cell])
    return np.concatenate([verts, centres]), tets, tet_cell


def _tet_normals(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    p = vertices[tets]
    return cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])


@dataclass(frozen=True)
class _Propagation:
    flip: np.ndarray  # (M,) bool: swap two vertices of this tetrahedron
    component: np.ndarray  # (M,) int: connected component (through shared facets)
    n_components: int
    open_tets: np.ndarray  # a tetrahedron at each open facet
    nonmanifold_tets: np.ndarray  # a tetrahedron at each facet of three or more
    nonorientable: np.ndarray  # components where propagation met itself flipped


def _propagate(tets: np.ndarray) -> _Propagation:
    """Consistent orientation propagated over facets shared by exactly two tetrahedra (which
    must read them oppositely), with what stops it: open and non-manifold facets, components
    that meet themselves turned over."""
    m = len(tets)
    a, b, rel, open_tets, nonmanifold = face_incidence(tets)
    labels = connected_labels(m, a, b)
    flip = coherent_flips(m, a, b, rel, labels)
    _, component = np.unique(labels, return_inverse=True)
    component = component.reshape(-1)
    conflict = (flip[a] ^ flip[b]) != rel
    return _Propagation(flip, component, int(component.max(initial=-1)) + 1, open_tets,
                        nonmanifold, np.unique(component[a[conflict]]))


def _groups(labels: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices sorted by label and the start of each label's run (n + 1 entries)."""
    order = np.argsort(labels, kind="stable")
    return order, np.r_[0, np.cumsum(np.bincount(labels, minlength=n))]


def _place_apexes(vertices: np.ndarray, tets: np.ndarray, tet_cell: np.ndarray, n_cells: int,
                  source: str, cell_lines: list[int]) -> np.ndarray:
    """Move the apex of every cell whose cone from its centroid folds (a tetrahedron of zero or
    opposite 3-volume: a non-convex cell) to a point that sees all the cell's faces, in place;
    MeshFileError naming the cell where there is none. The tetrahedra's cross4 normals."""
    x = _tet_normals(vertices, tets)
    # the sum of a cell's oriented cone normals is 6 x its 3-volume along its normal, whatever
    # the apex: the side every tetrahedron of a good cone faces
    total = np.stack([np.bincount(tet_cell, x[:, k], minlength=n_cells) for k in range(4)], 1)
    size2 = np.einsum("ij,ij->i", total, total)
    bad = np.einsum("ij,ij->i", x, total[tet_cell]) <= 1e-10 * size2[tet_cell]
    if not bad.any():
        return x
    order, start = _groups(tet_cell, n_cells)
    for c in np.unique(tet_cell[bad]):
        sel = order[start[c]:start[c + 1]]
        apex = vertices[tets[sel[0], 3]].copy()
        where = f"{source}:{cell_lines[c]}: cell {c}"
        if size2[c] == 0:
            raise MeshFileError(f"{where} encloses no 3-volume (its faces are flat or do not "
                                "close it)")
        vertices[tets[sel[0], 3]] = _kernel_point(vertices, tets[sel], total[c], apex, where)
    x = _tet_normals(vertices, tets)
    still = np.einsum("ij,ij->i", x, total[tet_cell]) <= 1e-10 * size2[tet_cell]
    if still.any():
        c = int(tet_cell[np.argmax(still)])
        raise MeshFileError(f"{source}:{cell_lines[c]}: cell {c} cannot be split into "
                            "tetrahedra from one point; split it into convex cells")
    return x


def _kernel_point(vertices: np.ndarray, tets: np.ndarray, total: np.ndarray, apex: np.ndarray,
                  where: str) -> np.ndarray:
    """A point strictly inside the kernel of one flat cell (the points that see every face
    triangle from inside): the mean of the kernel's corners, found among triples of planes."""
    normal = total / np.linalg.norm(total)
    p = vertices[tets[:, :3]]
    corners = p.reshape(-1, 4)
    scale = float(np.linalg.norm(corners - apex, axis=1).max())
    if np.abs((corners - apex) @ normal).max() > 1e-6 * scale:
        raise MeshFileError(f"{where} is not flat (its vertices are not in one hyperplane) and "
                            "folds when split into tetrahedra from its centre")
    # signed volume of (a, b, c, y) along the normal is g . (y - a): affine in the apex y
    g = -cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], np.broadcast_to(normal, p[:, 0].shape))
    basis = np.linalg.svd(normal[None, :])[2][1:]  # the cell's hyperplane, orthonormal rows
    g3 = g @ basis.T
    h = np.einsum("ij,ij->i", g, apex - p[:, 0])
    gn = np.linalg.norm(g3, axis=1)
    if gn.min() <= 1e-12 * scale**2:
        raise MeshFileError(f"{where} has a face triangle of no area")
    planes = np.unique(np.round(np.column_stack([g3 / gn[:, None], h / gn / scale]), 9), axis=0)
    if len(planes) > _MAX_KERNEL_PLANES:
        raise MeshFileError(f"{where} is not convex and has {len(planes)} face planes, too many "
                            "to search for a point that sees all of them; split it into convex "
                            "cells")
    nrm, d = planes[:, :3], planes[:, 3] * scale
    triples = np.array(list(itertools.combinations(range(len(planes)), 3)), dtype=np.int64)
    a = nrm[triples]
    ok = np.abs(np.linalg.det(a)) > 1e-9
    y = np.linalg.solve(a[ok], -d[triples[ok]][..., None])[..., 0]
    feasible = y[(y @ nrm.T + d).min(axis=1) >= -1e-9 * scale]
    if len(feasible):
        centre = feasible.mean(axis=0)
        if (nrm @ centre + d).min() > 1e-7 * scale:
            return apex + centre @ basis
    raise MeshFileError(f"{where} is not star-shaped (no point inside it sees all its faces), "
                        "so it cannot be split into tetrahedra from one point; split it into "
                        "convex cells")


def _inside_parity(point: np.ndarray, p: np.ndarray, rng: np.random.Generator) -> bool | None:
    """Whether a ray from `point` crosses the tetrahedra (T, 4, 4) an odd number of times; None
    when every tried direction grazes an edge."""
    edges = p[:, 1:] - p[:, :1]
    scale = float(np.abs(edges).max())
    for _ in range(4):
        d = rng.normal(size=4)
        d /= np.linalg.norm(d)
        a = np.concatenate([edges, np.broadcast_to(-d, (len(p), 1, 4))], axis=1)
        a = np.swapaxes(a, 1, 2)  # columns e1 e2 e3 -d: p0 + E s = point + t d
        ok = np.abs(np.linalg.det(a)) > 1e-12 * scale**3
        sol = np.linalg.solve(a[ok], (point - p[ok, 0])[..., None])[..., 0]
        bary = np.column_stack([1 - sol[:, :3].sum(axis=1), sol[:, :3]])
        ahead = sol[:, 3] > 1e-9 * scale
        lowest = bary.min(axis=1)
        grazing = ahead & (np.abs(lowest) < 1e-9)
        on_it = (np.abs(sol[:, 3]) <= 1e-9 * scale) & (lowest > -1e-9)
        if grazing.any() or on_it.any():
            continue
        return bool(np.count_nonzero(ahead & (lowest > 0)) % 2)
    return None


def _component_flips(vertices: np.ndarray, tets: np.ndarray, x: np.ndarray, prop: _Propagation
                     ) -> tuple[np.ndarray, int, int]:
    """Per component, whether to turn it over so its normals point out of the solid: a closed
    component encloses positive 4-volume, unless it lies inside an odd number of others (the
    wall of a cavity); an open one follows the centroid test. Also the number of closed
    components enclosing no volume, and of inner ones."""
    n = prop.n_components
    p = vertices[tets]
    # divergence theorem: 4 V = sum over tetrahedra of |T| N . centroid; exact for a closed
    # component whatever the origin, the centroid test's weighted vote for an open one
    arm = p.mean(axis=1) - vertices.mean(axis=0)
    volume = np.bincount(prop.component, np.einsum("ij,ij->i", x, arm) / 24, minlength=n)
    closed = np.ones(n, dtype=bool)
    closed[prop.component[prop.open_tets]] = False
    closed[prop.component[prop.nonmanifold_tets]] = False
    closed[prop.nonorientable] = False
    want = np.ones(n)
    ids = np.flatnonzero(closed)
    if len(ids) > 1:
        order, start = _groups(prop.component, n)
        lo = np.array([p[order[start[k]:start[k + 1]]].min(axis=(0, 1)) for k in ids])
        hi = np.array([p[order[start[k]:start[k + 1]]].max(axis=(0, 1)) for k in ids])
        rng = np.random.default_rng(4)
        for i, k in enumerate(ids):
            point = p[order[start[k]]].mean(axis=0)
            depth = 0
            for j, other in enumerate(ids):
                if j != i and np.all(lo[j] < point) and np.all(point < hi[j]):
                    depth += bool(_inside_parity(point, p[order[start[other]:start[other + 1]]],
                                                 rng))
            want[k] = -1.0 if depth % 2 else 1.0
    size = np.bincount(prop.component, np.abs(np.einsum("ij,ij->i", x, x)) ** 0.5, minlength=n)
    flat = closed & (np.abs(volume) <= 1e-12 * np.maximum(size, 1e-300) ** (4 / 3))
    return volume * want < 0, int(flat.sum()), int(np.count_nonzero(want[ids] < 0))


def orient_tetrahedra(vertices: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray,
                                                                       OrientationReport]:
    """Tetrahedra reordered so their cross4 normals point out of the solid they bound.

    Orientation is propagated across shared facets (two tetrahedra read each oppositely), so
    any closed oriented 3-manifold works, star-shaped or not; each connected component is then
    turned so it encloses positive 4-volume, or negative when it bounds a cavity. What cannot be
    oriented (open, non-manifold, non-orientable parts) is oriented as far as propagation
    reaches and said so in the report."""
    tets = np.asarray(tets, dtype=np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    prop = _propagate(tets)
    oriented = _turn(tets, prop.flip)
    return _finish(vertices, oriented, _tet_normals(vertices, oriented), prop)


def _turn(tets: np.ndarray, flip: np.ndarray) -> np.ndarray:
    out = tets.copy()
    out[flip, 0], out[flip, 1] = tets[flip, 1], tets[flip, 0]  # the apex (column 3) stays
    return out


def _finish(vertices: np.ndarray, tets: np.ndarray, x: np.ndarray, prop: _Propagation
            ) -> tuple[np.ndarray, OrientationReport]:
    """Each component turned outward (x: the tetrahedra's cross4 normals), and the report."""
    comp_flip, flat, inner = _component_flips(vertices, tets, x, prop)
    report = OrientationReport(len(tets), prop.n_components, len(prop.open_tets),
                               len(prop.nonmanifold_tets), len(prop.nonorientable), flat, inner)
    return _turn(tets, comp_flip[prop.component]), report


def _face_edges(faces: list[list[int]]) -> np.ndarray:
    """The distinct edges (E, 2), lower index first, of faces with two or more vertices."""
    rows = [f for f in faces if len(f) >= 2]
    if not rows:
        return np.zeros((0, 2), dtype=np.int64)
    size = np.array([len(f) for f in rows])
    flat = np.fromiter((v for f in rows for v in f), dtype=np.int64, count=int(size.sum()))
    start = np.repeat(np.cumsum(size) - size, size)
    nxt = np.arange(len(flat)) + 1
    nxt[np.cumsum(size) - 1] = start[np.cumsum(size) - 1]  # each face closes on its first
    pairs = np.sort(np.column_stack([flat, flat[nxt]]), axis=1)
    return np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)


def _shape_from_polytope(verts: np.ndarray, faces: list[list[int]], cells: list[list[int]],
                         source: str, face_lines: list[int], cell_lines: list[int]) -> Shape:
    """Meshes of a read polytope: 'solid' (cells coned to a centre each, oriented outward),
    'faces', 'edges', 'points' for the parts present."""
    name = Path(source).name
    tris, tri_face = _triangulate_faces(verts, faces, source, face_lines)
    edges = _face_edges(faces)
    meshes: dict[str, Mesh4] = {}
    scalars = {"w": verts[:, 3].copy()}
    if cells and len(tris):
        all_v, tets, tet_cell = _cone_cells(verts, faces, cells, tris, tri_face)
        prop = _propagate(tets)
        tets = _turn(tets, prop.flip)
        x = _place_apexes(all_v, tets, tet_cell, len(cells), source, cell_lines)
        tets, report = _finish(all_v, tets, x, prop)
        if report.problems:
            log.warning("%s: the cells do not bound a 4D solid cleanly: %s; oriented per "
                        "component as far as the shared faces reach, so slices may be open "
                        "or wrongly lit there", source, "; ".join(report.problems))
        meshes["solid"] = Mesh4(all_v, tets, {"w": all_v[:, 3].copy()}, name=name)
    if len(tris):
        meshes["faces"] = Mesh4(verts, tris, scalars, name=f"{name} faces")
    if len(edges):
        meshes["edges"] = Mesh4(verts, edges, scalars,
                                name=f"{name} edges")
    if not meshes:
        meshes["points"] = Mesh4(verts, np.arange(len(verts)).reshape(-1, 1), scalars, name=name)
    return Shape(name, meshes, 0.0, 1, {}, smooth=False, error_kind="exact")


def read_off(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> Shape:
    """Read a 4D OFF file (see `parse_off`) of at most `max_bytes`."""
    return parse_off(_read_text(path, max_bytes), str(path))


def read_shape(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> Shape:
    """Read a 4D mesh file by its contents (OFF dialects) of at most `max_bytes`."""
    return read_off(path, max_bytes)


def parse_shape(data: bytes, source: str) -> Shape:
    """A 4D mesh from a file's bytes already read (`read_file_bytes`); `source` names it."""
    return parse_off(_decode_text(data, source), source)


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
                    raise MeshFileError(f"{where}: bad face index", tok) from None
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
