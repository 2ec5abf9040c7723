"""Write the measured part of docs/performance.md from the benches: their tables and charts.

    .venv/bin/python docs/make_performance.py                  # run the benches, then write
    .venv/bin/python docs/make_performance.py --quick          # smaller bench runs
    .venv/bin/python docs/make_performance.py --from-results   # write from bench/results as is

The page's text outside the markers (what the figures mean, where the time goes) is kept; the
part between them is each section's bench tables, as the last run wrote them
(`bench/results/NAME.json`), with when they were measured and the load average then, and the
charts copied to docs/images/performance/. Compare ratios within one run, never absolute
times across runs.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.results import RESULTS_DIR, format_table  # noqa: E402

PAGE = ROOT / "docs" / "performance.md"
CHARTS = ROOT / "docs" / "images" / "performance"
BEGIN = "<!-- measured: written by docs/make_performance.py, do not edit by hand -->"
END = "<!-- end of measured -->"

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
            results_dir: Path, charts_dir: Path) -> str:
    """One section of the measured part: its tables (or why one is missing) and charts."""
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
            out += [f"![{chart}](images/performance/{chart})", ""]
    return "\n".join(out)


def measured(results_dir: Path = RESULTS_DIR, charts_dir: Path = CHARTS,
             load: float | None = None) -> str:
    """The whole measured part, between its markers."""
    head = [BEGIN, "", "## Measured"]
    if load is not None:
        head += ["", f"Load average when the run began: {load:.2f} (2 cores)."]
    body = [section(h, r, c, results_dir, charts_dir) for h, r, c in SECTIONS]
    return "\n".join(head + [""] + body + [END])


def with_measured(page: str, part: str) -> str:
    """The page with its measured part replaced (appended when it has none)."""
    if BEGIN in page and END in page:
        before, rest = page.split(BEGIN, 1)
        return before + part + rest.split(END, 1)[1]
    return page.rstrip("\n") + "\n\n" + part + "\n"


def main(argv: list[str]) -> int:
    """Run the benches (unless --from-results) and rewrite the page's measured part."""
    load = None if "--from-results" in argv else run_benches("--quick" in argv)
    PAGE.write_text(with_measured(PAGE.read_text(encoding="utf-8"), measured(load=load)),
                    encoding="utf-8")
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
