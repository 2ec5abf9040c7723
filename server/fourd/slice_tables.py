"""Case tables for slicing simplices: per sign pattern of a cell's corners, the pieces of its
section as local edges, wound outward.

A sign pattern (case code) has bit i set when corner i lies on the positive side. A cut
tetrahedron gives one triangle (one corner alone on its side) or two (a two-two split, the quad
divided along one diagonal); a cut triangle gives a segment, a cut segment a point. Each piece
is listed by the local edges (see `LOCAL_EDGES`) its corners lie on. The tables are built once
from a reference simplex, so the winding rule is written down once: a tetrahedron
(p0, p1, p2, p3) faces along cross4(p1-p0, p2-p0, p3-p0), and its triangles are wound so that
their normal points along that 4D normal projected onto the hyperplane.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from server.fourd.transforms import cross4

#: Per cell size k, the local edges (pairs of corners) in the order a cell's edge ids use.
LOCAL_EDGES = {k: list(itertools.combinations(range(k), 2)) for k in (2, 3, 4)}


class Cases(NamedTuple):
    """The section of a k-corner cell for each of its 2**k sign patterns."""

    corners: np.ndarray  # (2, 2**k, pieces * (k - 1)) local edge ids, per winding (0: as
    # built, 1: mirrored, for a left-handed output frame); absent pieces read edge 0
    present: np.ndarray  # (2**k, pieces) whether each piece exists
    count: np.ndarray  # (2**k,) uint8: the pieces of each pattern (0: the cell is not cut)


def _edge_id(k: int, a: int, b: int) -> int:
    return LOCAL_EDGES[k].index((min(a, b), max(a, b)))


def _tet_pieces(case: int) -> list[list[tuple[int, int]]]:
    """The triangles of a tetrahedron's sign pattern, each as three (corner, corner) edges,
    wound outward."""
    pos = [(case >> i) & 1 for i in range(4)]
    ref = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    s = np.where(pos, 1.0, -1.0)
    p4 = np.column_stack([ref, s])
    facing = cross4(p4[1] - p4[0], p4[2] - p4[0], p4[3] - p4[0])[:3]
    inside = [i for i in range(4) if pos[i]]
    outside = [i for i in range(4) if not pos[i]]
    if len(inside) in (1, 3):
        lone = inside[0] if len(inside) == 1 else outside[0]
        tris = [[(lone, o) for o in range(4) if o != lone]]
    else:
        (i, j), (k, m) = inside, outside
        quad = [(i, k), (i, m), (j, m), (j, k)]
        tris = [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]]
    wound = []
    for tri in tris:
        pts = [ref[a] + s[a] / (s[a] - s[b]) * (ref[b] - ref[a]) for a, b in tri]
        if np.cross(pts[1] - pts[0], pts[2] - pts[0]) @ facing < 0:
            tri = [tri[0], tri[2], tri[1]]
        wound.append(tri)
    return wound


def _lower_pieces(k: int, case: int) -> list[list[tuple[int, int]]]:
    """The piece of a cut triangle (the segment joining the edges of its lone corner) or of a
    cut segment (its one point)."""
    pos = [(case >> i) & 1 for i in range(k)]
    lone = next(i for i in range(k) if pos.count(pos[i]) == 1)
    return [[(lone, o) for o in range(k) if o != lone]]


def _cases(k: int) -> Cases:
    pieces = 2 if k == 4 else 1
    width = k - 1
    corners = np.zeros((2, 1 << k, pieces * width), dtype=np.int64)
    present = np.zeros((1 << k, pieces), dtype=bool)
    for case in range(1, (1 << k) - 1):
        found = _tet_pieces(case) if k == 4 else _lower_pieces(k, case)
        for p, piece in enumerate(found):
            ids = [_edge_id(k, a, b) for a, b in piece]
            corners[0, case, p * width:(p + 1) * width] = ids
            present[case, p] = True
    # mirrored: each triangle (a, b, c) as (a, c, b); segments and points have no winding
    corners[1] = corners[0][:, [0, 2, 1, 3, 5, 4]] if k == 4 else corners[0]
    return Cases(corners, present, present.sum(axis=1).astype(np.uint8))


#: Per cell size (2, 3, 4), its cases.
CASES = {k: _cases(k) for k in (2, 3, 4)}

# four 0/1 bytes read as one little-endian uint32: the multiply gathers bit i of the pattern
# into bit 24 + i without carries, the shift brings it down
_GATHER, _SHIFT = np.uint32(0x01020408), np.uint32(24)


def case_codes(sides: np.ndarray) -> np.ndarray:
    """The sign pattern of each row of a C-contiguous (M, k) bool array (True: positive)."""
    if sides.shape[1] == 4:  # one multiply per cell instead of four shifts and ors
        code = sides.view(np.uint32).reshape(len(sides)) * _GATHER
        code >>= _SHIFT
        return code
    return sides.astype(np.uint32) @ (np.uint32(1) << np.arange(sides.shape[1], dtype=np.uint32))
