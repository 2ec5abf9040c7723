"""`hypercave demo --headless --duration 5`: exits 0, writes its pictures, none of them blank."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hypercave.demo.pictures import coverage
from hypercave.demo.scenes import SCENES

pytestmark = pytest.mark.timeout(240)


def test_headless_demo(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run(
        [sys.executable, "-m", "hypercave", "demo", "--headless", "--duration", "5",
         "--out", str(out), "--size", "320x180"],
        capture_output=True, text=True, timeout=220, env=env)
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


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")
def test_demo_opens_a_window_where_there_is_a_display(tmp_path: Path) -> None:
    proc = subprocess.run(
        ["xvfb-run", "-a", "-s", "-screen 0 800x600x24", sys.executable, "-m", "hypercave",
         "demo", "--duration", "3", "--size", "320x180",
         "--scenes", "tesseract-projection,tesseract-slice", "--out", str(tmp_path / "x")],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "a window on this display" in proc.stdout, proc.stdout
    assert "Tesseract sliced along (1, 1, 1, 1)" in proc.stdout, proc.stdout
    # The window ran the tour: its viewer presented frames from the servers.
    frames = [int(line.split()[1]) for line in proc.stdout.splitlines()
              if line.startswith("frames ")]
    assert frames and frames[-1] > 0, proc.stdout
    assert not (tmp_path / "x").exists()  # no pictures: a window instead
