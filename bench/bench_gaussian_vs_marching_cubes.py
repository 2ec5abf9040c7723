"""The Gaussian graph's slice w = c against skimage marching_cubes on a grid of the same size."""

from __future__ import annotations

import cProfile
import math
import os
import pstats

import numpy as np

from bench.results import results_dir, write_results
from bench.timing import RoundRobin
from server.fourd.refine import refine_section
from server.fourd.shapes.gaussian import build_gaussian
from server.fourd.slicing import slice_hyperplane, slice_index

LEVEL = 0.5
EXTENT = 2.0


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
    """Our time at a given error, log-log interpolated along our (error, time) curve; where
    every measured point is more accurate than the target, the cheapest of them (an upper
    bound: a coarser grid would do); NaN where none reaches it."""
    order = np.argsort(errors)
    e = np.log(np.maximum(np.array(errors)[order], 1e-300))
    t = np.log(np.array(times)[order])
    if math.log(target) < e[0]:
        return float("nan")
    if math.log(target) > e[-1]:
        return float(np.exp(t.min()))
    return float(np.exp(np.interp(math.log(target), e, t)))


def profile_stages(fn, calls: int, top: int = 8) -> list[tuple[str, float, float]]:
    """(function, calls per call of fn, share of the profiled time) of fn's costliest parts."""
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(calls):
        fn()
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    total = sum(v[2] for v in stats.values())  # every function's own time
    rows = []
    for (file, line, name), (_, ncalls, own, _, _) in stats.items():
        where = name if file == "~" else f"{os.path.basename(file)}:{line} {name}"
        rows.append((where, ncalls / calls, own / total if total else 0.0))
    rows.sort(key=lambda r: -r[2])
    return rows[:top]


SLIDER = ("slice (BCC)", "slice (BCC) + refine", "slice (Kuhn)")  # a depth slider's slices
KINDS = ("surface", "vertex", "both")


def equal_error_time(ours: list[tuple], mc: tuple, kind: str) -> float:
    """Our time (ms) at marching_cubes' error of `kind` ('both': the larger of our two errors
    relative to its two, at 1), along our error-time curve (see interpolate_time)."""
    _, mc_v, mc_s = mc[:3]
    if kind == "both":
        err = [max(o[1] / mc_v, o[2] / mc_s) for o in ours]
        return interpolate_time(err, [o[3] for o in ours], 1.0)
    col = 2 if kind == "surface" else 1
    return interpolate_time([o[col] for o in ours], [o[3] for o in ours], mc[col])


def run(quick: bool) -> None:
    """Measure, tabulate and chart."""
    from skimage.measure import marching_cubes

    ours_grids = (4, 6, 8, 12, 16, 24, 32) if quick else (4, 6, 8, 12, 16, 24, 32, 48, 64)
    mc_grids = (8, 12, 16, 24, 32) if quick else (8, 12, 16, 24, 32, 48, 64, 96)
    rounds = 4 if quick else 12
    frame = np.eye(4)
    results: dict[str, list[tuple]] = {"slice (BCC)": [], "slice (BCC), new normal": [],
                                       "slice (BCC) + refine": [], "slice (Kuhn)": [],
                                       "marching_cubes": []}
    tilts = iter(np.random.default_rng(0).normal(scale=1e-9, size=(2 * 10**5, 4)))
    # every method at every grid timed in turn, round after round (see RoundRobin)
    timer, sizes = RoundRobin(), {}
    meshes = {}
    for n in ours_grids:
        for method, lattice in (("slice (BCC)", "bcc"), ("slice (Kuhn)", "kuhn")):
            # the builder itself: the registry does not expose `lattice` (BCC is its default)
            shape = build_gaussian(n, extent=EXTENT, lattice=lattice)
            mesh = shape.primary
            meshes[(n, lattice)] = shape
            sizes[(method, n)] = (len(mesh.vertices), len(mesh.cells))
            slice_index(mesh)  # built once per mesh, reused by every depth
            for _ in range(2):  # the second slice along a normal builds its interval table
                slice_hyperplane(mesh, [0, 0, 0, 1], LEVEL)
            timer.add((method, n), lambda m=mesh: slice_hyperplane(m, [0, 0, 0, 1], LEVEL))
            if lattice == "bcc":
                # a distinct normal every call (w tilted by ~1e-9: the same section), so no
                # per-normal interval table is ever built: the cost of a first slice
                def tilted(m=mesh):
                    n = np.array([0.0, 0, 0, 1]) + next(tilts)
                    return slice_hyperplane(m, n / np.linalg.norm(n), LEVEL)
                timer.add(("slice (BCC), new normal", n), tilted)
                sizes[("slice (BCC), new normal", n)] = sizes[(method, n)]
                timer.add(("slice (BCC) + refine", n), lambda m=mesh, s=shape: refine_section(
                    slice_hyperplane(m, [0, 0, 0, 1], LEVEL), s.implicit, frame, LEVEL))
                sizes[("slice (BCC) + refine", n)] = sizes[(method, n)]
    for n in mc_grids:
        axis = np.linspace(-EXTENT, EXTENT, n + 1)
        x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
        volume = np.exp(-(x**2 + y**2 + z**2))
        h = 2 * EXTENT / n
        timer.add(("marching_cubes", n),
                  lambda v=volume, h=h: marching_cubes(v, LEVEL, spacing=(h, h, h)))
        sizes[("marching_cubes", n)] = (volume.size, n**3)
    timer.run(rounds)
    for (method, n), out in timer.last.items():
        if method == "marching_cubes":
            verts, cells = out[0] - EXTENT, out[1]
        else:
            verts, cells = out.vertices, out.cells
        results[method].append((n, *errors(verts, cells), timer.ms((method, n)), len(cells),
                                *sizes[(method, n)]))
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
        "12 n^3 + 12 n^2 cells); Kuhn: 6 tetrahedra per cube on the corners only",
        "+ refine: the slice, then refine.refine_section (default tol 1e-10: vertices moved "
        "along their gradient line onto f = 0.5 by a Newton step and quadratic steps, forward-"
        "difference gradients stacked into one field call per step, exact normals); time is "
        "slice + refine",
        "marching_cubes: skimage.measure.marching_cubes on the (n+1)^3 samples of the same "
        "field and box (sampling not timed, as the mesh build is not timed for the slice; "
        "its normals are computed, as refine's are)",
        f"ms: best of every call over {rounds} rounds in which every method at every grid "
        "is called in turn (a short one several times a round, ~4 ms' worth), so that a slow "
        "spell of the shared 2-core machine falls on all alike; one process; load average "
        f"at the end of the run: {os.getloadavg()[0]:.2f}",
    ]
    summary, best_rows = [], []
    for mc in results["marching_cubes"]:
        for kind in KINDS:
            best_t, best_m = float("inf"), "none reaches it"
            for method in ("slice (BCC)", "slice (BCC), new normal", "slice (BCC) + refine",
                           "slice (Kuhn)"):
                t = equal_error_time(results[method], mc, kind)
                if t == t:
                    summary.append([method, kind, mc[0], mc[1] if kind == "vertex" else mc[2]
                                    if kind == "surface" else float("nan"), mc[3], t,
                                    mc[3] / t])
                    if method in SLIDER and t < best_t:
                        best_t, best_m = t, method
            best_rows.append([mc[0], kind, mc[1], mc[2], mc[3], best_m, best_t,
                              mc[3] / best_t])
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
               "errors as in gaussian_vs_marching_cubes (the same measurement for both)",
               "'both': at the point of our curve where the larger of (our vertex error / MC's, "
               "our surface error / MC's) is 1, i.e. at least as accurate in both kinds "
               "(MC error column: nan, both of MC's errors are in the best-of table)",
               "where every point of ours is more accurate than MC's (refined vertices), the "
               "time is that of our cheapest point: an upper bound (a coarser grid would do)"])
    write_results(
        "gaussian_vs_marching_cubes_best",
        ["MC grid n", "error kind", "MC vertex error", "MC surface error", "MC ms",
         "fastest of ours", "ours ms", "MC ms / ours ms"],
        best_rows,
        title="At equal error, the fastest of the slider's slices (plain BCC, BCC + refine, "
              "Kuhn) against marching_cubes",
        notes=["> 1: faster than marching_cubes at the same error (the depth-slider case: "
               "interval table built; the new-normal slice is in the equal-error table)",
               "see gaussian_vs_marching_cubes_overhead for what a small slice costs"])
    _overhead(marching_cubes, meshes, frame, rounds, quick)
    _chart(results)


def _overhead(marching_cubes, meshes: dict, frame: np.ndarray, rounds: int,
              quick: bool) -> None:
    """Fixed per-call costs (tiny grids, an empty slice) and where a small slice's time goes."""
    tiny = np.exp(-np.sum(np.stack(np.meshgrid(*[np.linspace(-2, 2, 3)] * 3, indexing="ij"))
                          ** 2, axis=0))
    small = build_gaussian(2, extent=EXTENT)
    m2 = small.primary
    slice_index(m2)
    for _ in range(2):
        slice_hyperplane(m2, [0, 0, 0, 1], LEVEL)
    m8 = meshes[(8, "bcc")].primary
    sec2 = slice_hyperplane(m2, [0, 0, 0, 1], LEVEL)
    sec8 = slice_hyperplane(m8, [0, 0, 0, 1], LEVEL)
    shape8 = meshes[(8, "bcc")]
    implicit = shape8.implicit
    pts = np.random.default_rng(1).uniform(-1, 1, size=(4, len(sec8.vertices)))
    timer = RoundRobin()
    cases = [
        ("marching_cubes, grid 2 (fixed cost)", lambda: marching_cubes(tiny, LEVEL)),
        (f"slice, BCC grid 2 ({len(sec2.vertices)} vertices; fixed cost)",
         lambda: slice_hyperplane(m2, [0, 0, 0, 1], LEVEL)),
        ("slice, BCC grid 8, w = 3 (nothing cut)", lambda: slice_hyperplane(m8, [0, 0, 0, 1], 3.0)),
        (f"slice, BCC grid 8 ({len(sec8.vertices)} vertices)",
         lambda: slice_hyperplane(m8, [0, 0, 0, 1], LEVEL)),
        (f"refine, {len(sec2.vertices)} vertices (fixed cost)",
         lambda: refine_section(sec2, small.implicit, frame, LEVEL)),
        (f"refine, {len(sec8.vertices)} vertices (grid 8)",
         lambda: refine_section(sec8, shape8.implicit, frame, LEVEL)),
        (f"one evaluation of the object's F, {len(sec8.vertices)} points",
         lambda: implicit.value_t(pts))]
    for label, fn in cases:
        timer.add(label, fn)
    timer.run(rounds)
    rows = [[label, timer.ms(label)] for label, _ in cases]
    stages = profile_stages(lambda: slice_hyperplane(m8, [0, 0, 0, 1], LEVEL),
                            200 if quick else 1000)
    notes = ["ms: best of every call over rounds of all of them in turn; the profile shares "
             "are of cProfile's own-time total for a grid-8 slice (a profiler inflates small "
             "calls, so shares, not times)"]
    notes += [f"grid-8 slice: {name}: {calls:g} call(s) per slice, {share:.0%} of the time"
              for name, calls, share in stages]
    write_results("gaussian_vs_marching_cubes_overhead", ["what", "ms"], rows,
                  title="Fixed per-call costs at small grids", notes=notes)


def _chart(results: dict[str, list[tuple]]) -> None:
    """Error against time, both errors, every method (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for label, data in results.items():
        # refined vertices sit within its tolerance (in the table); plotting them hides the rest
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
