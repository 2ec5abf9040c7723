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
|s| within the rounding error of the dot product (`Tolerance`), snapped to 0. Zero-volume input
cells are dropped when the index is built (counted, logged once).

Orientation. A tetrahedron (p0, p1, p2, p3) faces along cross4(p1-p0, p2-p0, p3-p0) (see
`transforms.cross4`); its section triangles are wound so that their 3D normal points along the
projection of that 4D normal onto the hyperplane, i.e. outward for an outward 3-manifold. The
winding depends only on the sign pattern, so it comes from a table (`slice_tables`).

Structure. A slice asks `SliceIndex.candidates` for the cells that can be cut (`Candidates`:
their rows, every vertex's n . p, whether a vertex may lie on the hyperplane), then one kernel
(`_cut`) classifies those cells, takes their pieces from the case tables, welds the cut points
by edge and interpolates them; where a vertex may lie on the hyperplane the same kernel takes
its exact path (snapped distances, cut points welded by vertex, collapsed pieces dropped).

Finding the candidates. `SliceIndex` keeps cells and vertices in Morton order (nearby cells in
nearby memory), the mesh's unique edges, the cells of each vertex and each vertex's reach (its
longest edge). The finders, each returning `Candidates`:
- a depth slider's interval table (`SliceIndex.interval_rows`): for a normal used twice in a
  row, the cells sorted by their lowest n . p give nearly exactly the cut cells by one binary
  search; a normal turned a little from the table's reuses it with the window shifted and
  widened by a bound on how far any vertex's n . p can have moved ('drifted table');
- the band (`SliceIndex.band_rows`): a cut cell has a vertex within its reach of the
  hyperplane on each side, so the cells of the vertices in that one-sided band hold every cut
  cell, for any normal;
- where the band is thick (a slice through the middle), whole blocks of Morton-consecutive
  cells whose 4D bounding boxes the hyperplane reaches (`SliceIndex.candidate_blocks`);
- every cell, where the candidates would be a large share of them.
"""

from __future__ import annotations

import logging
import math
import threading
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.products import dot_columns, matmul_columns, matmul_rows
from server.fourd.slice_tables import CASES, LOCAL_EDGES, case_codes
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
_CHUNK = 1 << 20  # cells per pass of the index build: bounded temporaries for 10^7 cells
_CUT_CHUNK = 1 << 15  # cells per pass of a full slice: temporaries that stay in cache
# cells up to which a mesh's large-share slices still take the candidates (cheaper per call
# than the full pass, which pays off only for many cells)
_SMALL = 4096
# a widened window (see `SliceIndex.interval_rows`) is used while it spans at most this many
# times the cells of the unwidened one (plus a few): beyond that the band costs less (a
# tighter bound rebuilt the window too often under a turning normal, a looser one scanned more
# than the band once the normal turned faster)
_LOOSE = 2.0


class Candidates(NamedTuple):
    """What a finder says about one hyperplane: the cells to examine and what it learnt."""

    rows: np.ndarray | None  # rows of cells that include every cut one (None: every cell)
    dots: np.ndarray  # every vertex's n . p
    near: bool  # whether a vertex may lie on the hyperplane (then the exact path)


def _spread_table(bits: int) -> np.ndarray:
    """v -> v's bits spread 4 apart (bit i to bit 4 i), for interleaving four coordinates."""
    v = np.arange(1 << bits, dtype=np.int64)
    out = np.zeros_like(v)
    for bit in range(bits):
        out |= ((v >> bit) & 1) << (4 * bit)
    return out


_SPREAD8 = _spread_table(8)


def _morton(points: np.ndarray) -> np.ndarray:
    """Morton (Z-order) keys of (M, 4) points, so nearby cells get nearby positions."""
    lo = points.min(axis=0)
    span = np.maximum(points.max(axis=0) - lo, 1e-300)
    q = np.minimum(((points - lo) / span * 256).astype(np.int64), 255)
    key = np.take(_SPREAD8, q[:, 0])
    for axis in range(1, 4):  # one table lookup per axis, not one pass per bit
        key |= np.take(_SPREAD8, q[:, axis]) << axis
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
        self.cell_size = k = mesh.cell_size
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
        centroids = np.empty((len(cells), 4))
        ok = np.ones(len(cells), dtype=bool)
        scale2 = max(float(np.ptp(verts, axis=0).max()) ** 2, 1e-300) if len(verts) else 1.0
        for c0 in range(0, len(cells), _CHUNK):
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
            cells = np.ascontiguousarray(cells[np.argsort(_morton(centroids), kind="stable")])
        del centroids
        self.cells = cells
        m = len(cells)
        self.block = BLOCK
        if m:
            self.blocks = _Boxes(verts, cells, BLOCK)
            self.supers = _Boxes(verts, cells, BLOCK * SUPER)
            self.blocks_by_super = self.blocks.by_group(SUPER)
        else:
            self.blocks = self.supers = self.blocks_by_super = None
        self.scale = float(np.abs(verts).max()) if len(verts) else 1.0
        n_vert = len(verts)
        pairs = np.array(LOCAL_EDGES.get(k, []), dtype=np.int64).reshape(-1, 2)
        if m and len(pairs):
            a, b = cells[:, pairs[:, 0]], cells[:, pairs[:, 1]]
            keys = np.minimum(a, b) * n_vert + np.maximum(a, b)
            uniq, inverse = np.unique(keys.ravel(), return_inverse=True)
            self.edges = np.stack([uniq // n_vert, uniq % n_vert], axis=1)
            self.cell_edges = inverse.reshape(m, len(pairs))
        else:
            self.edges = np.zeros((0, 2), dtype=np.int64)
            self.cell_edges = np.zeros((0, len(pairs)), dtype=np.int64)
        self.cell_edges_flat = self.cell_edges.reshape(-1)
        # the ends of every weld key, as two rows: keys 0..E-1 are the edges (a cut point
        # inside), E + v the vertex v itself (a cut point on a vertex: both ends v)
        on_vertex = np.arange(n_vert)
        self.key_ends = np.concatenate([self.edges.T, [on_vertex, on_vertex]], axis=1)
        # per vertex, all a cut point interpolates (position, normal, scalars) as one row: a
        # slice gathers both ends of its cut edges once and maps them by one product
        columns = [verts] + ([self.normals] if self.normals is not None else []) + \
            [np.asarray(v, dtype=np.float64)[:, None] for v in self.scalars.values()]
        self.packed = np.ascontiguousarray(np.concatenate(columns, axis=1))
        self._build_band(cells)
        self._local = threading.local()  # see `work_table`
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
        # (int32 while the cells fit: the band's gathers and its dedupe move half the bytes)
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

    def candidates(self, normal: np.ndarray, depth: float) -> Candidates:
        """The cells a slice by n . x = depth examines: the first finder that narrows them down
        (a slider's table, else the band, else where it is thick the blocks), or every cell
        where they would be a large share (classifying every cell then costs less)."""
        if not self.find_candidates:
            dots = dot_columns(normal, self.verts_t)
            found = Candidates(None, dots, self._any_near(dots, depth))
        else:
            found = self.interval_rows(normal, depth)
            if found is None:
                found = self.band_rows(normal, depth)
                if found.rows is None:
                    found = found._replace(rows=self.block_rows(normal, depth))
            if found.rows is not None and 4 * len(found.rows) > len(self.cells) > _SMALL:
                found = found._replace(rows=None)
        if found.rows is None:
            self.last_finder = "every cell"
        self.last_candidates = None if found.rows is None else len(found.rows)
        return found

    def _any_near(self, dots: np.ndarray, depth: float) -> bool:
        near = TOL.near(depth, self.scale)
        return bool(np.abs(dots - depth).min(initial=np.inf) <= near)

    def band_rows(self, normal: np.ndarray, depth: float) -> Candidates:
        """The band finder: the rows of every cell n . x = depth can cut, from the vertices
        near the hyperplane (rows None: a thick band, left to `block_rows`).

        A cut cell has a vertex u below the hyperplane and one v on or above it; u and v share
        an edge (every pair of a simplex's corners does), so 0 <= s_v <= s_v - s_u <=
        |p_v - p_u| <= reach_v (s = n . p - depth, reach_v: v's longest edge), and likewise
        -reach_u <= s_u <= 0. The cells of the vertices with -near <= s <= reach on one side
        (vertices that may lie on the hyperplane included, whichever side they count on)
        therefore hold every cut cell; the side away from the mesh's centre is taken (a cap's
        band holds the cap, not the bulk beyond it), and each cell kept once.
        """
        self.last_finder = "band"
        dots = dot_columns(normal, self.verts_t)
        s = dots - depth
        near = TOL.near(depth, self.scale)
        if depth < float(normal @ self.centre):
            np.negative(s, out=s)
        band = np.flatnonzero((s >= -near) & (s <= self.reach))
        on_plane = bool(np.abs(s[band]).min(initial=np.inf) <= near)
        start = self.vertex_start[band]
        count = self.vertex_start[band + 1] - start
        total = int(count.sum())
        if 8 * total > len(self.cells) > _SMALL:
            # a thick band (cells counted up to four times): gathering its cells one by one
            # costs more than the blocks that hold them
            return Candidates(None, dots, on_plane)
        # the band's runs of vertex_cells, concatenated: each run's start, less the length of
        # the runs before it, repeated over the run and added to a running count
        start -= np.cumsum(count) - count
        pos = np.repeat(start, count)
        pos += np.arange(total)
        cand = self.vertex_cells.take(pos)
        return Candidates(cand.compress(_once(cand, self.work_table("cells"))), dots, on_plane)

    def block_rows(self, normal: np.ndarray, depth: float) -> np.ndarray | None:
        """The rows for a thick band: the cells of the blocks n . x = depth can reach (None:
        every block)."""
        self.last_finder = "blocks"
        blocks = self.candidate_blocks(normal, depth)
        if blocks is None:
            return None
        rows = (blocks[:, None] * BLOCK + np.arange(BLOCK)).reshape(-1)
        return rows[rows < len(self.cells)]  # the last block may be short

    def interval_rows(self, normal: np.ndarray, depth: float) -> Candidates | None:
        """The interval-table finder: candidates from the table of `normal` or of a nearby
        normal, or None when there is none that helps (rows None: a large share).

        The table (cells sorted by their lowest n0 . p, with the largest extent) is built the
        second time in a row a slice uses the same normal (a depth slider): one binary search
        and one comparison then give nearly exactly the cut cells, with no pass over the
        vertices. For a new normal n near n0 (a still head's frame jittering, a slow turn) it
        still bounds the reach: n . p - n0 . p = (n - n0) . c + (n - n0) . (p - c), the last
        term at most |n - n0| R (R: the vertices' radius about their box centre c), so the
        cells the hyperplane can cut are those whose interval, shifted and widened by that
        much, holds the depth (a superset, with every vertex's n . p by one product). Once the
        window spans more than _LOOSE times the unwidened one the band takes over (a rebuild
        for a turning normal would not pay for itself against the few tight slices it would
        serve). -n reads the table mirrored.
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
        lo, hi, extent = table.lo, table.hi, table.extent
        scale = abs(depth) + self.scale
        tol = TOL.window * scale
        near = TOL.near(depth, self.scale)
        j0, j1 = table.sorted_dots.searchsorted((depth - near, depth + near))
        # a cell reaches depth iff lo <= depth <= hi, and hi <= lo + extent
        i0, i1 = lo.searchsorted((depth - extent - tol, depth + tol))
        self.last_finder = "table"
        if 4 * (i1 - i0) > len(lo) > _SMALL:  # a large share: every cell
            return Candidates(None, table.dots, bool(j1 > j0))
        rows = table.order[i0:i1].compress(hi[i0:i1] >= depth - tol)
        return Candidates(rows, table.dots, bool(j1 > j0))

    def _drifted_rows(self, table: _IntervalTable, normal: np.ndarray, depth: float
                      ) -> Candidates | None:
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
        tol = TOL.window * (abs(depth) + self.scale)
        c0 = float(n0 @ self.centre)
        d = sign * depth - float(turned @ self.centre)  # the depth of n . p' = d
        slack = sin * self.radius + tol
        if 2 * slack > (_LOOSE - 1) * extent:  # wider than _LOOSE unwidened ones: loose
            return None
        # global window first: cos lo0' - sin R <= d <= cos hi0' + sin R, hi0 <= lo0 + extent
        i0, i1, j0, j1 = lo.searchsorted(((d - slack) / cos + c0 - extent, (d + slack) / cos + c0,
                                          d / cos + c0 - extent - tol, d / cos + c0 + tol))
        k, k0 = int(i1 - i0), int(j1 - j0)  # this window's span; the unwidened one's
        dots = dot_columns(normal, self.verts_t)
        self.last_finder = "drifted table"
        if 4 * k0 > len(lo) > _SMALL:  # a large share even for a fresh table: every cell
            return Candidates(None, dots, self._any_near(dots, depth))
        if k > _LOOSE * k0 + 64:
            return None  # loose: the band
        # a vertex that may lie on the hyperplane has n0 . p within the window widened by the
        # same slack: those few are then read exactly (a window as wide as the tilt catches a
        # vertex an ulp off the hyperplane's depth far more often than one on it)
        near = TOL.near(depth, self.scale)
        v0, v1 = table.sorted_dots.searchsorted(((d - near - slack) / cos + c0,
                                                 (d + near + slack) / cos + c0))
        on_plane = v1 > v0 and bool(
            np.abs(dots[table.by_dot[v0:v1]] - depth).min() <= near)
        # the window's cells whose widened interval reaches d (hi0 >= its lowest end)
        rows = order[i0:i1].compress(hi[i0:i1] >= (d - slack) / cos + c0)
        return Candidates(rows, dots, on_plane)

    def _interval_table(self, normal: np.ndarray, key: bytes) -> _IntervalTable:
        dots = dot_columns(normal, self.verts_t)
        lo = np.empty(len(self.cells))
        hi = np.empty(len(self.cells))
        for c0 in range(0, len(self.cells), _CHUNK):  # bounded temporaries
            # corner-major (k, M): the reductions run along whole rows
            sc = np.take(dots, self.cells[c0:c0 + _CHUNK].T)
            part = slice(c0, c0 + sc.shape[1])
            sc.min(axis=0, out=lo[part])
            sc.max(axis=0, out=hi[part])
        extent = float((hi - lo).max(initial=0.0))
        order = np.argsort(lo)  # any order of ties will do: no need for a stable sort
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
            groups = np.take(self.blocks_by_super, supers, axis=0)
            hit = _reached(normal, depth, tol, groups[:, :, :6], groups[:, :, 6])
            blocks = supers[hit // SUPER] * SUPER + hit % SUPER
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

    def work_table(self, of: str) -> np.ndarray:
        """This thread's work table with a slot per cell (`of` "cells", in the cells' row
        dtype) or per weld key ("keys"), reused between slices: a fresh one would cost a page
        fault for every page a slice touches. Its contents never matter, as every slot is
        written before it is read; one per thread, so that concurrent slices of one mesh never
        share it."""
        table = getattr(self._local, of, None)
        if table is None:
            table = np.empty(len(self.cells), dtype=self.vertex_cells.dtype) if of == "cells" \
                else np.empty(self.key_ends.shape[1], dtype=np.int64)
            setattr(self._local, of, table)
        return table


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


def _once(keys: np.ndarray, table: np.ndarray) -> np.ndarray:
    """A mask keeping one occurrence of each value of `keys`, by a scatter of positions into
    `table` (indexed by key; its contents do not matter) read back: a position survives where
    it is the one its key's slot kept."""
    order = np.arange(len(keys), dtype=table.dtype)
    table[keys] = order
    return table[keys] == order


def _signed_distance(points: np.ndarray, normal: np.ndarray, depth: float, snap: float,
                     dots: np.ndarray | None = None) -> np.ndarray:
    """n . p - depth per point (..., 4), with |s| <= snap set to exactly 0; `dots`: n . p of
    the points (flat), when known.

    The classification must agree between neighbouring cells, which read the same vertex from
    different gathers. Away from the snap threshold any rounding of the fast product gives the
    same sign; values near it are recomputed by einsum's fixed per-row loop, bit-identical
    whichever array a vertex sits in, so the snap decision is the same everywhere too.
    """
    flat = points.reshape(-1, 4)
    s = np.einsum("ij,j->i", flat, normal) if dots is None else dots.copy()
    s -= depth
    close = np.flatnonzero(np.abs(s) < TOL.recheck * snap)
    if len(close):
        exact = np.einsum("ij,j->i", flat[close], normal) - depth
        exact[np.abs(exact) <= snap] = 0.0
        s[close] = exact
    return s.reshape(points.shape[:-1])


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
    """frame_from_normal(n), remembered for the last few normals (a slider moves the depth,
    not the normal; one frame object per normal also lets `SliceIndex.frame_rows` keep the
    vertices mapped into it)."""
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
    if left_handed is None:
        left_handed = bool(np.linalg.det(frame) < 0)
    if mesh.cell_size == 1:
        return _points_on_hyperplane(mesh, frame, depth)
    index = index or slice_index(mesh)
    if index.mesh is not mesh:
        raise GeometryError("the slice index was built for another mesh")
    return _cut(mesh, index, frame, depth, int(left_handed),
                index.candidates(frame[3], depth))


def _points_on_hyperplane(mesh: Mesh4, frame: np.ndarray, depth: float) -> Mesh3:
    """Points slice to those of them on the hyperplane."""
    verts = mesh.vertices
    snap = TOL.snap(depth, float(np.abs(verts).max(initial=0)))
    s = _signed_distance(verts, frame[3], depth, snap)
    ids = np.unique(mesh.cells[s[mesh.cells[:, 0]] == 0, 0])
    return Mesh3(verts[ids] @ frame[:3].T, np.arange(len(ids)).reshape(-1, 1),
                 {n: v[ids] for n, v in mesh.scalars.items()}, name=f"{mesh.name} slice")


def _cut(mesh: Mesh4, index: SliceIndex, frame: np.ndarray, depth: float, flip: int,
         found: Candidates) -> Mesh3:
    """The slice of the candidate cells: each cut cell's pieces from the case tables, their
    corners welded into one vertex per cut edge and interpolated along it.

    The exact path, where a vertex lies on the hyperplane (`found.near` says it may), differs
    only where such a vertex is met: distances within the rounding error snapped to 0, ties
    classified to one side, a cut point on such a vertex welded by the vertex, and the pieces
    this collapses dropped.
    """
    k = index.cell_size
    rows, dots = found.rows, found.dots
    n_edges = len(index.edges)
    exact = False
    values, offset = dots, depth
    if found.near:
        s = _signed_distance(index.verts, frame[3], depth, TOL.snap(depth, index.scale), dots)
        values, offset, exact = s, 0.0, not s.all()
    # a vertex on the hyperplane counts on the far side for depth >= 0, the near side else
    # (for values off it, >= and > agree)
    side = np.greater_equal if depth >= 0 else np.greater
    # weld: a table from key to output vertex
    table = index.work_table("keys")
    if rows is None and not exact:
        # every cell: every cut edge of the mesh is used, numbered by one pass over the edges;
        # the cells are cut in chunks, whose temporaries stay in cache
        vertex_side = side(values, offset)
        ends = index.key_ends[:, :n_edges]
        used = np.flatnonzero(vertex_side.take(ends[0]) != vertex_side.take(ends[1]))
        table[used] = np.arange(len(used))
        out_cells = np.concatenate([table.take(_pieces(
            index, flip, case_codes(vertex_side.take(index.cells[c0:c0 + _CUT_CHUNK])), c0))
            for c0 in range(0, len(index.cells), _CUT_CHUNK)])
    else:
        cells = index.cells if rows is None else index.cells.take(rows, axis=0)
        keys = _pieces(index, flip, case_codes(side(values.take(cells), offset)),
                       0 if rows is None else rows)
        if exact:  # a corner whose edge ends on the hyperplane is that end
            a, b = index.key_ends[:, keys]
            keys = np.where(values[a] == 0, n_edges + a,
                            np.where(values[b] == 0, n_edges + b, keys))
        # the keys these pieces use, numbered
        flat = keys.reshape(-1)
        used = flat.compress(_once(flat, table))
        table[used] = np.arange(len(used))
        out_cells = table.take(keys)
    if exact and k > 2:
        out_cells = _drop_degenerate(out_cells, used >= n_edges)
        kept = np.zeros(len(used), dtype=bool)
        kept[out_cells] = True
        out_cells = (np.cumsum(kept) - 1)[out_cells]
        used = used[kept]
    if k == 2:  # points: one cell each
        out_cells = np.arange(len(used)).reshape(-1, 1)
    if not len(out_cells):
        return _empty(mesh, k - 1)
    return _interpolate(index, frame, used, values, offset, out_cells, exact)


def _pieces(index: SliceIndex, flip: int, code: np.ndarray, rows: np.ndarray | int
            ) -> np.ndarray:
    """The pieces of the cells at `rows` (an int: consecutive from that row), whose case
    codes are `code`, as their corners' edge ids (pieces, k - 1)."""
    cases = CASES[index.cell_size]
    cut = np.flatnonzero(cases.count.take(code))
    code = code.take(cut)
    if isinstance(rows, int):
        cut += rows
        rows = cut
    else:
        rows = rows.take(cut)
    # the cell's row of cell_edges at the case's local edges; absent pieces compressed away
    local = cases.corners[flip].take(code, axis=0)
    local += (rows * index.cell_edges.shape[1])[:, None]
    return index.cell_edges_flat.take(local).reshape(-1, index.cell_size - 1).compress(
        cases.present.take(code, axis=0).reshape(-1), axis=0)


def _interpolate(index: SliceIndex, frame: np.ndarray, keys: np.ndarray, values: np.ndarray,
                 offset: float, cells: np.ndarray, exact: bool) -> Mesh3:
    """The output mesh: each weld key's cut point (on its edge at s_a / (s_a - s_b), with
    s = values - offset, or its vertex: `exact` keys) with position, normal and scalars
    interpolated and mapped into the frame."""
    n_out = len(keys)
    ends = index.key_ends.take(keys, axis=1).reshape(-1)  # [every a..., every b...]
    ends_v = values.take(ends)
    t = ends_v[:n_out] - offset
    den = ends_v[:n_out] - ends_v[n_out:]
    if exact:
        den[den == 0] = 1.0  # a vertex key: s_a = s_b = 0, t = 0
    t /= den
    # interpolated in 4D (linear, so before the frame's map), then by one product into the
    # frame as coordinate-major rows: many cut points map every vertex first, few map only
    # themselves
    source, matrix = index.frame_rows(frame)
    if matrix is not None and n_out > 2 * len(source):
        source, matrix = matmul_rows(source, matrix.T), None
    start = source.take(ends[:n_out], axis=0)
    mapped = source.take(ends[n_out:], axis=0)
    mapped -= start
    mapped *= t[:, None]
    mapped += start
    if matrix is not None:
        mapped = matmul_columns(matrix, mapped.T)
    elif index.normals is not None:  # the normals' lengths run along contiguous rows
        mapped = np.ascontiguousarray(mapped.T)
    else:
        mapped = mapped.T  # views of the rows in the frame
    normals = None
    if index.normals is not None and index.cell_size == 4:
        nx, ny, nz = mapped[3:6]
        length = nx * nx
        length += ny * ny
        length += nz * nz
        np.sqrt(length, out=length)
        np.maximum(length, 1e-300, out=length)  # a zero normal stays zero (0 / tiny)
        normals = (mapped[3:6] / length).T
    first = 3 if index.normals is None else 6
    scalars = {name: mapped[first + i] for i, name in enumerate(index.scalars)}
    # valid by construction (finite: t in [0, 1] between finite vertices; every output vertex
    # is a cut point of some piece)
    return Mesh3.trusted(mapped[:3].T, cells, scalars, normals, name=index.slice_name)


def _drop_degenerate(cells: np.ndarray, on_vertex: np.ndarray) -> np.ndarray:
    """Remove cells with a repeated vertex and cancel coplanar duplicates (pieces made only of
    vertices on the hyperplane: a face lying in it, reached from two cells)."""
    srt = np.sort(cells, axis=1)
    cells = cells[np.all(srt[:, 1:] != srt[:, :-1], axis=1)]
    flat_face = np.all(on_vertex[cells], axis=1)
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
