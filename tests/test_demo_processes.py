"""The demo's process supervision (`hypercave.demo.processes`), its server files, and the
announcing children (`serve --announce`, `simulate --announce`) as real processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from hypercave.demo.processes import (
    PARENT_ENV,
    ChildDied,
    Processes,
    command_argv,
    exit_description,
)
from hypercave.demo.scenes import SCENES, server_tables, toml_text
from server.config import load_config

pytestmark = pytest.mark.timeout(120)


def gone(pid: int) -> bool:
    """Whether the process has ended (a zombie waiting for its reaper counts as ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_every_stop_is_a_server_file_the_server_reads(tmp_path: Path) -> None:
    for scene in SCENES:
        for params in scene.step_params():
            tables = server_tables(scene, params, tracker="tcp://127.0.0.1:6000",
                                   size=(320, 180), scene_keys={"resolution": 8})
            path = tmp_path / f"{scene.key}.toml"
            path.write_text(toml_text(tables))
            assert tomllib.loads(path.read_text()) == tables
            cfg = load_config(path)  # every key known to the server, every value accepted
            assert (cfg.object_name, cfg.mode, cfg.params) == (scene.object_name, scene.mode,
                                                                params)
            assert cfg.tracker == "tcp://127.0.0.1:6000" and cfg.resolution == 8
            assert cfg.mapping["mode_button_mask"] == 0
            assert cfg.walls["demo"]["size"] == [320, 180]
            if scene.slice_depth is not None:
                d = cfg.mapping["slice_depth"]
                assert (d.at_low, d.neutral, d.at_high) == scene.slice_depth


def test_a_child_that_dies_is_named_with_its_status_and_last_line(tmp_path: Path) -> None:
    with Processes(tmp_path) as procs:
        child = procs.start("worker", [sys.executable, "-c",
                                       "import sys; print('the cause', file=sys.stderr); "
                                       "sys.exit(3)"])
        with pytest.raises(ChildDied) as died:
            procs.wait_event(child, "listening", 20.0)
    assert died.value.child is child and died.value.status == 3
    assert str(died.value) == (f"the worker (pid {child.pid}) exited with status 3 (the cause); "
                               "the other processes were stopped")
    assert exit_description(-signal.SIGKILL) == "was killed by SIGKILL"


def test_stop_all_ends_a_child_that_ignores_sigterm(tmp_path: Path) -> None:
    script = ("import json, signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
              "print(json.dumps({'event': 'listening'}), flush=True); time.sleep(60)")
    procs = Processes(tmp_path)
    stubborn = procs.start("stubborn", [sys.executable, "-c", script])
    polite = procs.start("polite", [sys.executable, "-c", "import time; time.sleep(60)"])
    procs.wait_event(stubborn, "listening", 20.0)
    t0 = time.monotonic()
    procs.stop_all(timeout=0.5)
    assert time.monotonic() - t0 < 5.0
    assert stubborn.proc.returncode == -signal.SIGKILL
    assert polite.proc.returncode == -signal.SIGTERM
    assert gone(stubborn.pid) and gone(polite.pid)


def test_a_child_of_a_demo_that_has_ended_ends_at_once() -> None:
    # a parent pid that is not its parent: the demo it was started for is gone
    env = {**os.environ, PARENT_ENV: str(os.getpid() + 1_000_000)}
    proc = subprocess.run(command_argv("simulate", "--port", "0", "--duration", "30"),
                          env=env, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 1 and "simulated MotionStar" not in proc.stdout


def test_serve_and_simulate_announce_listening_and_stopped(tmp_path: Path) -> None:
    with Processes(tmp_path) as procs:
        chassis = procs.start("chassis", command_argv(
            "simulate", "--port", "0", "--script", "still", "--announce"))
        ready = procs.wait_event(chassis, "listening", 30.0)
        assert ready["pid"] == chassis.pid and ready["port"] > 0
        server = procs.start("server", command_argv(
            "serve", "--tracker", f"tcp://127.0.0.1:{ready['port']}", "--listen",
            "127.0.0.1:0", "--light", "specular", "--log-json", "--announce"))
        listening = procs.wait_event(server, "listening", 60.0)
        assert listening["pid"] == server.pid and listening["url"].startswith("ws://127.0.0.1:")
        deadline = time.monotonic() + 30
        while not (server.figures or {}).get("frame_id", -1) > 5:
            assert time.monotonic() < deadline, "no frames from the chassis' samples"
            procs.next_event(server, 0.1)
        assert server.figures["light"] == "specular"
        assert procs.stop(server) == 0  # SIGTERM: a clean stop
        stopped = [e for e in server.take_events() if e["event"] == "stopped"]
        assert stopped and stopped[0]["frames"] > 5 and stopped[0]["samples"] > 5
        assert stopped[0]["seconds"] > 0


def test_serve_refuses_an_unknown_light_mode() -> None:
    proc = subprocess.run([sys.executable, "-m", "hypercave", "serve", "--light", "neon",
                           "--listen", "127.0.0.1:0"], capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 2 and "--light 'neon'" in proc.stderr, proc.stderr
