"""The demo as an installation runs it (chassis, servers, viewer in processes), headless: frames
presented per second and sensor-to-pixels latency per stop, beside the bare pipeline's (the same
processes and sockets, a viewer that draws nothing), and pixel error against presented frame
rate per level of detail of one stop."""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path
from typing import Any

from bench.results import gl_renderer, results_dir, write_results
from hypercave.demo.scenes import DEMO_REFRESH_HZ

#: The tour's length, as `hypercave demo` runs it by default.
TOUR_S = 30.0
#: The stop whose levels of detail are forced one after another: the superquadric at g = 2
#: (a 3-sphere), smooth, its cells growing as the cube of the resolution.
LOD_SCENE, LOD_PARAMS = "superquadric", {"g": 2.0}
LEVELS = (3, 4, 6, 8, 10, 13)


def _tour(scenes: list, seconds: float, *, bare: bool, refresh_hz: float,
          scene_keys: dict[str, Any] | None = None) -> Any:
    """One headless tour in a scratch folder (its pictures are not kept)."""
    from hypercave.demo.tour import run_headless_tour

    with tempfile.TemporaryDirectory(prefix="hypercave-bench-") as tmp:
        return run_headless_tour(scenes, seconds, Path(tmp), bare=bare, progress_out=None,
                                 max_fps=refresh_hz, scene_keys=scene_keys)


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("nan")


def tour_rows(scenes: list, seconds: float, refresh_hz: float = DEMO_REFRESH_HZ
              ) -> tuple[list[list], dict[str, Any]]:
    """Per stop (and the whole tour): the demo's figures and the bare pipeline's."""
    full = _tour(scenes, seconds, bare=False, refresh_hz=refresh_hz)
    bare = _tour(scenes, seconds, bare=True, refresh_hz=refresh_hz)
    rows = []
    for f, b in zip(full.stops, bare.stops, strict=True):
        rows.append([f.stop.label, f.resolution, f.error_px, f.triangles, f.frames_per_s,
                     f.latency(50), f.latency(99), b.frames_per_s, b.latency(50), b.latency(99),
                     _ratio(f.latency(50), b.latency(50)), _ratio(f.latency(99), b.latency(99))])
    whole = [full.presented / full.elapsed_s, full.latency(50), full.latency(99),
             bare.presented / bare.elapsed_s, bare.latency(50), bare.latency(99)]
    rows.append(["whole tour (frames / elapsed, shape builds included)", "", "", "",
                 whole[0], whole[1], whole[2], whole[3], whole[4], whole[5],
                 _ratio(whole[1], whole[4]), _ratio(whole[2], whole[5])])
    figures = {"tour_fps": whole[0], "tour_p50_ms": whole[1], "tour_p99_ms": whole[2],
               "bare_fps": whole[3], "bare_p50_ms": whole[4], "bare_p99_ms": whole[5],
               "tracker_rate_hz": full.tracker_rate_hz, "elapsed_s": full.elapsed_s,
               "bare_elapsed_s": bare.elapsed_s}
    return rows, figures


def lod_rows(levels: tuple[int, ...], seconds: float, refresh_hz: float = DEMO_REFRESH_HZ
             ) -> list[list]:
    """One stop at each forced resolution: its error on the wall, frame rate and latency,
    drawn and bare."""
    from hypercave.demo.scenes import select

    scene = dataclasses.replace(select([LOD_SCENE])[0], steps=(), params=dict(LOD_PARAMS))
    rows = []
    for level in levels:
        keys = {"resolution": level}
        f = _tour([scene], seconds, bare=False, refresh_hz=refresh_hz, scene_keys=keys).stops[0]
        b = _tour([scene], seconds, bare=True, refresh_hz=refresh_hz, scene_keys=keys).stops[0]
        rows.append([level, f.triangles, f.error_px, f.frames_per_s, f.latency(50),
                     f.latency(99), b.frames_per_s, b.latency(50), b.latency(99)])
    return rows


def chart(rows: list[list], path: Path) -> None:
    """Pixel error (log) against presented frames per second, one point per level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    error = [r[2] for r in rows]
    ax.semilogy([r[3] for r in rows], error, "o-", label="demo viewer (draws)")
    ax.semilogy([r[6] for r in rows], error, "s--", label="bare pipeline (draws nothing)")
    for r in rows:
        ax.annotate(f"res {r[0]}, {r[1]} tri", (r[3], r[2]), textcoords="offset points",
                    xytext=(4, 4), fontsize=7)
    ax.set_xlabel("frames presented per second")
    ax.set_ylabel("on-screen error of the level (px)")
    ax.set_title(f"{LOD_SCENE} g = {LOD_PARAMS['g']:g}: level of detail, error vs frame rate")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(quick: bool, refresh_hz: float = DEMO_REFRESH_HZ) -> None:
    """The tour's table, drawn and bare; the level-of-detail table and chart. `refresh_hz`:
    the viewer's display refresh (the tracker's rate shows whether every sample can reach
    the screen)."""
    from hypercave.demo.scenes import select

    load = os.getloadavg()[0]
    scenes = select(["tesseract-projection", "gaussian", "knotted-sphere"] if quick else None)
    rows, figures = tour_rows(scenes, 6.0 if quick else TOUR_S, refresh_hz)
    machine = [f"load average {load:.2f} at the start ({os.cpu_count()} cores); drawn by "
               f"{gl_renderer()}; 640x360, 4x multisampling, at most {refresh_hz:g} presents/s "
               "(the display's refresh)"]
    write_results(
        "demo_latency",
        ["stop", "level", "error px", "triangles", "frames/s", "p50 ms", "p99 ms",
         "bare frames/s", "bare p50 ms", "bare p99 ms", "p50 ratio", "p99 ratio"], rows,
        title="the demo headless, chassis, servers and viewer in processes: frames presented "
              "and sensor-to-pixels latency per stop, against the bare pipeline",
        notes=[*machine,
               "latency: the sample's time in the frame to the viewer's glFinish, both on "
               "this machine's time.time(); frames/s: presented while the stop showed",
               "bare: the same chassis, servers, sockets and decode, a viewer that presents "
               "each frame without drawing it (no upload, no draw)",
               f"tracker {figures['tracker_rate_hz']:.1f} Hz; tour {figures['elapsed_s']:.1f} "
               f"s drawn, {figures['bare_elapsed_s']:.1f} s bare"],
        extra={"figures": figures, "load_average": load})
    levels = (3, 6, 13) if quick else LEVELS
    lod = lod_rows(levels, 2.5 if quick else 5.0, refresh_hz)
    write_results(
        "demo_latency_lod",
        ["resolution", "triangles", "error px", "frames/s", "p50 ms", "p99 ms",
         "bare frames/s", "bare p50 ms", "bare p99 ms"], lod,
        title=f"one stop ({LOD_SCENE}, g = {LOD_PARAMS['g']:g}, 4D light) at forced levels "
              "of detail ([scene] resolution): on-screen error against presented frame rate",
        notes=[*machine, "error px: the server's own figure for the level, on the demo's wall "
               "(its status)"],
        extra={"load_average": load})
    try:
        chart(lod, results_dir() / "demo_latency_lod.png")
    except ImportError:
        print("matplotlib missing: no chart")
