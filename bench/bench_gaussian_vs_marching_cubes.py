"""The Gaussian graph's slice w = c against skimage marching_cubes on a grid of the same size."""

from __future__ import annotations

import math
import os
import time

import numpy as np

from bench.results import results_dir, write_results
from server.fourd.refine import refine_section
from server.fourd.shapes.gaussian import build_gaussian
from server.fourd.slicing import slice_hyperplane, slice_index

LEVEL = 0.5
EXTENT = 2.0


def best_ms(fn, repeats: int) -> tuple[float, object]:
    """Best wall time of `repeats` calls in ms, and the last result."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best * 1e3, out


def errors(vertices: np.ndarray, triangles: np.ndarray) -> tuple[float, float]:
    """(vertex, surface) error: largest |radius - sqrt(-ln c)| over the vertices, and over the
    vertices, edge midpoints and centroids of the triangles (the flat triangles' chord error
    included)."""
    rho0 = math.sqrt(-math.log(LEVEL))
    p = vertices[triangles]
    pts = np.concatenate([vertices, p.mean(axis=1), (p[:, 0] + p[:, 1]) / 2,
                          (p[:, 1] + p[:, 2]) / 2, (p[:, 2] + p[:, 0]) / 2])
    vertex = float(np.abs(np.linalg.norm(vertices, axis=1) - rho0).max())
    return vertex, float(np.abs(np.linalg.norm(pts, axis=1) - rho0).max())


def interpolate_time(errors: list[float], times: list[float], target: float) -> float:
    """Our time at a given error, log-log interpolated along our (error, time) curve."""
    order = np.argsort(errors)
    e = np.log(np.array(errors)[order])
    t = np.log(np.array(times)[order])
    if not e[0] <= math.log(target) <= e[-1]:
        return float("nan")
    return float(np.exp(np.interp(math.log(target), e, t)))


def run(quick: bool) -> None:
    """Measure, tabulate and chart."""
    from skimage.measure import marching_cubes

    ours_grids = (8, 12, 16, 24, 32) if quick else (8, 12, 16, 24, 32, 48, 64)
    mc_grids = (8, 12, 16, 24, 32) if quick else (8, 12, 16, 24, 32, 48, 64, 96)
    repeats = 5 if quick else 15
    frame = np.eye(4)
    results: dict[str, list[tuple]] = {"slice (BCC)": [], "slice (BCC), new normal": [],
                                       "slice (BCC) + refine": [], "slice (Kuhn)": [],
                                       "marching_cubes": []}
    tilts = iter(np.random.default_rng(0).normal(scale=1e-9, size=(10**5, 4)))
    for n in ours_grids:
        for method, lattice in (("slice (BCC)", "bcc"), ("slice (Kuhn)", "kuhn")):
            # the builder itself: the registry does not expose `lattice` (BCC is its default)
            shape = build_gaussian(n, extent=EXTENT, lattice=lattice)
            mesh = shape.primary
            slice_index(mesh)  # built once per mesh, reused by every depth
            for _ in range(2):  # the second slice along a normal builds its interval table
                slice_hyperplane(mesh, [0, 0, 0, 1], LEVEL)
            ms, section = best_ms(lambda m=mesh: slice_hyperplane(m, [0, 0, 0, 1], LEVEL),
                                  repeats)
            results[method].append((n, *errors(section.vertices, section.cells), ms,
                                    len(section.cells), len(mesh.vertices), len(mesh.cells)))
            if lattice == "bcc":
                # a distinct normal every call (w tilted by ~1e-9: the same section), so no
                # per-normal interval table is ever built: the cost of a first slice
                def tilted(m=mesh):
                    n = np.array([0.0, 0, 0, 1]) + next(tilts)
                    return slice_hyperplane(m, n / np.linalg.norm(n), LEVEL)
                ms_c, cold = best_ms(tilted, repeats)
                results["slice (BCC), new normal"].append(
                    (n, *errors(cold.vertices, cold.cells), ms_c, len(cold.cells),
                     len(mesh.vertices), len(mesh.cells)))
                ms_r, refined = best_ms(lambda m=mesh, s=shape: refine_section(
                    slice_hyperplane(m, [0, 0, 0, 1], LEVEL), s.implicit, frame, LEVEL),
                    repeats)
                results["slice (BCC) + refine"].append(
                    (n, *errors(refined.vertices, refined.cells), ms_r, len(refined.cells),
                     len(mesh.vertices), len(mesh.cells)))
    for n in mc_grids:
        axis = np.linspace(-EXTENT, EXTENT, n + 1)
        x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
        volume = np.exp(-(x**2 + y**2 + z**2))
        h = 2 * EXTENT / n
        ms_mc, (verts, faces, _, _) = best_ms(
            lambda v=volume, h=h: marching_cubes(v, LEVEL, spacing=(h, h, h)), repeats)
        results["marching_cubes"].append((n, *errors(verts - EXTENT, faces), ms_mc, len(faces),
                                          volume.size, n**3))
    rows = []
    for method, data in results.items():
        for n, e_v, e_s, ms, tris, samples, cells in data:
            rows.append([method, n, samples, cells, e_v, e_s, ms, tris])
    notes = [
        "target: at equal error, the slice faster than marching_cubes",
        "error (both methods, the same function): the largest |distance from the origin - "
        "sqrt(ln 2)|, i.e. radial distance from the exact sphere f = 0.5, over the output "
        "vertices ('vertex error') and over the vertices, every triangle's three edge "
        "midpoints and its centroid ('surface error': includes the flat triangles' chord "
        "error, so it measures the surface, not just its vertices)",
        "slice: the graph w = f(x, y, z) over [-2, 2]^3 on an n^3 cube grid cut at w = 0.5 "
        "(server.fourd.slicing, per-mesh index built once beforehand and reused for every "
        "depth; the same normal every call, as a depth slider: from the second call on, the "
        "per-normal interval table (not timed, built once) gives nearly only the cut cells; "
        "'new normal': a normal tilted by ~1e-9 each call, so no table, the first-slice "
        "cost); BCC: the default body-centred cubic tetrahedra (corners + cube centres, "
        "12 n^3 + 12 n^2 cells); Kuhn: 6 tetrahedra per cube on the corners only; refine: "
        "Newton steps of the section vertices onto the exact level set (refine.refine_section)",
        "marching_cubes: skimage.measure.marching_cubes on the (n+1)^3 samples of the same "
        "field and box (sampling not timed, as the mesh build is not timed for the slice)",
        "ms: best of repeats on a shared 2-core machine, one process; load average at the "
        f"end of the run: {os.getloadavg()[0]:.2f}",
    ]
    summary = []
    for method in ("slice (BCC)", "slice (BCC), new normal", "slice (BCC) + refine",
                   "slice (Kuhn)"):
        ours = results[method]
        for kind, col in (("surface", 2), ("vertex", 1)):
            if kind == "vertex" and "refine" in method:
                continue  # refined vertices sit at machine precision: no equal-error point
            for n, *mc_vals in results["marching_cubes"]:
                target = mc_vals[col - 1]
                t = interpolate_time([o[col] for o in ours], [o[3] for o in ours], target)
                if t == t:
                    summary.append([method, kind, n, target, mc_vals[2], t, mc_vals[2] / t])
    write_results(
        "gaussian_vs_marching_cubes",
        ["method", "grid n", "samples", "cells", "vertex error", "surface error", "ms",
         "triangles"],
        rows,
        title="Gaussian graph slice w = 0.5 vs skimage marching_cubes, grid [-2, 2]^3",
        notes=notes)
    write_results(
        "gaussian_vs_marching_cubes_equal_error",
        ["ours", "error kind", "MC grid n", "MC error", "MC ms", "ours ms at that error",
         "MC ms / ours ms"],
        summary,
        title="At equal error: our time (log-log interpolated along our error-time curve) "
              "against marching_cubes at each of its grids",
        notes=["> 1: the slice is faster than marching_cubes at the same error",
               "errors as in gaussian_vs_marching_cubes (the same measurement for both)"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for label, data in results.items():
        # refined vertices sit at machine precision (in the table); plotting them hides the rest
        for col, style in ((2, "o-"),) if "refine" in label else ((2, "o-"), (1, "x:")):
            ax.loglog([d[3] for d in data], [d[col] for d in data], style,
                      label=f"{label} ({'surface' if col == 2 else 'vertex'} error)")
        for d in data:
            ax.annotate(str(d[0]), (d[3], d[2]), textcoords="offset points", xytext=(3, 3),
                        fontsize=7)
    ax.set_xlabel("ms per isosurface / slice")
    ax.set_ylabel("max radial error")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("Gaussian level 0.5: error against time (labels: grid n)")
    fig.tight_layout()
    fig.savefig(results_dir() / "gaussian_vs_marching_cubes.png", dpi=110)
    plt.close(fig)
