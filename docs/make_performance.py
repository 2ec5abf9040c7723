"""Write the measured part of docs/performance.md from the benches: their tables and charts.

    .venv/bin/python docs/make_performance.py                  # run the benches, then write
    .venv/bin/python docs/make_performance.py --quick          # smaller bench runs
    .venv/bin/python docs/make_performance.py --from-results   # write from bench/results as is
    .venv/bin/python docs/make_performance.py --gpu DIR        # a GPU machine's run (bench/gpu.sh)

The page's text outside the markers (what the figures mean, where the time goes) is kept; the
part between them is each section's bench tables, as the last run wrote them
(`bench/results/NAME.json`), with when they were measured and the load average then, and the
charts copied to docs/images/performance/. Compare ratios within one run, never absolute
times across runs. `--gpu DIR` writes instead the page's GPU part (its own markers) from the
files `bench/gpu.sh run` leaves (machine.md, results.tar.gz): the machine, issue 19's absolute
targets against its figures, and its tables.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bench_tracker_latency import TARGET_P99_MS as TRACKER_P99_MS  # noqa: E402
from bench.results import RESULTS_DIR, format_table  # noqa: E402

PAGE = ROOT / "docs" / "performance.md"
CHARTS = ROOT / "docs" / "images" / "performance"
BEGIN = "<!-- measured: written by docs/make_performance.py, do not edit by hand -->"
END = "<!-- end of measured -->"
GPU_BEGIN = "<!-- gpu: written by docs/make_performance.py --gpu, do not edit by hand -->"
GPU_END = "<!-- end of gpu -->"

#: (heading, bench results shown, charts shown): the figures the page is about, in the order a
#: visitor's frame meets them, then the speed-against-accuracy charts.
SECTIONS = (
    ("Tracker and server against bare peers (ratios in one run)",
     ("tracker_latency", "server_latency"), ("tracker_latency.png", "server_latency.png")),
    ("The demo: presented frames, sensor to pixels, the level of detail's error against frame rate",
     ("demo_latency", "demo_latency_lod"), ("demo_latency_lod.png",)),
    ("Screens: draw time, arrival to pixels, the browser against the Python viewer",
     ("client_frame_time", "client_arrival_to_pixels", "browser_vs_python_client"),
     ("client_frame_time.png",)),
    ("Geometry: speed against accuracy (slicing, the Gaussian graph)",
     ("slicing", "geometry_accuracy", "gaussian_vs_marching_cubes"),
     ("geometry_accuracy.png", "gaussian_vs_marching_cubes.png")),
)
#: What `bench/gpu.sh run` measures, shown the same way (charts under gpu/).
GPU_SECTIONS = (
    ("Tracker and server", ("tracker_latency", "server_latency"), ("server_latency.png",)),
    ("The demo, on a display refreshing at the tracker's rate", ("demo_latency",
                                                                  "demo_latency_lod"),
     ("demo_latency_lod.png",)),
    ("Screens", ("client_frame_time", "client_arrival_to_pixels"), ("client_frame_time.png",)),
)
#: Issue 19's absolute target for a GPU machine's server with 16 screens (the tracker's is
#: its bench's own, `TRACKER_P99_MS`).
GPU_SERVER_16_P99_MS = 5.0
#: The benches that write those results (`hypercave bench NAME`).
BENCHES = ("tracker_latency", "server_latency", "demo_latency", "client", "browser", "slicing",
           "geometry_accuracy", "gaussian_vs_marching_cubes")


def run_benches(quick: bool) -> float:
    """Run the benches in one `hypercave bench` process; the load average before it."""
    load = os.getloadavg()[0]
    command = [sys.executable, "-m", "hypercave", "bench", *BENCHES] + (["--quick"] if quick
                                                                        else [])
    subprocess.run(command, cwd=ROOT, check=True)
    return load


def section(heading: str, results: tuple[str, ...], charts: tuple[str, ...],
            results_dir: Path, charts_dir: Path, link: str = "images/performance") -> str:
    """One section of the measured part: its tables (or why one is missing) and charts, copied
    to `charts_dir` (`link` from the page)."""
    out = [f"### {heading}", ""]
    for name in results:
        path = results_dir / f"{name}.json"
        if not path.exists():
            out += [f"`{name}`: not measured yet (`hypercave bench`).", ""]
            continue
        data = json.loads(path.read_text())
        out += [f"**{data.get('title', name)}** ({data.get('when', '?')}"
                + (f", load {data['load']:.2f}" if "load" in data else "") + ")", "",
                format_table(data["columns"], data["rows"]), ""]
        out += [f"- {note}" for note in data.get("notes", [])]
        out += [""] if data.get("notes") else []
    for chart in charts:
        source = results_dir / chart
        if source.exists():
            charts_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, charts_dir / chart)
            out += [f"![{chart}]({link}/{chart})", ""]
    return "\n".join(out)


def measured(results_dir: Path = RESULTS_DIR, charts_dir: Path = CHARTS,
             load: float | None = None) -> str:
    """The whole measured part, between its markers."""
    head = [BEGIN, "", "## Measured"]
    if load is not None:
        head += ["", f"Load average when the run began: {load:.2f} (2 cores)."]
    body = [section(h, r, c, results_dir, charts_dir) for h, r, c in SECTIONS]
    return "\n".join(head + [""] + body + [END])


def _rows(results_dir: Path, name: str) -> list[dict]:
    """A bench's rows as {column: value} (none where it did not run)."""
    path = results_dir / f"{name}.json"
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    return [dict(zip(data["columns"], row, strict=True)) for row in data["rows"]]


def gpu_targets(results_dir: Path) -> list[str]:
    """Issue 19's absolute targets for a GPU machine, each with its figure and whether met."""
    def line(what: str, figure: float | None, bound: str, met: bool) -> str:
        shown = "not measured" if figure is None else f"{figure:.3g}"
        return f"- {what}: {shown} ({bound}): " + ("met" if met else "**not met**")

    out = []
    tracker = [r for r in _rows(results_dir, "tracker_latency")
               if str(r["path"]).startswith("MotionStar")]
    p99 = float(tracker[0]["p99 ms"]) if tracker else None
    out.append(line("chassis to `Sample`, p99 ms", p99, f"under {TRACKER_P99_MS:g}",
                    p99 is not None and p99 < TRACKER_P99_MS))
    sixteen = [r for r in _rows(results_dir, "server_latency")
               if not str(r["scene"]).startswith(" ") and int(r["screens"]) == 16]
    for r in sixteen or [{"scene": "server", "p99 ms": None}]:
        p99 = None if r["p99 ms"] is None else float(r["p99 ms"])
        out.append(line(f"{r['scene']}, end to end with 16 screens, p99 ms", p99,
                        f"under {GPU_SERVER_16_P99_MS:g}",
                        p99 is not None and p99 < GPU_SERVER_16_P99_MS))
    demo = results_dir / "demo_latency.json"
    figures = json.loads(demo.read_text()).get("figures", {}) if demo.exists() else {}
    fps, rate = figures.get("tour_fps"), figures.get("tracker_rate_hz")
    # "equal": within the 5 % that a tour's shape builds and stop changes take
    out.append(line("the demo's presented frames/s over the whole tour", fps,
                    "the tracker's " + (f"{rate:.1f} Hz" if rate else "rate"),
                    fps is not None and bool(rate) and fps >= 0.95 * rate))
    return out


def gpu_part(files: Path, charts_dir: Path = CHARTS / "gpu") -> str:
    """The page's GPU part from `bench/gpu.sh run`'s files: machine, targets, tables."""
    machine = (files / "machine.md").read_text(encoding="utf-8").strip()
    with tempfile.TemporaryDirectory(prefix="hypercave-gpu-") as tmp:
        results = Path(tmp)
        with tarfile.open(files / "results.tar.gz") as tar:
            tar.extractall(results, filter="data")
        body = [section(h, r, c, results, charts_dir, "images/performance/gpu")
                for h, r, c in GPU_SECTIONS]
        targets = gpu_targets(results)
    head = [GPU_BEGIN, "", "## On a GPU machine", "", "Measured by `bench/gpu.sh run` on:", "",
            machine, "", "Issue 19's absolute targets there:", "", *targets, ""]
    return "\n".join(head + body + [GPU_END])


def with_part(page: str, part: str, begin: str = BEGIN, end: str = END) -> str:
    """The page with the part between `begin` and `end` replaced (appended when it has none)."""
    if begin in page and end in page:
        before, rest = page.split(begin, 1)
        return before + part + rest.split(end, 1)[1]
    return page.rstrip("\n") + "\n\n" + part + "\n"


def main(argv: list[str]) -> int:
    """Run the benches (unless --from-results) and rewrite the page's measured part; with
    --gpu DIR, its GPU part instead."""
    page = PAGE.read_text(encoding="utf-8")
    if "--gpu" in argv:
        page = with_part(page, gpu_part(Path(argv[argv.index("--gpu") + 1])), GPU_BEGIN,
                         GPU_END)
    else:
        load = None if "--from-results" in argv else run_benches("--quick" in argv)
        page = with_part(page, measured(load=load))
    PAGE.write_text(page, encoding="utf-8")
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
