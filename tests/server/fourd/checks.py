"""Mesh checks shared by the geometry tests: closedness, orientation, enclosed volume."""

from __future__ import annotations

import numpy as np


def directed_edges(cells: np.ndarray) -> np.ndarray:
    return np.concatenate([cells[:, [0, 1]], cells[:, [1, 2]], cells[:, [2, 0]]])


def assert_clean_closed_surface(mesh) -> None:
    """Closed, consistently oriented, welded, no degenerate or duplicate triangles, no NaN."""
    v, c = mesh.vertices, mesh.cells
    assert c.shape[1] == 3
    assert np.all(np.isfinite(v))
    srt = np.sort(c, axis=1)
    assert np.all(srt[:, 1:] != srt[:, :-1]), "a triangle repeats a vertex"
    assert len(np.unique(srt, axis=0)) == len(c), "duplicate triangles"
    p = v[c]
    area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1) / 2
    assert area.min() > 0, "zero-area triangle"
    e = directed_edges(c)
    n = len(v)
    forward = e[:, 0] * n + e[:, 1]
    backward = e[:, 1] * n + e[:, 0]
    assert len(np.unique(forward)) == len(forward), "a directed edge is used twice"
    assert np.array_equal(np.sort(forward), np.sort(backward)), "open or inconsistently oriented"
    assert len(np.unique(c)) == n, "unreferenced vertices"
    assert len(np.unique(np.round(v, 12), axis=0)) == n, "vertices not welded"


def enclosed_volume(mesh) -> float:
    """Signed volume by the divergence theorem (positive for outward winding)."""
    p = mesh.vertices[mesh.cells]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6)


def surface_area(mesh) -> float:
    p = mesh.vertices[mesh.cells]
    return float(np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum() / 2)
