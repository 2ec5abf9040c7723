"""Speed against accuracy: resolution vs geometric error vs ms per slice and per projection."""

from __future__ import annotations

import math

import numpy as np

from bench.results import results_dir, write_results
from bench.timing import best_of
from server.fourd.projection import project
from server.fourd.shapes import build
from server.fourd.slicing import slice_hyperplane, slice_index
from server.fourd.transforms import frame_from_normal
from server.fourd.view import View4

NORMAL = np.array([0.3, 0.1, 0.5, 1.0]) / np.linalg.norm([0.3, 0.1, 0.5, 1.0])
DEPTH = 0.3


def measured_error(name: str, shape, section) -> float:
    """Largest distance of the section's points from the exact object (closed forms)."""
    if name == "gaussian":
        rho = np.linalg.norm(section.vertices, axis=1)
        return float(np.abs(rho - math.sqrt(-math.log(0.5))).max())
    p4 = section.vertices @ frame_from_normal(NORMAL)[:3] + DEPTH * NORMAL
    if name == "3-sphere":
        return float(np.abs(np.linalg.norm(p4, axis=1) - 1.0).max())
    g, r = shape.params["g"], shape.params["r"]
    on = p4 * (r / np.sum(np.abs(p4) ** g, axis=1, keepdims=True)) ** (1 / g)
    return float(np.linalg.norm(on - p4, axis=1).max())


def run(quick: bool) -> None:
    """Measure, tabulate and chart."""
    plans = {
        "3-sphere": ({}, (3, 6) if quick else (3, 6, 10, 16, 24)),
        "superquadric": ({"g": 4.0}, (3, 6) if quick else (3, 6, 10, 16, 24)),
        "gaussian": ({}, (8, 16) if quick else (8, 16, 24, 32, 48, 64)),
    }
    repeats = 3 if quick else 7
    view = View4(frame=frame_from_normal([0.2, -0.4, 0.3, 1.0]), eye_distance=4.0)
    rows = []
    series: dict[str, list[tuple[int, float, float, float]]] = {}
    for name, (params, resolutions) in plans.items():
        for n in resolutions:
            shape = build(name, n, **params)
            mesh = shape.primary
            slice_index(mesh)  # built once per mesh, as the server does
            if name == "gaussian":
                normal, depth = np.array([0.0, 0, 0, 1]), 0.5
            else:
                normal, depth = NORMAL, DEPTH
            section = slice_hyperplane(mesh, normal, depth)
            slice_ms = 1e3 * best_of(lambda m=mesh, a=normal, d=depth: slice_hyperplane(m, a, d),
                                     repeats)
            proj_ms = 1e3 * best_of(lambda m=mesh: project(m, view), repeats)
            err = measured_error(name, shape, section)
            rows.append([name, n, len(mesh.cells), shape.error, shape.error_kind, err,
                         slice_ms, proj_ms, len(section.cells)])
            series.setdefault(name, []).append((n, err, slice_ms, proj_ms))
    write_results(
        "geometry_accuracy",
        ["object", "resolution", "tetrahedra", "stated error", "kind", "measured slice error",
         "ms/slice", "ms/projection", "section triangles"],
        rows,
        title="Geometric error against time per slice and per projection",
        notes=["stated error: the registry's error for the mesh (bound = rigorous, estimate = "
               "sampled at edge midpoints and centroids)",
               "measured: largest distance of section points from the exact object "
               "(3-sphere, superquadric |x|^4+..=1: in 4D at depth 0.3 along (.3,.1,.5,1); "
               "Gaussian: radius error of the slice w = 0.5 against sqrt(ln 2))",
               "ms/slice with the per-mesh index already built; best of repeats"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for name, pts in series.items():
        res, err, sl, pr = zip(*pts, strict=True)
        for ax, ms in zip(axes, (sl, pr), strict=True):
            ax.loglog(ms, err, "o-", label=name)
            for n, x, y in zip(res, ms, err, strict=True):
                ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(3, 3),
                            fontsize=7)
    axes[0].set_xlabel("ms per slice")
    axes[1].set_xlabel("ms per projection")
    for ax in axes:
        ax.set_ylabel("max geometric error of the section")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("hypercave fourd: accuracy against speed (labels: resolution)")
    fig.tight_layout()
    fig.savefig(results_dir() / "geometry_accuracy.png", dpi=110)
    plt.close(fig)
