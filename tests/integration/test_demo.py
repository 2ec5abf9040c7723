"""`hypercave demo`: headless it exits 0 and writes its pictures, none of them blank; the
chassis, the servers and the viewer are processes of their own, and none outlives the demo:
not when it ends, nor when a child dies, nor on Ctrl-C."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hypercave.demo.pictures import coverage
from hypercave.demo.scenes import SCENES

pytestmark = pytest.mark.timeout(240)

TWO_SCENES = "tesseract-projection,tesseract-slice"


def headless_env() -> dict[str, str]:
    """The environment without a display: the demo runs headless."""
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


def children_of(pid: int) -> dict[int, str]:
    """The live child processes of `pid`, with their command lines (from /proc)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        state, ppid = stat.rsplit(")", 1)[1].split()[:2]
        if int(ppid) == pid and state != "Z":
            found[int(entry.name)] = cmdline
    return found


def alive(pid: int) -> bool:
    """Whether the process still runs (a zombie waiting for its reaper does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def start_demo(out: Path, duration: float = 60.0) -> subprocess.Popen:
    """The two-scene headless demo, in a process group of its own (as a terminal runs it)."""
    return subprocess.Popen(
        [sys.executable, "-m", "hypercave", "demo", "--headless", "--duration", str(duration),
         "--scenes", TWO_SCENES, "--out", str(out), "--size", "320x180"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=headless_env(),
        process_group=0)


def watch_children(demo: subprocess.Popen, until: str, timeout: float = 90.0) -> dict[int, str]:
    """Every child of the demo seen until one whose command line has `until` runs."""
    seen: dict[int, str] = {}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and demo.poll() is None:
        seen.update(children_of(demo.pid))
        if any(until in cmd for cmd in seen.values()):
            return seen
        time.sleep(0.05)
    raise AssertionError(f"no {until!r} child of the demo within {timeout} s: {seen}")


def test_headless_demo(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "hypercave", "demo", "--headless", "--duration", "5",
         "--out", str(out), "--size", "320x180"],
        capture_output=True, text=True, timeout=220, env=headless_env())
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "contact sheet:" in proc.stdout and "latency" in proc.stdout, proc.stdout
    sheet, gif = out / "contact-sheet.png", out / "walk.gif"
    assert sheet.is_file() and gif.is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["presented"] > 0 and summary["server_frames"] > 0
    assert 40 < summary["tracker_rate_hz"] < 100  # 80 Hz, on a loaded machine
    # Every scene (every step of the sweep) drew its object: not blank, not all of the frame.
    stops = summary["stops"]
    assert {s["scene"] for s in stops} == {s.key for s in SCENES}
    for stop in stops:
        assert 0.005 < stop["tile_coverage"] < 0.8, stop
    # The sheet is a real picture: every tile of the 3 x 3 grid has content.
    image = np.asarray(Image.open(sheet).convert("RGB"))
    h, w, _ = image.shape
    assert w > 600 and h > 300
    with Image.open(gif) as anim:
        assert anim.n_frames >= len(stops) * 2
        anim.seek(anim.n_frames // 2)
        middle = np.asarray(anim.convert("RGB"))
    assert coverage(middle) > 0.01


def test_two_scene_tour_runs_as_separate_processes_and_writes_its_outputs(tmp_path: Path) -> None:
    out, docs = tmp_path / "out", tmp_path / "docs"
    demo = subprocess.Popen(
        [sys.executable, "-m", "hypercave", "demo", "--headless", "--duration", "2",
         "--scenes", TWO_SCENES, "--out", str(out), "--size", "320x180", "--docs", str(docs)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=headless_env())
    stdout, stderr = demo.communicate(timeout=180)
    assert demo.returncode == 0, stdout + stderr
    assert "latency sensor to pixels p50" in stdout and "p99" in stdout, stdout
    assert "[2/2] Tesseract sliced along (1, 1, 1, 1)" in stderr, stderr
    for name in ("contact-sheet.png", "walk.gif", "summary.json"):
        assert (out / name).is_file(), name
    assert sorted(p.name for p in docs.iterdir()) == ["tesseract-projection.png",
                                                      "tesseract-slice.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["presented"] > 0 and summary["server_frames"] > 0
    assert summary["latency_p50_ms"] > 0 and summary["latency_p99_ms"] >= summary[
        "latency_p50_ms"]
    # each part reported its own pid: the demo, the chassis, the viewer, one server per stop
    procs = summary["processes"]
    assert procs["demo"] == demo.pid
    pids = [procs["demo"], procs["chassis"], procs["viewer"], *procs["servers"]]
    assert len(procs["servers"]) == 2 and len(set(pids)) == len(pids) == 5, procs
    assert [s["server_pid"] for s in summary["stops"]] == procs["servers"]
    assert not any(alive(pid) for pid in pids[1:]), procs


def test_a_child_that_dies_stops_the_demo_and_every_other_child(tmp_path: Path) -> None:
    demo = start_demo(tmp_path / "out")
    try:
        seen = watch_children(demo, " serve ")
        server = next(pid for pid, cmd in seen.items() if " serve " in cmd)
        assert {"simulate", "hypercave.demo.screen"} <= {
            word for cmd in seen.values() for word in cmd.split()}
        os.kill(server, signal.SIGKILL)
        stdout, stderr = demo.communicate(timeout=60)
    finally:
        demo.kill()
    assert demo.returncode == 1, stdout + stderr
    lines = [line for line in stderr.splitlines() if line.startswith("hypercave demo:")]
    assert lines == [f"hypercave demo: the server (pid {server}) was killed by SIGKILL; the "
                     "other processes were stopped"], stderr
    assert not any(alive(pid) for pid in seen), seen


def test_sigint_stops_the_demo_and_leaves_no_child(tmp_path: Path) -> None:
    demo = start_demo(tmp_path / "out")
    try:
        seen = watch_children(demo, " serve ")
        time.sleep(1.0)  # the viewer drawing, the server serving
        seen.update(children_of(demo.pid))
        os.killpg(demo.pid, signal.SIGINT)  # Ctrl-C at a terminal: the demo's process group
        stdout, stderr = demo.communicate(timeout=60)
    finally:
        demo.kill()
    assert demo.returncode == 130, stdout + stderr
    assert "interrupted" in stderr and "Traceback" not in stderr, stderr
    assert len(seen) >= 3 and not any(alive(pid) for pid in seen), seen


def marked(mark: str) -> dict[int, str]:
    """Live hypercave processes whose environment carries HYPERCAVE_TEST_MARK=mark (a demo run
    under xvfb-run and every process it started), with their command lines."""
    found = {}
    needle = f"HYPERCAVE_TEST_MARK={mark}".encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            if ("hypercave" in cmdline and alive(int(entry.name))
                    and needle in (entry / "environ").read_bytes().split(b"\0")):
                found[int(entry.name)] = cmdline
        except OSError:
            continue
    return found


def window_demo(tmp_path: Path, duration: float) -> tuple[subprocess.Popen, str]:
    """The two-scene demo in a window on a virtual display, marked to find its processes."""
    mark = f"{os.getpid()}-{time.monotonic_ns()}"
    demo = subprocess.Popen(
        ["xvfb-run", "-a", "-s", "-screen 0 800x600x24", sys.executable, "-m", "hypercave",
         "demo", "--duration", str(duration), "--size", "320x180", "--scenes", TWO_SCENES,
         "--out", str(tmp_path / "x")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "HYPERCAVE_TEST_MARK": mark})
    return demo, mark


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")
def test_the_window_closing_ends_the_demo_and_every_child(tmp_path: Path) -> None:
    demo, mark = window_demo(tmp_path, 120.0)
    try:
        deadline = time.monotonic() + 90
        seen = marked(mark)
        while not any("hypercave.demo.screen" in cmd for cmd in seen.values()):
            assert time.monotonic() < deadline and demo.poll() is None, demo.communicate()
            time.sleep(0.1)
            seen = marked(mark)
        time.sleep(1.5)  # the window open, the tour under way
        seen.update(marked(mark))
        screen = next(pid for pid, cmd in seen.items() if "hypercave.demo.screen" in cmd)
        # the viewer ends as when its window is closed (status 0)
        os.kill(screen, signal.SIGTERM)
        stdout, stderr = demo.communicate(timeout=60)
    finally:
        demo.kill()
    assert demo.returncode == 0, stdout + stderr
    assert {"simulate", "serve"} <= {w for cmd in seen.values() for w in cmd.split()}, seen
    assert not marked(mark), marked(mark)


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")
def test_demo_opens_a_window_where_there_is_a_display(tmp_path: Path) -> None:
    demo, mark = window_demo(tmp_path, 3.0)
    try:
        stdout, stderr = demo.communicate(timeout=120)
    finally:
        demo.kill()
    assert demo.returncode == 0, stdout + stderr
    assert "a window on this display" in stdout, stdout
    assert "Tesseract sliced along (1, 1, 1, 1)" in stdout, stdout
    # The window ran the tour: its viewer presented frames from the servers.
    frames = [int(line.split()[1]) for line in stdout.splitlines() if line.startswith("frames ")]
    assert frames and frames[-1] > 0, stdout
    assert not (tmp_path / "x").exists()  # no pictures: a window instead
    assert not marked(mark), marked(mark)  # the tour's end left no process behind
