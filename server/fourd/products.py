"""Tall-by-small matrix products on one thread: (N, 4) vertex arrays times 4x4 or 4x3 frames.

Above about 32k rows OpenBLAS splits such a product across threads; on a machine whose other
cores are busy (the server beside its screens and tracker) the split waits for a core, and a
sub-millisecond product can take tens of ms (seen as a cliff in `hypercave bench capacity`'s
frame rate between ~170k and ~400k cells).
Blocks of `BLOCK_ROWS` rows stay under that size and in cache, so the blocked product is as
fast as the threaded one on an idle machine and never waits.
"""

from __future__ import annotations

import numpy as np

from server.fourd.mesh import GeometryError

#: Rows per block of a tall-by-4 product: under OpenBLAS's threading size, and cache-sized.
BLOCK_ROWS = 8192


def matmul_rows(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a @ b for a tall (N, k) `a` and a small (k, m) `b`, block by block of rows (one thread),
    into `out` when given."""
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[0]:
        raise GeometryError(f"cannot multiply {a.shape} by {b.shape}")
    if out is None:
        out = np.empty((len(a), b.shape[1]), dtype=np.result_type(a, b, np.float64))
    for start in range(0, len(a), BLOCK_ROWS):
        np.matmul(a[start:start + BLOCK_ROWS], b, out=out[start:start + BLOCK_ROWS])
    return out


def matmul_columns(a: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """a @ columns for a small (m, k) `a` and a wide (k, N) `columns` (coordinate-major, or
    the transpose of an (N, k) array), block by block of columns (one thread)."""
    if a.ndim != 2 or columns.ndim != 2 or a.shape[1] != columns.shape[0]:
        raise GeometryError(f"cannot multiply {a.shape} by {columns.shape}")
    n = columns.shape[1]
    if n <= BLOCK_ROWS:
        return a @ columns
    out = np.empty((len(a), n), dtype=np.result_type(a, columns, np.float64))
    for start in range(0, n, BLOCK_ROWS):  # straight into the rows: no block temporary
        np.matmul(a, columns[:, start:start + BLOCK_ROWS], out=out[:, start:start + BLOCK_ROWS])
    return out


def dot_columns(vector: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """vector @ columns for a (k,) vector and a coordinate-major (k, N) array, on one thread."""
    return np.einsum("i,ij->j", vector, columns)
