"""Capacity: the largest scene per object and mode whose server frame still holds 80 Hz."""

from __future__ import annotations

import gc
import math
import time

import numpy as np

RATE = 80.0
BUDGET_MS = 1000.0 / RATE
QUANTILE = 95  # "holds 80 Hz": 95 % of the frames within the 12.5 ms period
BUILD_LIMIT_S = 20.0  # a resolution whose shape takes longer than this to build ends the search
MAX_CELLS = 1_500_000  # the search stops before a step forecast to exceed this (memory)


def _through_centre(out):  # noqa: ANN001, ANN202 - a MappingOutput
    """The output with the slice depth at 0, so the section cuts the object's middle (the walk's
    hands may put the hyperplane beside it, and an empty section would measure nothing)."""
    import dataclasses

    if out.view.mode != "slice":
        return out
    return dataclasses.replace(out, view=dataclasses.replace(out.view, slice_depth=0.0))


def frame_times(name: str, mode: str, resolution: int, frames: int) -> dict:
    """Server frame times (ms) of `frames` walk samples at a fixed resolution; every sample moves
    the head, so every frame recomputes the geometry, as when a visitor walks."""
    from server.app import ServerApp
    from server.config import ServerConfig
    from server.tracking.simulated import SimulatedSource

    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0", object_name=name, mode=mode,
                       resolution=resolution, max_cells=10**8, gc_freeze=False,
                       mapping={"mode_button_mask": 0, "freeze_button_mask": 0})
    source = SimulatedSource("walk")
    app = ServerApp(cfg, source=source)
    t0 = time.perf_counter()
    out, tracking = app._map(source.sample_at(0.0, 0, 0.0), [])
    app._make_frame(_through_centre(out), tracking)  # builds the shape, index and first frame
    build_s = time.perf_counter() - t0
    for k in range(1, 4):
        out, tracking = app._map(source.sample_at(k / RATE, k, k / RATE), [])
        app._make_frame(_through_centre(out), tracking)
    times, sizes = [], []
    gc.collect()
    gc.disable()  # the server freezes its start-up objects; here a clean heap per frame
    try:
        for k in range(4, 4 + frames):
            t = 2.0 + k / RATE
            sample = source.sample_at(t, k, t)
            t1 = time.perf_counter()
            out, tracking = app._map(sample, [])
            _, data, meshes, _, _ = app._make_frame(_through_centre(out), tracking)
            times.append((time.perf_counter() - t1) * 1000.0)
            sizes.append(len(data) + sum(len(m) for m in meshes.values()))
    finally:
        gc.enable()
    app._executor.shutdown(wait=False)
    stats = app.scene.stats
    return {"build_s": build_s, "p50": float(np.percentile(times, 50)),
            "pq": float(np.percentile(times, QUANTILE)), "p99": float(np.percentile(times, 99)),
            "cells": int(stats.cells), "resolution": int(stats.resolution),
            "bytes": int(np.median(sizes)), "recomputed": int(stats.recomputed)}


def largest(name: str, mode: str, frames: int, growth: float) -> tuple[dict | None, dict | None]:
    """(largest passing trial, first failing trial) along increasing resolutions."""
    from server.fourd.shapes import registry

    spec = registry.SPECS[name]
    r = max(1, spec.min_resolution)
    best = fail = None
    prev: dict | None = None
    while r <= spec.max_resolution:
        try:
            trial = frame_times(name, mode, r, frames)
        except MemoryError:
            break
        except ValueError as exc:  # GeometryError, DisplayProtocolError (a mesh over the cap)
            fail = {"error": f"res {r}: {type(exc).__name__}: {str(exc)[:70]}"}
            break
        trial["asked"] = r
        if trial["pq"] <= BUDGET_MS:
            best = trial
        else:
            fail = trial
            break
        if trial["build_s"] > BUILD_LIMIT_S:
            break
        if best is not None and best["resolution"] < r:
            break  # the shape caps its resolution below what was asked
        nxt = max(r + 1, int(math.ceil(r * growth)))
        # cells grow as a power of the resolution (3 for solids, 2 for surfaces): forecast the
        # next step from the last two and stop before one that would not fit in memory
        power = 3.0
        if prev is not None and prev["cells"] and trial["cells"] > prev["cells"]:
            power = math.log(trial["cells"] / prev["cells"]) / math.log(r / prev["asked"])
        if trial["cells"] * (nxt / r) ** max(power, 1.0) > MAX_CELLS:
            trial["capped"] = True
            break
        prev, r = trial, nxt
    return best, fail


def lod_times(name: str, mode: str, frames: int, max_cells: int) -> dict:
    """Server frame times (ms) with the level of detail choosing the mesh (desk wall, default
    0.5 px bound) under a cell cap; frames that changed the resolution (a rebuild, which the
    server runs off the loop) are counted, not timed."""
    from server.app import ServerApp
    from server.config import ServerConfig
    from server.tracking.simulated import SimulatedSource

    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0", object_name=name, mode=mode,
                       max_cells=max_cells, gc_freeze=False,
                       mapping={"mode_button_mask": 0, "freeze_button_mask": 0})
    source = SimulatedSource("walk")
    app = ServerApp(cfg, source=source)
    stats = app.scene.stats
    times, errors, rebuilds = [], [], 0
    resolutions = set()
    gc.collect()
    try:
        for k in range(frames + 4):
            t = 2.0 + k / RATE
            out, tracking = app._map(source.sample_at(t, k, t), [])
            before = (stats.resolution, app.scene.shape)
            rebuild = app.scene.shape is None
            gc.disable()
            t1 = time.perf_counter()
            app._make_frame(_through_centre(out), tracking)
            ms = (time.perf_counter() - t1) * 1000.0
            gc.enable()
            if stats.building:
                # the level of detail builds beside the frames (a new object shows a quick
                # mesh first): wait for it, so the rows time the level the scene settles on
                app.scene.wait_for_builds(timeout=BUILD_LIMIT_S * 3)
                rebuild = True
            if k < 4 or rebuild or (stats.resolution, app.scene.shape) != before:
                rebuilds += k >= 4
                continue
            times.append(ms)
            errors.append(stats.error_px)
            resolutions.add(stats.resolution)
    finally:
        app._executor.shutdown(wait=False)
        app._lod_builder.shutdown(wait=False)
    if not times:
        times = [math.nan]
        errors = [stats.error_px]
    return {"p50": float(np.percentile(times, 50)), "pq": float(np.percentile(times, QUANTILE)),
            "resolutions": sorted(resolutions) or [stats.resolution], "cells": int(stats.cells),
            "error_max": float(max(errors)), "rebuilds": rebuilds}


def run_lod(quick: bool) -> None:
    """Table: every smooth object at the scene's default cell cap, as the server runs it."""
    from bench.results import write_results
    from server.fourd.shapes import registry
    from server.scene_config import SceneConfig

    cap = SceneConfig().max_cells
    frames = 24 if quick else 120
    rows = []
    for name in registry.names():
        if not registry.SPECS[name].smooth:
            continue
        for mode in ("projection", "slice"):
            r = lod_times(name, mode, frames, cap)
            rows.append([name, mode, "/".join(map(str, r["resolutions"])), r["cells"],
                         round(r["error_max"], 3), round(r["p50"], 2), round(r["pq"], 2),
                         "yes" if r["pq"] <= BUDGET_MS else "NO", r["rebuilds"]])
            print(f"  lod {name} {mode}: {rows[-1][2:]}", flush=True)
    write_results(
        "capacity_lod", ["object", "mode", "resolution", "cells", "max error px", "p50 ms",
                         f"p{QUANTILE} ms", "holds 80 Hz", "LOD changes"], rows,
        title=f"Level of detail at the scene's default cap ({cap:,} cells): the desk wall, "
              f"0.5 px bound, server frame p{QUANTILE} against {BUDGET_MS} ms",
        notes=["the walk script from 2 s on; a frame that changes the resolution (built off "
               "the loop by the server) is counted under LOD changes, not timed",
               "max error px: the level of detail's stated error on the largest wall; above 0.5 "
               "the cap binds (the status line shows the achieved error)",
               f"{frames} frames per row; one thread, in process"])


def run(quick: bool) -> None:
    """Search each object and mode; table of the largest scene that holds 80 Hz."""
    from bench.bench_reliability import record
    from bench.results import write_results
    from server.fourd.shapes import registry

    run_lod(quick)
    frames = 12 if quick else 40
    growth = 2.0 if quick else 1.3
    rows = []
    for name in registry.names():
        for mode in ("projection", "slice"):
            t0 = time.perf_counter()
            try:
                best, fail = largest(name, mode, frames, growth)
            except Exception as exc:  # noqa: BLE001 - a shape that cannot run here is a row
                rows.append([name, mode, "-", "-", "-", "-", "-", "-",
                             f"{type(exc).__name__}: {str(exc)[:60]}"])
                continue
            if fail and "error" in fail:
                nxt = fail["error"]
            elif fail:
                nxt = (f"res {fail['resolution']}: {fail['cells']} cells, p{QUANTILE} "
                       f"{fail['pq']:.1f} ms")
            elif best is not None and best.get("capped"):
                nxt = f"not tried: next step over {MAX_CELLS:,} cells (memory)"
            else:
                nxt = "max resolution reached"
            if best is None:
                rows.append([name, mode, "-", "-", "-", "-", "-", "-", nxt])
            else:
                rows.append([name, mode, best["resolution"], best["cells"],
                             round(best["p50"], 2), round(best["pq"], 2), round(best["p99"], 2),
                             round(best["bytes"] / 1e3, 1), nxt])
            print(f"  {name} {mode}: {rows[-1][2:]} ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    write_results(
        "capacity", ["object", "mode", "largest res", "cells", "p50 ms", f"p{QUANTILE} ms",
                     "p99 ms", "kB/frame", "next step"], rows,
        title=f"Largest scene that holds 80 Hz (p{QUANTILE} of the server frame <= "
              f"{BUDGET_MS} ms: mapping, projection/slice, lighting, encoding), this machine",
        notes=["every frame recomputes (the walk moves the head each sample); one thread, "
               "measured in process with the collector off",
               "cells: of the 4D mesh at that resolution (tetrahedra, triangles or edges)",
               "slice: the hyperplane through the object's centre (depth 0), turning with the "
               "head",
               f"{'quick: resolutions doubled' if quick else 'resolutions grown by 1.3x'}; "
               f"{frames} frames per trial"])
    held = [f"{r[0]} {r[1]} res {r[2]} ({r[3]} cells)" for r in rows if r[2] != "-"]
    record("load", "largest scene holding 80 Hz, per object and mode", len(rows),
           "; ".join(held), ok=len(held) == len(rows),
           source="bench/bench_capacity.py" + (" --quick" if quick else ""))
