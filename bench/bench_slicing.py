"""Slicing throughput: tetrahedra per second at 1e5 and 1e6 cells, full pass, all cut, 1 % cut."""

from __future__ import annotations

import collections
import itertools
import os
import statistics
import time

import numpy as np

from bench.results import write_results
from bench.timing import RoundRobin
from server.fourd.mesh import Mesh4
from server.fourd.shapes import build
from server.fourd.shapes._lattice import grid_index, grid_tets
from server.fourd.slicing import SliceIndex, slice_hyperplane, slice_index

NORMAL = np.array([0.3, 0.1, 0.5, 1.0]) / np.linalg.norm([0.3, 0.1, 0.5, 1.0])


def timed(fn, repeats: int) -> tuple[float, float, object]:
    """(best, median) seconds over repeats, and the last result."""
    times = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), statistics.median(times), out


def all_cut_slab(target: int) -> Mesh4:
    """Kuhn tetrahedra of a cube grid lifted to w = +-0.01 by vertex parity: every tetrahedron
    has two vertices on each side of w = 0, so the slice w = 0 cuts all of them (2 triangles
    each): the worst case, output as large as input."""
    n = max(2, round((target / 6) ** (1 / 3)))
    a = np.arange(n + 1)
    i, j, k = np.meshgrid(a, a, a, indexing="ij")
    parity = (((i + j + k) % 2) * 2 - 1).ravel()
    verts = np.stack([i.ravel() / n, j.ravel() / n, k.ravel() / n, 0.01 * parity], axis=1)
    return Mesh4(verts, grid_index(grid_tets(n, n, n), (n + 1,) * 3), name="slab")


def depth_cutting(mesh: Mesh4, fraction: float) -> float:
    """A depth along NORMAL at which about `fraction` of the cells are cut (bisection)."""
    s = mesh.vertices @ NORMAL
    sc = s[mesh.cells]
    lo_c, hi_c = sc.min(axis=1), sc.max(axis=1)
    lo, hi = 0.0, float(s.max())
    for _ in range(40):
        mid = (lo + hi) / 2
        cut = np.mean((lo_c < mid) & (hi_c > mid))
        lo, hi = (mid, hi) if cut > fraction else (lo, mid)
    return (lo + hi) / 2


def walker(mesh: Mesh4, depth: float, turn: float):
    """A slice function walking the normal along a great circle from NORMAL, `turn` degrees a
    slice (a head walking at ~1 m/s on R = 0.95 m turns it ~0.75 degrees per 80 Hz frame),
    after a depth slider along NORMAL; its `index` attribute is its own fresh SliceIndex."""
    axis = np.array([1.0, -0.4, 0.2, 0.1])
    axis -= (axis @ NORMAL) * NORMAL
    axis /= np.linalg.norm(axis)
    step = np.radians(turn)
    walk = iter(np.cos(i * step) * NORMAL + np.sin(i * step) * axis for i in itertools.count())
    index = SliceIndex(mesh)
    for _ in range(2):  # a depth slider first: the walk starts from its normal
        slice_hyperplane(mesh, NORMAL, depth, index=index)

    def call():
        return slice_hyperplane(mesh, next(walk), depth, index=index)

    call.index = index
    return call


def run(quick: bool) -> None:
    """Measure and tabulate."""
    sizes = (10**4, 10**5) if quick else (10**5, 10**6)
    repeats = 5 if quick else 15
    walk_slices = 60 if quick else 240  # 30 / 120 degrees of turn at 0.5 degrees a slice
    walks = 2 if quick else 4
    rows = []
    for size in sizes:
        slab = all_cut_slab(size)
        t0 = time.perf_counter()
        slab_index = slice_index(slab)
        slab_build = time.perf_counter() - t0

        full_times = []  # every call of the full cut at this size, its row's best and median

        def full(s=slab, ix=slab_index, times=full_times):
            t = time.perf_counter()
            out = slice_hyperplane(s, [0, 0, 0, 1], 0.0, index=ix)
            times.append(time.perf_counter() - t)
            return out

        _, _, out = timed(full, repeats)
        full_row = [len(slab.cells), "full cut: every cell cut (2 triangles each)",
                    slab_index.last_finder, 1.0, 1.0, 0.0, 0.0, 0.0, len(out.cells),
                    slab_build, 1.0]
        rows.append(full_row)
        sphere = build("3-sphere", max(1, round((size / 48) ** (1 / 3)))).primary
        m = len(sphere.cells)
        sc = (sphere.vertices @ NORMAL)[sphere.cells]
        t0 = time.perf_counter()
        index = slice_index(sphere)
        build_s = time.perf_counter() - t0
        plain = SliceIndex(sphere, find_candidates=False)  # every cell examined
        d = depth_cutting(sphere, 0.01)
        cases = [("3-sphere mid slice, every cell examined", 0.0, plain, "same"),
                 ("3-sphere mid slice, a new normal each slice", 0.0, index, "tilt"),
                 (f"1 % cut: 3-sphere at depth {d:.3f}, same normal each slice (a depth "
                  "slider: interval table)", d, index, "same"),
                 (f"1 % cut: 3-sphere at depth {d:.3f}, a new normal each slice, tilted 1e-9 "
                  "(a still head)", d, index, "tilt"),
                 (f"1 % cut: 3-sphere at depth {d:.3f}, a random normal each slice", d,
                  index, "random")]
        cases += [(f"1 % cut: 3-sphere at depth {d:.3f}, normal turning {turn} degrees per "
                   "slice from a slider's", d, index, turn)
                  for turn in (0.5, 0.2, 0.05)]
        for label, depth, ix, how in cases:
            if how == "same":
                for _ in range(2):  # the second slice along a normal builds its table
                    slice_hyperplane(sphere, NORMAL, depth, index=ix)

                def call(s=sphere, ix=ix, d=depth):
                    return slice_hyperplane(s, NORMAL, d, index=ix)
            elif how == "tilt":
                # a distinct normal per call (1e-9 tilts leave the cut the same)
                tilts = iter(np.random.default_rng(0).normal(scale=1e-9, size=(10**6, 4)))

                def call(s=sphere, ix=ix, d=depth, tilts=tilts):
                    n = NORMAL + next(tilts)
                    return slice_hyperplane(s, n / np.linalg.norm(n), d, index=ix)
            elif how == "random":
                # unrelated normals (the 3-sphere cuts ~1 % at this depth along any of them)
                jumps = iter(np.random.default_rng(1).normal(size=(10**6, 4)))

                def call(s=sphere, ix=ix, d=depth, jumps=jumps):
                    n = next(jumps)
                    return slice_hyperplane(s, n / np.linalg.norm(n), d, index=ix)
            else:
                call = None  # a walker per walk, below
            cut = float(np.mean((sc.min(axis=1) < depth) & (sc.max(axis=1) > depth)))
            if how in (0.5, 0.2, 0.05):
                # the walk walked `walks` times (a fresh index and slider each time): each
                # slice's best, then their mean is 'best ms' (what a frame costs along the walk)
                # and the median of every slice 'median ms'; a full cut every 24 slices
                times, visits, fulls = np.empty((walks, walk_slices)), [], []
                finders: collections.Counter = collections.Counter()
                for w in range(walks):
                    call = walker(sphere, depth, how)
                    for i in range(walk_slices):
                        if i % 24 == 0:
                            fulls.append(timed(full, 1)[0])
                        t = time.perf_counter()
                        out = call()
                        times[w, i] = time.perf_counter() - t
                        visits.append(m if call.index.last_candidates is None
                                      else call.index.last_candidates)
                        finders[call.index.last_finder] += 1
                best, med = float(times.min(axis=0).mean()), float(np.median(times))
                full_best, visited = min(fulls), statistics.fmean(visits) / m
                finder = ", ".join(f"{name} {count / sum(finders.values()):.0%}"
                                   for name, count in finders.most_common())
            else:
                # in rounds with the full cut, a short case getting many calls (its best
                # needs them)
                timer = RoundRobin(slot=0.02, most=40)
                timer.add("full", full)
                timer.add("case", call)
                timer.run(repeats)
                best, med = timer.ms("case") / 1e3, timer.median_ms("case") / 1e3
                full_best, out = timer.ms("full") / 1e3, timer.last["case"]
                visited = 1.0 if ix.last_candidates is None else ix.last_candidates / m
                finder = ix.last_finder
            rows.append([m, label, finder, cut, visited, best * 1e3, med * 1e3, m / best,
                         len(out.cells), build_s,
                         (full_best / len(slab.cells)) / (best / m)])
        full_best = min(full_times)
        full_row[5:8] = [full_best * 1e3, statistics.median(full_times) * 1e3,
                         len(slab.cells) / full_best]
    write_results(
        "slicing",
        ["tetrahedra", "case", "candidates from", "cut", "examined", "best ms", "median ms",
         "tets/s",
         "triangles out", "index build s", "x faster than full cut"],
        rows,
        title="Slicing throughput (tetrahedra per second of mesh size, one process)",
        notes=["what a visitor sees: a slice inside one 80 Hz frame (12.5 ms); the 1 % cut's "
               "ratio to the full cut is retired as a target (issue 21)",
               "'cut' = fraction of cells the hyperplane crosses; 'examined' = fraction of cells "
               "whose corners the slice reads (the rest are never visited): with a depth "
               "slider's interval table (built the second time in a row a normal is used) "
               "nearly only the cut ones; for a normal near that one, its window widened by "
               "the tilt ('drifted table'); for any other, the cells of the vertices within an "
               "edge of the hyperplane on one side ('band'), or where that band is thick the "
               "blocks of 32 cells whose bounding boxes reach the hyperplane ('blocks')",
               "'candidates from': the finder of the case's last slice (turning rows: the share "
               "of the walk's slices each served)",
               "'x faster' compares time per mesh cell with the full cut of the same size, "
               "timed in turn with each case (the full cut's best over those calls), so that "
               "both meet the same state of the shared machine",
               "tets/s = mesh tetrahedra / best time; the index is built once per mesh",
               "full-cut rows: best and median of every call of the full cut at that size "
               "(its own repeats and those timed in turn with the cases)",
               f"turning rows: one walk of {walk_slices} consecutive slices, walked {walks} "
               "times from a fresh index: 'best ms' (and 'x faster') is the mean over the "
               "slices of each slice's best, 'median ms' the median of every slice; "
               "'examined' is their mean",
               "other rows: best and median of many calls, in rounds of the full cut and then "
               "enough calls of the case to fill ~20 ms (at most 40)",
               "random-normal row: 'cut' is along NORMAL (the 3-sphere is the same along any)",
               "shared 2-core machine: best of repeats is the figure to compare; load average "
               f"at the end of the run: {os.getloadavg()[0]:.2f}"])
