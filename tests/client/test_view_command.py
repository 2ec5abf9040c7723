"""`hypercave view` end to end: headless with a screenshot, bad configs, and the window back end
under Xvfb (skipped with its reason only where Xvfb cannot be had)."""

from __future__ import annotations

import asyncio
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hypercave.cli import main
from tests.client.displayserver import TinyDisplayServer

ROOT = Path(__file__).resolve().parents[2]


def square_is_drawn(png: Path, size=(160, 120)) -> None:
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape == (size[1], size[0], 3)
    h, w = img.shape[:2]
    # The desk default wall is 0.6 x 0.34 m, far smaller than the 1 m square centred at
    # (0, 1.5, -1.5): the front wall of the CAVE is given instead, where it covers the middle.
    centre = img[h // 2 - 5:h // 2 + 5, w // 2 - 5:w // 2 + 5]
    assert (centre.min(axis=2) > 200).all(), "the square covers the centre"
    assert (img[:h // 4].max(axis=2) < 60).all(), "above the square: background only"


async def test_headless_command_writes_a_screenshot(tmp_path, capsys):
    server = TinyDisplayServer(rate_hz=100)
    await server.start()
    png = tmp_path / "shot.png"
    try:
        argv = ["view", "--server", server.url, "--config", str(ROOT / "deploy/cave-4wall.toml"),
                "--wall", "front", "--headless", "--frames", "3", "--screenshot", str(png),
                "--size", "160x120", "--stereo", "quad-buffer", "--stereo-fallback", "mono",
                "--timeout", "20"]
        rc = await asyncio.to_thread(main, argv)
    finally:
        await server.stop()
    assert rc == 0
    out = capsys.readouterr()
    assert "falling back to mono" in out.err
    assert "frames 3" in out.out and "arrival->pixels" in out.out
    square_is_drawn(png)
    assert server.hellos[0].wall == "front"


def test_bad_configuration_exits_2_with_the_reason(tmp_path, capsys):
    bad = tmp_path / "wall.toml"
    bad.write_text("[walls.front]\nlower_left = [0, 0]\n")
    assert main(["view", "--config", str(bad), "--headless", "--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "[walls.front] lower_left" in err and "3 numbers" in err


def test_headless_without_server_times_out_showing_waiting(tmp_path, capsys):
    png = tmp_path / "wait.png"
    rc = main(["view", "--server", "ws://127.0.0.1:9", "--headless", "--frames", "1",
               "--timeout", "0.5", "--size", "200x120", "--screenshot", str(png)])
    assert rc == 1
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert (img[40:80, 20:180].min(axis=2) > 200).sum() > 20  # the white status text


def start_xvfb():
    """An Xvfb display (its process and name), or a skip reason."""
    if shutil.which("Xvfb") is None:
        return None, "Xvfb is not installed (apt-get install xvfb xauth; .ci/run does it)"
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "640x480x24",
                             "-nolisten", "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        return None, "Xvfb did not start"
    return (proc, f":{number}"), ""


async def view_under_xvfb(server: TinyDisplayServer, png: Path, frames: int,
                         *options: str) -> tuple[int, bytes, bytes]:
    """`hypercave [options] view` of the CAVE's front wall in a window on a fresh Xvfb, against
    `server` (started and stopped here), `frames` frames and a screenshot: (status, out, err);
    skips where Xvfb cannot be had."""
    started, reason = start_xvfb()
    if started is None:
        pytest.skip(reason)
    xvfb, display = started
    await server.start()
    try:
        env = {**os.environ, "DISPLAY": display}
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "hypercave", *options, "view", "--server", server.url,
            "--config", str(ROOT / "deploy/cave-4wall.toml"), "--wall", "front",
            "--stereo", "mono", "--frames", str(frames), "--screenshot", str(png),
            "--size", "160x120", "--timeout", "30", cwd=ROOT, env=env,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
        out, err = await asyncio.wait_for(proc.communicate(), 60)
    finally:
        await server.stop()
        xvfb.kill()
        xvfb.wait()
    return proc.returncode, out, err


async def test_window_back_end_opens_and_draws_under_xvfb(tmp_path):
    server = TinyDisplayServer(rate_hz=100)
    png = tmp_path / "window.png"
    status, out, err = await view_under_xvfb(server, png, 3)
    assert status == 0, err.decode()[-2000:]
    assert b"frames 3" in out
    # The CAVE configuration asks for fullscreen: the window fills Xvfb's 640 x 480 screen.
    square_is_drawn(png, size=(640, 480))
    assert server.hellos and server.hellos[0].wall == "front"


async def test_a_window_too_slow_for_the_server_s_period_draws_at_a_lower_quality(tmp_path):
    """The window's own framebuffer takes the scaled picture: a server asking for 5000 Hz
    (no frame is that fast) makes the viewer step down, and the square is still drawn."""
    server = TinyDisplayServer(rate_hz=100, display_hz=5000.0)
    png = tmp_path / "window.png"
    status, _, err = await view_under_xvfb(server, png, 12, "-v")
    assert status == 0, err.decode()[-2000:]
    assert b"render quality: " in err  # it stepped down (and drew through the scaled target)
    assert any(s.adapting for s in server.stats)
    square_is_drawn(png, size=(640, 480))
