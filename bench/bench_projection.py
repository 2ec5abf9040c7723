"""Projection throughput in vertices per second against a bare numpy (N, 4) @ (4, 4)."""

from __future__ import annotations

import numpy as np

from bench.results import write_results
from bench.timing import best_of
from server.fourd.mesh import Mesh4
from server.fourd.projection import project, project_vertices
from server.fourd.transforms import frame_from_normal
from server.fourd.view import View4


def run(quick: bool) -> None:
    """Measure and tabulate."""
    sizes = (10**4, 10**5) if quick else (10**5, 10**6)
    repeats = 5 if quick else 15
    rng = np.random.default_rng(0)
    frame = frame_from_normal([0.2, -0.4, 0.3, 1.0])
    view = View4(frame=frame, eye_distance=4.0)
    matrix = np.ascontiguousarray(frame.T)
    rows = []
    for n in sizes:
        verts = rng.uniform(-1, 1, size=(n, 4))
        mesh = Mesh4(verts, np.arange(n).reshape(-1, 1), name="points")
        bare = best_of(lambda v=verts: v @ matrix, repeats)

        def bare_divide(v=verts):
            y = v @ matrix
            return y[:, :3] * (4.0 / (4.0 - y[:, 3]))[:, None]

        bare_div = best_of(bare_divide, repeats)
        cases = [
            ("bare numpy (N,4) @ (4,4)", bare),
            ("bare numpy matmul + perspective divide", bare_div),
            ("project_vertices (perspective)", best_of(
                lambda v=verts: project_vertices(v, view), repeats)),
            ("project (perspective, clip check, Mesh3)", best_of(
                lambda m=mesh: project(m, view), repeats)),
            ("project (orthographic, Mesh3)", best_of(
                lambda m=mesh: project(m, view, orthographic=True), repeats)),
        ]
        for label, seconds in cases:
            rows.append([n, label, seconds * 1e3, n / seconds, seconds / bare])
    write_results(
        "projection", ["vertices", "case", "best ms", "vertices/s", "x bare matmul"], rows,
        title="Projection throughput (Hanson Eq. 2) vs a bare numpy 4x4 product",
        notes=["target: project within 3x of the bare (N,4) @ (4,4) on the same array",
               "project = matmul, depth, divide by max(depth, near), min(depth) check for "
               "clipping, and a Mesh3 sharing the input cells (topology preserved)",
               "best of repeats on a shared 2-core machine"])
