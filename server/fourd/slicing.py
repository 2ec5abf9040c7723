"""Slicing a 4D mesh by the hyperplane n . x = e (Murata & Hashimoto section 4.2).

Tetrahedra give a welded, consistently oriented triangle mesh (closed where the 3-manifold is),
triangles give segments, segments give points; output coordinates are in the frame (e1, e2, e3)
of the hyperplane and per-vertex scalars are interpolated.

Exactness on degenerate cases. A vertex exactly on the hyperplane (s = n . p - e == 0) is
classified as if the hyperplane were moved an infinitesimal step toward the origin (ties go to
the far side when e >= 0, to the near side when e < 0), which makes every sign pattern that of a
generic position: the result is the limit of nearby generic slices, so it has no cracks.
A cut point that falls on such a vertex is the vertex itself (t == 0 exactly) and is welded by
vertex, not by edge; the triangles this collapses are dropped, and coplanar duplicates (a face
lying in the hyperplane, reached from two cells) cancel by orientation. "Exactly on" means
|s| within the rounding error of the dot product (`Tolerance`), snapped to 0.
Zero-volume input cells are dropped when the index is built (counted, logged once).

Orientation. A tetrahedron (p0, p1, p2, p3) faces along cross4(p1-p0, p2-p0, p3-p0) (see
`transforms.cross4`); its section triangles are wound so that their 3D normal points along the
projection of that 4D normal onto the hyperplane, i.e. outward for an outward 3-manifold. The
winding depends only on the sign pattern, so it comes from a table (`slice_tables`).

Cost. `SliceIndex` keeps cells and vertices in Morton order (nearby cells in nearby memory),
the mesh's unique edges, the cells of each vertex and each vertex's reach (its longest edge).
A cut cell has a vertex within its reach of the hyperplane on each side (every pair of a
simplex's corners is an edge), so for any normal the cells of the vertices in that one-sided
band hold every cut cell: one pass over the vertices and a gather of the band's cells, and the
cells far from the hyperplane are never visited (`SliceIndex.band_rows`). Where the band is
thick (a slice through the middle), gathering its cells one by one costs more than reading
whole blocks of Morton-consecutive cells, so the blocks are chosen by 4D bounding boxes per
block of cells (a box's support interval [c . n - h . |n|, c . n + h . |n|] says whether the
hyperplane can reach it; `SliceIndex.candidate_blocks`). When a slice uses
the same normal as the one before (a depth slider), an interval table over the cells' extents
along it (sorted lowest ends, largest extent) gives nearly exactly the cut cells by one binary
search and one comparison, with no pass over the vertices. A normal turned a little from the
table's (a still head's jitter, a slow turn) reuses it with the window shifted and widened by
a bound on how far any vertex's n . p can have moved (a superset of the cut cells, which the
exact test sorts out) until the band costs less. A frame seen twice in a row also keeps the
vertices' rows mapped into it, so the slider's slices skip that product. Welding uses the
unique edge list and a scatter table, not a sort.
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.products import dot_columns, matmul_columns, matmul_rows
from server.fourd.slice_tables import CASES, LOCAL_EDGES
from server.fourd.transforms import check_orthonormal, frame_from_normal
from server.fourd.view import View4

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Tolerance:
    """How near the hyperplane a vertex counts as on it, and each margin derived from that.

    The snap threshold is `ulps` ulp of |e| + max |p| (`snap`): n . p - e is a short sum of
    products of such magnitudes, whose rounding error is a few ulp of them; 64 also covers
    inputs that were rounded themselves (a vertex built to lie on a hyperplane).
    """

    ulps: float = 64.0
    #: Distances within `recheck` snaps are recomputed by the exact product and make a slice
    #: take the exact path: the fast (blocked BLAS) product and the exact one (einsum's fixed
    #: loop) differ by far less than that, so beyond it the fast product's sign is the exact one.
    recheck: float = 4.0
    #: Relative margin (of |e| + max |p|) of bounds that compare n . p with stored extents (the
    #: interval table's window, the boxes' support intervals): normals are unit only to ~1e-9.
    window: float = 1e-9
    #: Relative and absolute (of max |p|) margins of each vertex's reach, its longest edge,
    #: for the rounding of n . p and of the lengths.
    reach_rel: float = 1e-6
    reach_abs: float = 1e-12
    #: A cell whose Gram determinant is below (flat_cell * the mesh's extent^2)^(k-1) has
    #: zero volume: rounding alone gives determinants this small.
    flat_cell: float = 1e-13

    def snap(self, depth: float, scale: float) -> float:
        """|s| at or below which a vertex is on the hyperplane n . x = depth (scale: max |p|)."""
        return self.ulps * np.finfo(np.float64).eps * (abs(depth) + scale)

    def near(self, depth: float, scale: float) -> float:
        """|s| within which a vertex may be on the hyperplane (`recheck` snaps)."""
        return self.recheck * self.snap(depth, scale)


TOL = Tolerance()

BLOCK = 32  # cells per block (Morton-consecutive), the unit a thick band is gathered in
SUPER = 32  # blocks per super-block
_CHUNK = 1 << 20
# cells up to which a mesh's large-share slices still take the candidates' path (cheaper per
# call than the full pass's, which pays off only for many cells)
_SMALL = 4096
# a widened window (see `SliceIndex.interval_rows`) is used while it spans at most this many
# times the cells of the unwidened one (plus a few): beyond that the band costs less (chosen
# on a 1 % cut of a 10^6-cell 3-sphere under a turning normal: a tighter bound rebuilt the
# window too often, a looser one scanned more than the band once the normal turned faster)
_LOOSE = 2.0


TET_PAIR6 = CASES[4].corners  # per winding, a case's two triangles as one row of 6
TET_TABLE6 = TET_PAIR6[0]
TET_PRESENT = CASES[4].present
TET_COUNT_U8 = CASES[4].count
TRI_TABLE = CASES[3].corners[0]
_PAIR6_BY_FLIP = (TET_PAIR6[0], TET_PAIR6[1])
TET_ONE3 = TET_PAIR6[:, :, :3]
_GATHER, _SHIFT = np.uint32(0x01020408), np.uint32(24)


def _spread_table(bits: int) -> np.ndarray:
    """v -> v's bits spread 4 apart (bit i to bit 4 i), for interleaving four coordinates."""
    v = np.arange(1 << bits, dtype=np.int64)
    out = np.zeros_like(v)
    for bit in range(bits):
        out |= ((v >> bit) & 1) << (4 * bit)
    return out


_SPREAD8 = _spread_table(8)


def _morton(points: np.ndarray, bits: int = 8) -> np.ndarray:
    """Morton (Z-order) keys of (M, 4) points, so nearby cells get nearby positions."""
    lo = points.min(axis=0)
    span = np.maximum(points.max(axis=0) - lo, 1e-300)
    q = np.minimum(((points - lo) / span * (1 << bits)).astype(np.int64), (1 << bits) - 1)
    spread = _SPREAD8 if bits == 8 else _spread_table(bits)
    key = np.take(spread, q[:, 0])
    for axis in range(1, 4):  # one table lookup per axis, not one pass per bit
        key |= np.take(spread, q[:, axis]) << axis
    return key


def _cell_measure_sq(p: np.ndarray) -> np.ndarray:
    """Squared (k-1)-volume (up to a constant) of simplices p (M, k, 4), by the Gram determinant."""
    e = p[:, 1:] - p[:, :1]
    if e.shape[1] != 3:
        return np.linalg.det(np.einsum("mid,mjd->mij", e, e))
    # tetrahedra: the 3 x 3 determinant written out (a batched LAPACK call costs several times
    # more per cell)
    def g(i: int, j: int) -> np.ndarray:
        return np.einsum("md,md->m", e[:, i], e[:, j])
    g00, g11, g22, g01, g02, g12 = g(0, 0), g(1, 1), g(2, 2), g(0, 1), g(0, 2), g(1, 2)
    return (g00 * (g11 * g22 - g12 * g12) - g01 * (g01 * g22 - g12 * g02)
            + g02 * (g01 * g12 - g11 * g02))


class _IntervalTable(NamedTuple):
    """A depth slider's interval table (`SliceIndex.interval_rows`): the cells sorted by their
    lowest n . p, for one normal."""

    key: bytes  # the normal's bytes
    dots: np.ndarray  # every vertex's n . p
    lo: np.ndarray  # each cell's lowest n . p, ascending
    hi: np.ndarray  # its highest, in the same order
    order: np.ndarray  # the cells' rows in that order
    extent: float  # the largest hi - lo
    sorted_dots: np.ndarray  # dots ascending
    normal: np.ndarray
    by_dot: np.ndarray  # the vertices in that order


class SliceIndex:
    """Per-mesh slicing acceleration: cells and vertices in Morton order, unique edges, the
    vertex -> cells table with every vertex's reach, per-block 4D boxes, and a depth slider's
    interval table.

    Built once per mesh (`slice_index(mesh)` caches it); valid for every hyperplane. With
    `find_candidates=False` every slice examines every cell (the plain pass: a reference for
    benchmarks and tests).
    """

    def __init__(self, mesh: Mesh4, find_candidates: bool = True) -> None:
        self.mesh = mesh
        self.find_candidates = find_candidates
        k = mesh.cell_size
        cells = mesh.cells
        # vertices in Morton order too, so the corners of nearby cells sit in nearby memory: the
        # gathers of a slice then hit the cache instead of striding across a grid's rows
        self.perm = np.argsort(_morton(mesh.vertices), kind="stable") if len(mesh.vertices) \
            else np.zeros(0, dtype=np.int64)
        inverse = np.empty_like(self.perm)
        inverse[self.perm] = np.arange(len(self.perm))
        verts = self.verts = np.ascontiguousarray(mesh.vertices[self.perm])
        # coordinate-major copy: n @ verts_t is a contiguous gemv, (V, 4) @ n a strided one
        self.verts_t = np.ascontiguousarray(verts.T)
        self.scalars = {name: v[self.perm] for name, v in mesh.scalars.items()}
        self.normals = None if mesh.normals is None else mesh.normals[self.perm]
        cells = inverse[cells] if len(cells) else cells
        self.dropped = 0
        centroids = np.empty((len(cells), 4))
        ok = np.ones(len(cells), dtype=bool)
        scale2 = max(float(np.ptp(verts, axis=0).max()) ** 2, 1e-300) if len(verts) else 1.0
        for c0 in range(0, len(cells), _CHUNK):  # chunks: bounded temporaries for 10^7 cells
            part = cells[c0:c0 + _CHUNK]
            p = verts[part]
            centroids[c0:c0 + len(part)] = p.mean(axis=1)
            if k >= 2:
                srt = np.sort(part, axis=1)
                good = np.all(srt[:, 1:] != srt[:, :-1], axis=1)
                good &= _cell_measure_sq(p) > (TOL.flat_cell * scale2) ** (k - 1)
                ok[c0:c0 + len(part)] = good
        self.dropped = int((~ok).sum())
        if self.dropped:
            log.warning("slicing %r: dropped %d zero-volume cells of %d",
                        mesh.name, self.dropped, len(cells))
            cells, centroids = cells[ok], centroids[ok]
        if len(cells):
            order = np.argsort(_morton(centroids), kind="stable")
            cells = np.ascontiguousarray(cells[order])
        del centroids
        m = len(cells)
        # block-major copy, the last block padded with cells on vertex 0 alone (all corners on
        # one side: never cut): candidate blocks are gathered whole, as rows of width * k ids
        # (width: the cells in a block, a block larger than the mesh holds all of them)
        self.block = BLOCK
        self.block_width = width = max(1, min(BLOCK, m))
        padded = np.zeros((-(-m // width) * width, k), dtype=cells.dtype)
        padded[:m] = cells
        self.block_cells = padded.reshape(-1, width * k)
        self.cells = padded[:m]
        if m:
            self.blocks = _Boxes(verts, cells, BLOCK)
            self.supers = _Boxes(verts, cells, BLOCK * SUPER)
            self.blocks_by_super = self.blocks.by_group(SUPER)
        else:
            self.blocks = self.supers = self.blocks_by_super = None
        self.scale = float(np.abs(verts).max()) if len(verts) else 1.0
        if k >= 2 and m:
            pairs = np.array(LOCAL_EDGES[k])
            a = cells[:, pairs[:, 0]]
            b = cells[:, pairs[:, 1]]
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            keys = lo * len(verts) + hi
            uniq, inverse = np.unique(keys.ravel(), return_inverse=True)
            self.edges = np.stack([uniq // len(verts), uniq % len(verts)], axis=1)
            self.cell_edges = inverse.reshape(m, len(pairs))
        else:
            self.edges = np.zeros((0, 2), dtype=np.int64)
            self.cell_edges = np.zeros((m, 0), dtype=np.int64)
        self.cell_edges_flat = self.cell_edges.reshape(-1)
        # each end as its own contiguous row (the fast path gathers them whole), both rows as
        # one (2, E) array (the small path gathers both ends of its cut edges in one call)
        self.edges_t = np.ascontiguousarray(self.edges.T)
        self.edge_a, self.edge_b = self.edges_t[0], self.edges_t[1]
        # per vertex, all a cut point interpolates (position, normal, scalars) as one row: a
        # small slice gathers both ends of its cut edges once and maps them by one product
        columns = [verts] + ([self.normals] if self.normals is not None else []) + \
            [np.asarray(v, dtype=np.float64)[:, None] for v in self.scalars.values()]
        self.packed = np.ascontiguousarray(np.concatenate(columns, axis=1))
        if k >= 2:
            self._build_band(cells)
        self._intervals: _IntervalTable | None = None
        self._last_key: bytes | None = None  # the normal of the last `interval_rows` call
        self._last_frame_key: bytes | None = None  # see `frame_rows`
        self._mapped_key: bytes | None = None
        self._mapped: np.ndarray | None = None
        self.slice_name = f"{mesh.name} slice"
        # how many candidate cells the last slice examined (None: every cell) and which finder
        # gave them ('table', 'drifted table', 'band', 'blocks', 'every cell'), for benchmarks
        # and diagnostics
        self.last_candidates: int | None = None
        self.last_finder = "every cell"

    def _build_band(self, cells: np.ndarray) -> None:
        """The vertex -> cells table and every vertex's reach (its longest edge) for
        `band_rows`."""
        flat = cells.reshape(-1)
        n_vert = len(self.verts)
        # cells by vertex (CSR): stable, so each vertex's cells stay in Morton order
        # (int32 while the cells fit: the band's gathers and its dedupe scatter move half the
        # bytes)
        rows_dtype = np.int32 if len(cells) < 2**31 else np.int64
        self.vertex_cells = (np.argsort(flat, kind="stable") // cells.shape[1]).astype(
            rows_dtype)
        self.vertex_start = np.zeros(n_vert + 1, dtype=np.int64)
        np.cumsum(np.bincount(flat, minlength=n_vert), out=self.vertex_start[1:])
        d = self.verts[self.edges[:, 1]] - self.verts[self.edges[:, 0]]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        reach = np.zeros(n_vert)
        np.maximum.at(reach, self.edges[:, 0], length)
        np.maximum.at(reach, self.edges[:, 1], length)
        self.reach = reach * (1 + TOL.reach_rel) + TOL.reach_abs * self.scale
        self.centre = (self.verts.min(axis=0) + self.verts.max(axis=0)) / 2 if n_vert \
            else np.zeros(4)
        off = self.verts - self.centre
        self.radius = float(np.sqrt(np.einsum("ij,ij->i", off, off).max(initial=0.0)))

    def band_rows(self, normal: np.ndarray, depth: float
                  ) -> tuple[np.ndarray | None, np.ndarray, bool]:
        """(the rows of every cell n . x = depth can cut (None: a thick band, left to
        `candidate_blocks`), every vertex's n . p, whether a vertex lies within the snap
        threshold of the hyperplane) for any normal, from the vertices near the hyperplane.

        A cut cell has a vertex u below the hyperplane and one v on or above it; u and v share
        an edge (every pair of a simplex's corners does), so 0 <= s_v <= s_v - s_u <=
        |p_v - p_u| <= reach_v (s = n . p - depth, reach_v: v's longest edge), and likewise
        -reach_u <= s_u <= 0. The cells of the vertices with -snap <= s <= reach on one side
        (snapped zeros included, whichever side they count on) therefore hold every cut cell;
        the side away from the mesh's centre is taken, and each cell kept once. The cost is a few
        passes over the vertices and one over the cells of that band, whatever the normal.
        """
        dots = dot_columns(normal, self.verts_t)
        s = dots - depth
        near = TOL.near(depth, self.scale)
        # the side away from the centre: a cap's band holds the cap, not the bulk beyond it
        if depth < float(normal @ self.centre):
            np.negative(s, out=s)
        in_band = s >= -near
        in_band &= s <= self.reach
        band = _nonzero(in_band)
        # a vertex near the hyperplane (either side) is in the band, which starts below it
        on_plane = bool(np.abs(s.take(band, mode="clip")).min(initial=np.inf) <= near)
        start = self.vertex_start.take(band, mode="clip")
        count = self.vertex_start.take(band + 1, mode="clip")
        count -= start
        total = int(count.sum())
        if 8 * total > len(self.cells) and len(self.cells) > _SMALL:
            # a thick band (cells counted up to four times): gathering its cells one by one
            # costs more than the blocks that hold them (`candidate_blocks`)
            return None, dots, on_plane
        # the band's runs of vertex_cells, concatenated: run i's offset repeated, plus a count
        ends = np.cumsum(count)
        start -= ends
        start += count
        pos = np.repeat(start, count)
        pos += _ARANGE.get(total)
        cand = self.vertex_cells.take(pos, mode="clip")
        # each cell once: the first of its occurrences (a scatter of positions, read back)
        scratch = self.take_scratch()
        seen = scratch.get("band", (len(self.cells),), self.vertex_cells.dtype)
        # positions in the cells' dtype (no cast per element): total <= 4 max(cells, _SMALL)
        order = (_ARANGE if seen.dtype == np.int64 else _ARANGE32).get(total)
        seen[cand] = order
        rows = cand.compress(seen.take(cand, mode="clip") == order)
        self.give_scratch(scratch)
        self.last_finder = "band"
        return rows, dots, on_plane

    def interval_rows(self, normal: np.ndarray, depth: float
                      ) -> tuple[np.ndarray | None, np.ndarray | None, bool] | None:
        """(cell rows the hyperplane can reach (None: a large share, take every cell), every
        vertex's n . p (None: not known), whether a vertex may lie on it (within the snap
        threshold)) from the interval table of `normal` or of a nearby normal, or None when
        there is none that helps.

        The table (cells sorted by their lowest n0 . p, with the largest extent) is built the
        second time in a row a slice uses the same normal (a depth slider): one binary search
        and one comparison then give nearly exactly the cut cells, with no pass over the
        vertices. For a new normal n near n0 (a still head's frame jittering, a slow turn) it
        still bounds the reach: n . p - n0 . p = (n - n0) . c + (n - n0) . (p - c), the last
        term at most |n - n0| R (R: the vertices' radius about their box centre c), so the
        cells the hyperplane can cut are those whose interval, shifted and widened by that
        much, holds the depth (a superset, with every vertex's n . p by one product). Once the
        window spans more than _LOOSE times the unwidened one the band takes over (a rebuild
        for a turning normal would not pay for itself: 4.5 ms at 10^5 cells, 70-75 ms at 10^6,
        about 12 and 23 band slices, against the tight slices it would serve: at 0.5 degrees a
        slice, about 11 at 10^5 and 5 at 10^6). -n reads the table mirrored.
        """
        key = normal.tobytes()
        table = self._intervals
        last, self._last_key = self._last_key, key
        if table is not None and table.key != key:
            found = self._drifted_rows(table, normal, depth)
            if found is not None:
                return found
        if table is None or table.key != key:
            if last != key:
                return None  # a normal not seen twice in a row: no build (it may not repeat)
            table = self._intervals = self._interval_table(normal, key)
        dots, lo, hi, order, extent = table.dots, table.lo, table.hi, table.order, table.extent
        scale = abs(depth) + self.scale
        tol = TOL.window * scale
        # any vertex that may lie on the hyperplane (a superset, the general path decides)
        near = TOL.near(depth, self.scale)
        j0, j1 = table.sorted_dots.searchsorted((depth - near, depth + near))
        # a cell reaches depth iff lo <= depth <= hi, and hi <= lo + extent
        i0, i1 = lo.searchsorted((depth - extent - tol, depth + tol))
        self.last_finder = "table"
        if 4 * (i1 - i0) > len(lo) and len(lo) > _SMALL:
            return None, dots, j1 > j0  # a large share: every cell (classifying all costs less)
        return order[i0:i1].compress(hi[i0:i1] >= depth - tol), dots, j1 > j0

    def _drifted_rows(self, table: _IntervalTable, normal: np.ndarray, depth: float
                      ) -> tuple[np.ndarray | None, np.ndarray | None, bool] | None:
        """`interval_rows` for `normal` from the table of another normal n0, or None when the
        band should be used instead."""
        lo, hi, order, extent, n0 = table.lo, table.hi, table.order, table.extent, table.normal
        sign = 1.0 if float(normal @ n0) >= 0 else -1.0
        turned = sign * normal  # s along -n0 is -(s along n0): the same table, mirrored
        # about the centre c (p' = p - c, s0' = n0 . p'): n . p' = cos s0' + u . p' with
        # cos = n . n0, u = n - cos n0 (|u| = sin) orthogonal to n0, so |u . p'| <= sin R
        cos = min(float(turned @ n0), 1.0)
        if cos < 0.5:
            return None
        u = turned - cos * n0
        sin = float(np.sqrt(u @ u)) * (1 + TOL.window)
        scale = abs(depth) + self.scale
        c0 = float(n0 @ self.centre)
        d = sign * depth - float(turned @ self.centre)  # the depth of n . p' = d
        tol = TOL.window * scale
        slack = sin * self.radius + tol
        if 2 * slack > (_LOOSE - 1) * extent:  # wider than _LOOSE unwidened ones: loose
            return None
        # global window first: cos lo0' - sin R <= d <= cos hi0' + sin R, hi0 <= lo0 + extent
        i0, i1, j0, j1 = lo.searchsorted(((d - slack) / cos + c0 - extent, (d + slack) / cos + c0,
                                          d / cos + c0 - extent - tol, d / cos + c0 + tol))
        k, k0 = int(i1 - i0), int(j1 - j0)  # this window's span; the unwidened one's
        if 4 * k0 > len(lo) and len(lo) > _SMALL:
            return None, None, True  # a large share even for a fresh table: every cell
        if k > _LOOSE * k0 + 64:
            return None  # loose: the band
        # a vertex within the snap threshold of the hyperplane has n0 . p within the window
        # widened by the same slack: those few are then read exactly (a window as wide as the
        # tilt catches a vertex an ulp off the hyperplane's depth far more often than one on it)
        near = TOL.near(depth, self.scale) + slack
        v0, v1 = table.sorted_dots.searchsorted(((d - near) / cos + c0, (d + near) / cos + c0))
        # the window's cells whose widened interval reaches d (hi0 >= its lowest end); every
        # vertex's n . p by one product, for the exact test the candidates then take
        keep = hi[i0:i1] >= (d - slack) / cos + c0
        dots = dot_columns(normal, self.verts_t)
        on_plane = v1 > v0 and bool(
            np.abs(dots.take(table.by_dot[v0:v1]) - depth).min() <= TOL.near(depth, self.scale))
        self.last_finder = "drifted table"
        return order[i0:i1].compress(keep), dots, on_plane

    def _interval_table(self, normal: np.ndarray, key: bytes) -> _IntervalTable:
        dots = dot_columns(normal, self.verts_t)
        lo = np.empty(len(self.cells))
        hi = np.empty(len(self.cells))
        for c0 in range(0, len(self.cells), _CHUNK):  # bounded temporaries
            # corner-major (4, M): pairwise minimum / maximum of whole rows (a reduction
            # along rows of 4 runs several times slower)
            sc = np.take(dots, self.cells[c0:c0 + _CHUNK].T)
            part = slice(c0, c0 + sc.shape[1])
            np.minimum(np.minimum(sc[0], sc[1]), np.minimum(sc[2], sc[3]), out=lo[part])
            np.maximum(np.maximum(sc[0], sc[1]), np.maximum(sc[2], sc[3]), out=hi[part])
        extent = float((hi - lo).max(initial=0.0))
        order = np.argsort(lo)  # any order of ties will do (introsort: ~4x a stable sort)
        by_dot = np.argsort(dots)
        return _IntervalTable(key, dots, lo[order], hi[order], order, extent, dots[by_dot],
                              normal.copy(), by_dot)

    def candidate_blocks(self, normal: np.ndarray, depth: float) -> np.ndarray | None:
        """Blocks (of `block` consecutive cells) the hyperplane can reach (None: every block).

        Two levels: super-blocks of SUPER blocks first, then the blocks inside those hit.
        """
        if not len(self.cells):
            return np.zeros(0, dtype=np.int64)
        tol = TOL.window * (abs(depth) + self.scale)
        n_blocks = self.blocks.count
        # very few blocks: test them all at once, skipping the super-block level
        supers = self.supers.reached(normal, depth, tol) if n_blocks > 2 * SUPER else None
        if supers is None or len(supers) == self.supers.count:
            blocks = self.blocks.reached(normal, depth, tol)
        else:  # the blocks of the super-blocks hit, gathered whole (super-major copy)
            groups = np.take(self.blocks_by_super, supers, axis=0, mode="clip")
            hit = _reached(normal, depth, tol, groups[:, :, :6], groups[:, :, 6])
            blocks = np.take(supers, hit // SUPER, mode="clip")
            blocks *= SUPER
            blocks += hit % SUPER
        if len(blocks) == n_blocks:
            return None
        return blocks

    def _frame_map(self, frame: np.ndarray) -> np.ndarray:
        """The matrix taking a `packed` row, as a column, (position, normal, scalars in 4D) to
        the frame's (position, normal in e1, e2, e3; scalars as they are)."""
        n_scalar = len(self.scalars)
        has_normals = self.normals is not None
        matrix = np.zeros((3 * (1 + has_normals) + n_scalar, self.packed.shape[1]))
        matrix[:3, :4] = frame[:3]
        if has_normals:
            matrix[3:6, 4:8] = frame[:3]
        first = 8 if has_normals else 4
        matrix[len(matrix) - n_scalar:, first:] = np.eye(n_scalar)
        return matrix

    def frame_rows(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(per-vertex rows for the cut points to interpolate, the matrix taking interpolated
        rows, as columns, into the frame, or None when they are in it already): the packed 4D
        rows, or for a frame seen twice in a row (a depth slider, a still head) those rows
        mapped into it once, so that its slices skip the product."""
        key = frame.tobytes()
        if self._mapped_key == key:
            return self._mapped, None
        matrix = self._frame_map(frame)
        if self._last_frame_key != key:
            self._last_frame_key = key
            return self.packed, matrix
        self._mapped = matmul_rows(self.packed, matrix.T)
        self._mapped_key = key
        return self._mapped, None

    def take_scratch(self) -> _Scratch:
        """Work buffers (the weld table and the fast path's temporaries), reused between slices.

        Fresh buffers would cost a page fault for every page they touch, which is most of the
        cost of a large slice; stale values are harmless because every slot is written before it
        is read. A concurrent slice of the same mesh finds none here and allocates its own.
        """
        scratch = self.__dict__.pop("_scratch", None)
        return _Scratch() if scratch is None else scratch

    def give_scratch(self, scratch: _Scratch) -> None:
        """Return the work buffers for the next slice."""
        self.__dict__["_scratch"] = scratch


class _Scratch:
    """Named work buffers that grow to the largest size asked for and are then reused."""

    def __init__(self) -> None:
        self.buffers: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        """An uninitialised C-contiguous array of `shape` and `dtype` (a view of the buffer)."""
        size = math.prod(shape)
        buf = self.buffers.get(name)
        if buf is None or buf.size < size or buf.dtype != np.dtype(dtype):
            buf = np.empty(size, dtype=dtype)
            self.buffers[name] = buf
        return buf[:size].reshape(shape)


class _Boxes:
    """Axis-aligned and oriented 4D bounding boxes of consecutive groups of cells.

    The oriented boxes use each group's principal axes: a patch of a curved 3-manifold is thin
    across itself, which an axis-aligned box does not see. Both are conservative, so a group is
    reachable only if both boxes' support intervals along n contain the depth. The per-group
    vectors (AABB centre, OBB centre, the OBB's four half-axes) are stored coordinate-major,
    (4, 6, groups), so one matrix product gives every support value as contiguous rows.
    """

    def __init__(self, verts: np.ndarray, cells: np.ndarray, size: int) -> None:
        m = len(cells)
        nb = -(-m // size)
        self.count = nb
        self.vectors = np.empty((4, 6, nb))
        self.aabb_half = np.empty((4, nb))
        per_chunk = max(1, (1 << 18) // size)  # groups per pass: bounded temporary memory
        for g0 in range(0, nb, per_chunk):
            g1 = min(nb, g0 + per_chunk)
            corners = verts[cells[g0 * size:g1 * size]]
            full = len(corners) // size
            if full:
                self._fill(slice(g0, g0 + full), corners[:full * size].reshape(full, -1, 4))
            if g0 + full < g1:  # the last group, short (never padded: a block may exceed m)
                self._fill(slice(g0 + full, g1), corners[full * size:].reshape(1, -1, 4))

    def _fill(self, sel: slice, pts: np.ndarray) -> None:
        bmin, bmax = pts.min(axis=1), pts.max(axis=1)
        self.vectors[:, 0, sel] = ((bmin + bmax) / 2).T
        self.aabb_half[:, sel] = ((bmax - bmin) / 2).T
        mean = pts.mean(axis=1)
        centred = pts - mean[:, None]
        _, axes = np.linalg.eigh(np.einsum("bpi,bpj->bij", centred, centred))
        local = np.einsum("bpi,bij->bpj", centred, axes)
        lo, hi = local.min(axis=1), local.max(axis=1)
        axis_rows = np.swapaxes(axes, 1, 2)  # rows are the axes
        self.vectors[:, 1, sel] = (mean + np.einsum("bj,bjd->bd", (lo + hi) / 2, axis_rows)).T
        half_axes = axis_rows * ((hi - lo) / 2)[:, :, None]  # (groups, axis, coordinate)
        self.vectors[:, 2:, sel] = np.transpose(half_axes, (2, 1, 0))

    def by_group(self, size: int) -> np.ndarray:
        """The boxes as (ceil(count / size), 4, 7, size): per run of `size` consecutive groups,
        the six vectors and the AABB half-extents, so a run is gathered as one contiguous row.
        Padding groups have NaN vectors: no hyperplane reaches them."""
        n_runs = -(-self.count // size)
        out = np.full((4, 7, n_runs * size), np.nan)
        out[:, :6, :self.count] = self.vectors
        out[:, 6, :self.count] = self.aabb_half
        return np.ascontiguousarray(out.reshape(4, 7, n_runs, size).transpose(2, 0, 1, 3))

    def reached(self, normal: np.ndarray, depth: float, tol: float) -> np.ndarray:
        """Indices of the groups n . x = depth can reach."""
        return _reached(normal, depth, tol, self.vectors, self.aabb_half)


def _reached(normal: np.ndarray, depth: float, tol: float, vectors: np.ndarray,
             half: np.ndarray) -> np.ndarray:
    """Flat indices of the boxes n . x = depth can reach, from their vectors and AABB
    half-extents (see `_Boxes`): (4, 6, g) and (4, g), or runs of them (k, 4, 6, g), (k, 4, g).
    """
    if vectors.ndim == 3:
        support = dot_columns(normal, vectors.reshape(4, -1)).reshape(6, -1)
        reach = dot_columns(np.abs(normal), half)
    else:
        support = np.einsum("i,kijg->jkg", normal, vectors)
        reach = np.einsum("i,kig->kg", np.abs(normal), half)
    support[:2] -= depth
    np.abs(support, out=support)
    reach += tol
    ok = support[0] <= reach
    oreach = support[2] + support[3]
    oreach += support[4]
    oreach += support[5]
    oreach += tol
    ok &= support[1] <= oreach
    return np.flatnonzero(ok)


def _nonzero(mask: np.ndarray) -> np.ndarray:
    """np.flatnonzero of a 1-D mask, without the Python-level wrapper (small slices make
    dozens of such calls, where the wrappers add up)."""
    return mask.nonzero()[0]


class _Aranges:
    """np.arange(n) as a view of one cached array that grows as needed (a fresh arange per
    call is a call and an allocation on every small slice)."""

    def __init__(self, dtype: type = np.int64) -> None:
        self.dtype = dtype
        self.values = np.arange(1 << 12, dtype=dtype)
        self.values.flags.writeable = False

    def get(self, n: int) -> np.ndarray:
        """A read-only view of 0, 1, ..., n - 1."""
        if n > len(self.values):
            self.values = np.arange(max(n, 2 * len(self.values)), dtype=self.dtype)
            self.values.flags.writeable = False
        return self.values[:n]


_ARANGE = _Aranges()
_ARANGE32 = _Aranges(np.int32)

_FEW = 1 << 15  # cut cells up to which the fast path builds triangles in one table pass


def _signed_distance(points: np.ndarray, normal: np.ndarray, depth: float, snap: float
                     ) -> np.ndarray:
    """n . p - depth per point (..., 4), with |s| <= snap set to exactly 0.

    The classification must agree between neighbouring cells, which read the same vertex from
    different gathers. Away from the snap threshold any rounding of the fast product gives the
    same sign; values near it are recomputed by einsum's fixed per-row loop, bit-identical
    whichever array a vertex sits in, so the snap decision is the same everywhere too.
    """
    flat = points.reshape(-1, 4)
    s = np.einsum("ij,j->i", flat, normal)
    s -= depth
    close = np.flatnonzero(np.abs(s) < TOL.recheck * snap)
    if len(close):
        exact = np.einsum("ij,j->i", flat[close], normal) - depth
        exact[np.abs(exact) <= snap] = 0.0
        s[close] = exact
    return s.reshape(points.shape[:-1])


def _signed_distance_all(index: SliceIndex, normal: np.ndarray, depth: float, snap: float,
                         dots: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
    """`_signed_distance` of every vertex of the index (the same snapped zeros, same signs),
    and whether any vertex is near the hyperplane (False: no value is 0). `dots`: every
    vertex's n . p, when already known (the same product)."""
    if dots is None:
        s = dot_columns(normal, index.verts_t)
        s -= depth
    else:
        s = dots - depth
    # one reduction says whether any value is near the threshold (rarely): only then find them
    if np.abs(s).min(initial=np.inf) <= TOL.recheck * snap:
        close = np.flatnonzero(np.abs(s) <= TOL.recheck * snap)
        exact = np.einsum("ij,j->i", np.take(index.verts, close, axis=0), normal) - depth
        exact[np.abs(exact) <= snap] = 0.0
        s[close] = exact
        return s, True
    return s, False


_INDEXES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def slice_index(mesh: Mesh4) -> SliceIndex:
    """The (cached) SliceIndex of a mesh."""
    index = _INDEXES.get(mesh)
    if index is None:
        index = SliceIndex(mesh)
        _INDEXES[mesh] = index
    return index


def hyperplane_from_equation(a: float, b: float, c: float, d: float, e: float
                             ) -> tuple[np.ndarray, float]:
    """a x + b y + c z + d w = e  ->  (unit normal, signed depth along it)."""
    n = np.array([a, b, c, d], dtype=np.float64)
    length = float(np.linalg.norm(n))
    if not np.isfinite(length) or length < 1e-12 or not np.isfinite(e):
        raise GeometryError(f"hyperplane {a} x + {b} y + {c} z + {d} w = {e} is degenerate")
    return n / length, float(e) / length


def slice_mesh(mesh: Mesh4, view: View4, *, index: SliceIndex | None = None) -> Mesh3:
    """Slice by the hyperplane of `view` (normal n = frame[3], depth view.slice_depth), in the
    view's frame (e1, e2, e3)."""
    frame = check_orthonormal(view.frame)
    return _slice(mesh, frame, float(view.slice_depth), index)


def slice_hyperplane(mesh: Mesh4, normal: np.ndarray, depth: float,
                     frame: np.ndarray | None = None, *, index: SliceIndex | None = None
                     ) -> Mesh3:
    """Slice by n . x = depth (n normalised first); output in `frame` (default
    frame_from_normal(n): x, y, z for n = w)."""
    n = np.asarray(normal, dtype=np.float64)
    left_handed = None
    if frame is None:
        f = _default_frame(n)
        left_handed = False  # frame_from_normal's frames are positively oriented
    else:
        f = check_orthonormal(frame)
        length = float(np.linalg.norm(n))
        if length < 1e-12 or abs(f[3] @ (n / length) - 1) > TOL.window:
            raise GeometryError("frame[3] must be the (normalised) slicing normal")
    depth = float(depth)
    if not math.isfinite(depth):
        raise GeometryError(f"slice depth must be finite, got {depth}")
    return _slice(mesh, f, depth, index, left_handed)


_FRAMES: dict[bytes, np.ndarray] = {}


def _default_frame(n: np.ndarray) -> np.ndarray:
    """frame_from_normal(n), remembered for the last few normals (a per-call fixed cost that
    dominates small slices: a slider moves the depth, not the normal)."""
    key = n.tobytes()
    frame = _FRAMES.get(key)
    if frame is None:
        frame = frame_from_normal(n)
        frame.flags.writeable = False
        if len(_FRAMES) >= 64:
            _FRAMES.clear()
        _FRAMES[key] = frame
    return frame


def _empty(mesh: Mesh4, k_out: int) -> Mesh3:
    return Mesh3.trusted(np.zeros((0, 3)), np.zeros((0, k_out), dtype=np.int64),
                         {name: np.zeros(0) for name in mesh.scalars}, None,
                         name=f"{mesh.name} slice")


def _slice(mesh: Mesh4, frame: np.ndarray, depth: float, index: SliceIndex | None,
           left_handed: bool | None = None) -> Mesh3:
    k = mesh.cell_size
    if left_handed is None:
        left_handed = bool(np.linalg.det(frame) < 0)
    normal = frame[3]
    verts = mesh.vertices
    if k == 1:
        s = _signed_distance(verts, normal, depth,
                             TOL.snap(depth, float(np.abs(verts).max(initial=0))))
        keep = np.flatnonzero(s[mesh.cells[:, 0]] == 0)
        ids = np.unique(mesh.cells[keep, 0])
        return Mesh3(verts[ids] @ frame[:3].T, np.arange(len(ids)).reshape(-1, 1),
                     {n: v[ids] for n, v in mesh.scalars.items()}, name=f"{mesh.name} slice")
    index = index or slice_index(mesh)
    if index.mesh is not mesh:
        raise GeometryError("the slice index was built for another mesh")
    verts = index.verts  # the index's (Morton) vertex order; cells and edges index into it
    # a slider's normal: its interval table (tetrahedra), widened for a nearby normal; any
    # other: the vertices' band, or where that is thick the cell blocks
    rows = dots = found = blocks = None
    near = True
    if index.find_candidates:
        found = index.interval_rows(normal, depth) if k == 4 else None
        rows, dots, near = found or index.band_rows(normal, depth)
        if rows is None and found is None:  # a thick band: the blocks that can hold its cells
            blocks = index.candidate_blocks(normal, depth)
            if blocks is not None and 4 * len(blocks) * index.block > len(index.cells):
                blocks = None  # a large share: classifying every cell costs less
            index.last_finder = "blocks"
    if rows is not None and 4 * len(rows) > len(index.cells) and len(index.cells) > _SMALL:
        rows = None  # gathering a large share of the cells costs more than classifying
    index.last_candidates = len(rows) if rows is not None else \
        None if blocks is None else len(blocks) * index.block
    if index.last_candidates is None:
        index.last_finder = "every cell"
    # |s| below the rounding error of the dot product means "on the hyperplane": snapping it
    # to 0 welds the cut at the vertex instead of leaving a cut point an ulp away from it
    snap = TOL.snap(depth, index.scale)
    if k == 4:
        if rows is None and blocks is None:
            fast = _slice_tets(mesh, index, frame, depth, snap, int(left_handed), dots)
            if fast is not None:
                return fast
        elif not near:  # no vertex near the hyperplane: the candidates' fast path
            # the band's candidates are about half cut, the interval table's nearly all
            return _slice_tet_subset(mesh, index, frame, depth, int(left_handed), rows, dots,
                                     blocks=blocks, compact=index.last_finder != "table")
    if blocks is not None:
        rows = (blocks[:, None] * index.block + np.arange(index.block)).ravel()
        rows = rows[rows < len(index.cells)]
    # the general path: any cell size, vertices on the hyperplane
    # np.take: row gathers several times faster than fancy indexing
    cells = index.cells if rows is None else np.take(index.cells, rows, axis=0)
    cell_edges = index.cell_edges if rows is None else np.take(index.cell_edges, rows, axis=0)
    if rows is None or 4 * len(rows) > len(verts):
        s_all = _signed_distance(verts, normal, depth, snap)
        sc = np.take(s_all, cells)

        def s_of(ids: np.ndarray) -> np.ndarray:
            return np.take(s_all, ids)
    else:  # few cells: only their corners, not every vertex of the mesh
        sc = _signed_distance(np.take(verts, cells, axis=0), normal, depth, snap)

        def s_of(ids: np.ndarray) -> np.ndarray:
            return _signed_distance(np.take(verts, ids, axis=0), normal, depth, snap)
    pos = sc >= 0 if depth >= 0 else sc > 0
    if k == 4:
        word = np.ascontiguousarray(pos).view(np.uint32).ravel()  # the sides as one word
        code = (word * _GATHER) >> _SHIFT
    else:
        code = pos[:, 0].astype(np.uint32)
        for i in range(1, k):
            code |= pos[:, i].astype(np.uint32) << np.uint32(i)
    full = (1 << k) - 1
    mixed = np.flatnonzero((code != 0) & (code != full))
    if not len(mixed):
        return _empty(mesh, k - 1)
    code = np.take(code, mixed)
    ce = np.take(cell_edges, mixed, axis=0)
    if k == 4:
        # (K, 2 triangles x 3 corners) global edges, by one flat take
        picks = np.take(TET_TABLE6, code, axis=0)
        picks += (np.arange(len(code)) * 6)[:, None]
        ge6 = np.take(ce, picks)
        ge = np.compress(np.take(TET_PRESENT, code, axis=0).ravel(), ge6.reshape(-1, 3), axis=0)
    elif k == 3:
        ge = np.take_along_axis(ce, np.take(TRI_TABLE, code, axis=0), axis=1)
    else:
        ge = ce
    n_vert = len(verts)
    key = ge + n_vert
    touching = not sc.all()  # any vertex on the hyperplane (a superset check: cheaper)
    if touching:
        ea, eb = index.edges[ge, 0], index.edges[ge, 1]
        za, zb = s_of(ea) == 0, s_of(eb) == 0
        key[za] = ea[za]
        key[zb] = eb[zb]
    # weld: a scatter table over all vertex and edge keys (np.empty: only touched slots are
    # ever read, so it needs no clearing), first occurrence of each key is its output vertex
    flat = key.ravel()
    scratch = index.take_scratch()
    slots = scratch.get("weld", (n_vert + len(index.edges),), np.int64)
    order = np.arange(len(flat))
    slots[flat] = order
    rep = np.take(slots, flat)
    first = np.flatnonzero(rep == order)
    compact = np.empty(len(flat), dtype=np.int64)
    compact[first] = np.arange(len(first))
    out_cells = np.take(compact, rep).reshape(key.shape)
    ukeys = np.take(flat, first)
    index.give_scratch(scratch)

    on_edge = ukeys >= n_vert
    a = ukeys.copy()
    b = ukeys.copy()
    t = np.zeros(len(ukeys))
    e_ids = ukeys[on_edge] - n_vert
    ends = np.take(index.edges, e_ids, axis=0)
    ea_u, eb_u = ends[:, 0], ends[:, 1]
    a[on_edge], b[on_edge] = ea_u, eb_u
    sa, sb = s_of(ea_u), s_of(eb_u)
    t[on_edge] = sa / (sa - sb)
    f3 = np.ascontiguousarray(frame[:3].T)
    if rows is None and 2 * len(verts) < len(ukeys):
        frame_coords = matmul_rows(verts, f3)  # every vertex once, then 3D rows gathered
        ya, yb = np.take(frame_coords, a, axis=0), np.take(frame_coords, b, axis=0)
    else:
        ya = matmul_rows(np.take(verts, a, axis=0), f3)
        yb = matmul_rows(np.take(verts, b, axis=0), f3)
    out_v = ya + t[:, None] * (yb - ya)
    scalars = {}
    for name, v in index.scalars.items():
        va, vb = np.take(v, a), np.take(v, b)
        scalars[name] = va + t * (vb - va)
    normals = None
    if index.normals is not None and k == 4:
        n3a, n3b = matmul_rows(index.normals[a], f3), matmul_rows(index.normals[b], f3)
        n3 = n3a + t[:, None] * (n3b - n3a)
        length = np.linalg.norm(n3, axis=1, keepdims=True)
        normals = n3 / np.where(length > 0, length, 1.0)

    if k == 2:
        out_cells = np.arange(len(ukeys)).reshape(-1, 1)
    else:
        if left_handed and k == 4:
            out_cells = out_cells[:, [0, 2, 1]]
        if touching:
            out_cells = _drop_degenerate(out_cells, ukeys, n_vert)
            used = np.zeros(len(ukeys), dtype=bool)
            used[out_cells.ravel()] = True
            if not used.all():
                remap = np.cumsum(used) - 1
                out_cells = remap[out_cells]
                out_v = out_v[used]
                scalars = {name: v[used] for name, v in scalars.items()}
                normals = None if normals is None else normals[used]
    # valid by construction (finite: |t| <= 1 between finite vertices; indices compacted)
    return Mesh3.trusted(out_v, out_cells, scalars, normals, name=index.slice_name)


def _slice_tets(mesh: Mesh4, index: SliceIndex, frame: np.ndarray, depth: float, snap: float,
                flip: int, dots: np.ndarray | None = None) -> Mesh3 | None:
    """Every tetrahedron in generic position: the fast path for large cuts (None if a vertex
    lies on the hyperplane, which the general path handles exactly); `dots`: every vertex's
    n . p when a candidate finder has it already.

    With no vertex on the hyperplane every cut point lies inside a cut edge, so the welded
    output vertices are the cut edges themselves, numbered in edge order by one pass over the
    mesh's edge table. Triangles come from each cell's sign pattern through tables of local
    edges, the two-triangle and one-triangle cases apart (no compaction pass). Temporaries
    live in reused scratch buffers and gathers are clipped np.takes (indices are valid by
    construction), which skips numpy's bounds check and output buffering: large slices are
    dominated by page faults otherwise.
    """
    scratch = index.take_scratch()
    try:
        verts, normal = index.verts, frame[3]
        n_edges = len(index.edge_a)
        # every vertex by one contiguous product
        s_all, close = _signed_distance_all(index, normal, depth, snap, dots)
        if close and not s_all.all():
            return None
        pos_v = (s_all > 0).view(np.uint8)
        m = len(index.cells)
        corner = np.take(pos_v, index.cells, mode="clip",
                         out=scratch.get("corner", (m, 4), np.uint8))
        code = np.multiply(corner.view(np.uint32).reshape(m), _GATHER,
                           out=scratch.get("code", (m,), np.uint32))
        code >>= _SHIFT
        count = np.take(TET_COUNT_U8, code, out=scratch.get("count", (m,), np.uint8),
                        mode="clip")
        mixed = np.flatnonzero(count)
        if not len(mixed):
            return _empty(mesh, 3)
        flat_edges = index.cell_edges_flat
        if len(mixed) <= _FEW:
            # few cut cells: one table pass for both cases and one compaction, which beats two
            # passes on per-call overhead (for many, the compaction pass costs more)
            code_m = np.take(code, mixed, mode="clip")
            local = np.take(TET_PAIR6[flip], code_m, axis=0, mode="clip")
            local += (mixed * 6)[:, None]
            present = np.take(TET_PRESENT, code_m, axis=0, mode="clip").reshape(-1)
            corners = np.compress(present, np.take(flat_edges, local, mode="clip").reshape(-1, 3),
                                  axis=0).reshape(-1)
        else:
            if len(mixed) == m:
                two = np.flatnonzero(count == 2)
                one = np.flatnonzero(count == 1)
            else:  # split the mixed cells only
                is_two = np.take(count, mixed, mode="clip") == 2
                two, one = mixed[is_two], mixed[~is_two]
            n2, n1 = len(two), len(one)
            corners = scratch.get("edge", (3 * (2 * n2 + n1),), np.int64)
            for sel, table, width, lo in ((two, TET_PAIR6[flip], 6, 0),
                                          (one, TET_ONE3[flip], 3, 6 * n2)):
                if not len(sel):
                    continue
                # flat positions in cell_edges: 6 * row + the case's local edge
                local = np.take(table, np.take(code, sel, mode="clip"), axis=0, mode="clip",
                                out=scratch.get("local", (len(sel), width), np.int64))
                local += (sel * 6)[:, None]  # same dtypes, in place: no casting buffers
                np.take(flat_edges, local, mode="clip",
                        out=corners[lo:lo + width * len(sel)].reshape(len(sel), width))
        # only the slots of cut edges are ever read, so the table needs no clearing
        vertex_of_edge = scratch.get("vertex_of_edge", (n_edges,), np.int64)
        # every cut edge of the mesh is used: number them in edge order
        cut = np.not_equal(
            np.take(pos_v, index.edge_a, out=scratch.get("pa", (n_edges,), np.uint8),
                    mode="clip"),
            np.take(pos_v, index.edge_b, out=scratch.get("pb", (n_edges,), np.uint8),
                    mode="clip"),
            out=scratch.get("cut", (n_edges,), bool))
        cut_ids = np.flatnonzero(cut)
        n_out = len(cut_ids)
        vertex_of_edge[cut_ids] = np.arange(n_out)
        out_cells = np.take(vertex_of_edge, corners, mode="clip").reshape(-1, 3)

        f3 = np.ascontiguousarray(frame[:3].T)
        if 2 * len(verts) < n_out:
            # many cut points: every vertex to frame coordinates once, ends gathered as rows
            a = np.take(index.edge_a, cut_ids, mode="clip")
            b = np.take(index.edge_b, cut_ids, mode="clip")
            sa = np.take(s_all, a, mode="clip")
            t = np.take(s_all, b, mode="clip")
            np.subtract(sa, t, out=t)
            np.divide(sa, t, out=t)  # sa / (sa - sb), in [0, 1]: the ends have opposite signs
            coords = matmul_rows(verts, f3, scratch.get("coords", (len(verts), 3), np.float64))
            ya = np.take(coords, a, axis=0, mode="clip",
                         out=scratch.get("ya", (n_out, 3), np.float64))
            out_v = np.take(coords, b, axis=0, mode="clip")
            out_v -= ya
            out_v *= t[:, None]
            out_v += ya

            def at_cuts(values: np.ndarray) -> np.ndarray:
                lo, hi = np.take(values, a, axis=0, mode="clip"), np.take(values, b, axis=0,
                                                                         mode="clip")
                hi -= lo
                hi *= t if hi.ndim == 1 else t[:, None]
                hi += lo
                return hi
        else:  # few: both ends of every cut edge in one gather per quantity
            ends = np.take(index.edges, cut_ids, axis=0, mode="clip")  # (n_out, 2)
            s_ends = np.take(s_all, ends, mode="clip")
            t = s_ends[:, 0] / (s_ends[:, 0] - s_ends[:, 1])
            flat_ends = ends.reshape(-1)

            def at_cuts(values: np.ndarray) -> np.ndarray:
                pair = np.take(values, flat_ends, axis=0, mode="clip").reshape(
                    (n_out, 2) + values.shape[1:])
                out = pair[:, 1] - pair[:, 0]
                out *= t if out.ndim == 1 else t[:, None]
                out += pair[:, 0]
                return out

            pair = matmul_rows(np.take(verts, flat_ends, axis=0, mode="clip"), f3).reshape(
                n_out, 2, 3)
            out_v = pair[:, 1] - pair[:, 0]
            out_v *= t[:, None]
            out_v += pair[:, 0]
        scalars = {name: at_cuts(v) for name, v in index.scalars.items()}
        normals = None
        if index.normals is not None:
            n3 = matmul_rows(at_cuts(index.normals), f3)  # linear: interpolate, then rotate
            length = np.sqrt(np.einsum("ij,ij->i", n3, n3))[:, None]
            normals = n3 / np.where(length > 0, length, 1.0)
        # valid by construction (finite: t in [0, 1] between finite vertices; every output
        # vertex is a cut edge of some mixed cell, so every vertex is used)
        return Mesh3.trusted(out_v, out_cells, scalars, normals, name=index.slice_name)
    finally:
        index.give_scratch(scratch)


def _slice_tet_subset(mesh: Mesh4, index: SliceIndex, frame: np.ndarray, depth: float,
                      flip: int, rows: np.ndarray | None, dots: np.ndarray, *,
                      blocks: np.ndarray | None = None, compact: bool = False) -> Mesh3:
    """Tetrahedra of the candidate cell `rows` (or of whole `blocks` of cells), none with a
    vertex near the hyperplane (the general path handles those exactly); `dots`: every
    vertex's n . p; `compact`: keep only the cut candidates before the tables (worth it when
    many are not cut; always done for blocks).

    The small-slice path, where per-call overhead rules: every candidate gets a case code from
    its four sign bytes read as one word, the uncut ones are dropped (unless nearly all are cut,
    as the interval table's are) and the tables' absent triangles compressed away; the cut
    points interpolate one packed row per edge end (position, normal, scalars) in 4D, mapped
    into the frame by one product (none for a frame whose rows are kept mapped).
    """
    if blocks is not None:  # whole blocks: padding cells are never cut
        corner_ids = index.block_cells.take(blocks, axis=0, mode="clip").reshape(-1, 4)
    else:
        corner_ids = index.cells.take(rows, axis=0, mode="clip")
    if not len(corner_ids):
        return _empty(mesh, 3)
    # the corners' sides (n . p > depth is n . p - depth > 0: no subtraction), as one word
    code = np.greater(dots.take(corner_ids, mode="clip"), depth).view(np.uint32).reshape(
        len(corner_ids)) * _GATHER
    code >>= _SHIFT
    if compact or blocks is not None:
        cut = _nonzero(TET_COUNT_U8.take(code, mode="clip"))
        code = code.take(cut, mode="clip")
        if blocks is None:
            rows = rows.take(cut, mode="clip")
        else:  # a cut cell's row from its block and its place in it
            width = index.block_width
            rows = blocks.take(cut // width, mode="clip")
            rows *= index.block
            rows += cut % width
    # flat positions in cell_edges (6 * row + the case's local edges), both triangles per
    # cell; the absent ones (one-triangle and uncut cases) compressed away
    local = _PAIR6_BY_FLIP[flip].take(code, axis=0, mode="clip")
    local += (rows * 6)[:, None]
    present = TET_PRESENT.take(code, axis=0, mode="clip").reshape(-1)
    corners = index.cell_edges_flat.take(local, mode="clip").reshape(-1, 3).compress(
        present, axis=0).reshape(-1)
    if not len(corners):
        return _empty(mesh, 3)
    # weld: the first occurrence of each cut edge among the corners is its output vertex (only
    # the slots of these edges are read, so the scratch table needs no clearing)
    scratch = index.take_scratch()
    vertex_of_edge = scratch.get("vertex_of_edge", (len(index.edge_a),), np.int64)
    order = _ARANGE.get(len(corners))
    vertex_of_edge[corners] = order
    cut_ids = corners.compress(vertex_of_edge.take(corners, mode="clip") == order)
    n_out = len(cut_ids)
    vertex_of_edge[cut_ids] = _ARANGE.get(n_out)
    out_cells = vertex_of_edge.take(corners, mode="clip").reshape(-1, 3)
    index.give_scratch(scratch)

    # the ends as [every a..., every b...]: both halves of each gather below are contiguous
    ends = index.edges_t.take(cut_ids, axis=1, mode="clip").reshape(-1)
    # t = (n . a - depth) / (n . a - n . b), in (0, 1): the ends lie on either side
    ends_dots = dots.take(ends, mode="clip")
    t = ends_dots[:n_out] - depth
    np.divide(t, ends_dots[:n_out] - ends_dots[n_out:], out=t)
    # interpolated (position, normal, scalars: one packed row per end; random gathers read
    # whole rows), then by one product into the frame and coordinate-major (linear, so the
    # order does not matter; the normals' lengths then run along contiguous rows)
    source, matrix = index.frame_rows(frame)
    pair = source.take(ends, axis=0, mode="clip")
    start = pair[:n_out]
    mapped = pair[n_out:] - start
    mapped *= t[:, None]
    mapped += start
    if matrix is not None:
        mapped = matmul_columns(matrix, mapped.T)
    elif index.normals is not None:
        mapped = np.ascontiguousarray(mapped.T)
    else:
        mapped = mapped.T  # rows in the frame already: views of them
    out_v = mapped[:3].T  # views (trusted meshes may be strided)
    normals = None
    if index.normals is not None:
        nx, ny, nz = mapped[3:6]
        length = nx * nx
        length += ny * ny
        length += nz * nz
        np.sqrt(length, out=length)
        np.maximum(length, 1e-300, out=length)  # a zero normal stays zero (0 / tiny)
        normals = (mapped[3:6] / length).T
    first_scalar = 3 if index.normals is None else 6
    scalars = {name: mapped[first_scalar + i] for i, name in enumerate(index.scalars)}
    # valid by construction (finite: t in (0, 1) between finite vertices; every output vertex
    # is a cut edge of some cut cell, so every vertex is used)
    return Mesh3.trusted(out_v, out_cells, scalars, normals, name=index.slice_name)


def _drop_degenerate(cells: np.ndarray, ukeys: np.ndarray, n_vert: int) -> np.ndarray:
    """Remove cells with a repeated vertex and cancel coplanar duplicates."""
    srt = np.sort(cells, axis=1)
    cells = cells[np.all(srt[:, 1:] != srt[:, :-1], axis=1)]
    # duplicates can only be made of on-hyperplane vertices (a face lying in the hyperplane)
    flat_face = np.all(ukeys[cells] < n_vert, axis=1)
    if flat_face.sum() < 2:
        return cells
    dup = cells[flat_face]
    rest = cells[~flat_face]
    srt = np.sort(dup, axis=1)
    _, first, inverse = np.unique(srt, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    if cells.shape[1] == 2:
        return np.concatenate([rest, dup[first]])
    # +1 for windings that are an even permutation of the sorted order, -1 for odd ones
    rolled = np.all(dup == srt, axis=1) | np.all(dup == srt[:, [1, 2, 0]], axis=1) | \
        np.all(dup == srt[:, [2, 0, 1]], axis=1)
    net = np.bincount(inverse, weights=np.where(rolled, 1.0, -1.0))
    keep_groups = np.flatnonzero(net != 0)
    kept = srt[first[keep_groups]]
    odd = net[keep_groups] < 0
    kept[odd] = kept[odd][:, [0, 2, 1]]
    return np.concatenate([rest, kept])
