"""`hypercave track --json`, `simulate` and `demo` as an operator runs them."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hypercave.cli import main

CAVE = Path(__file__).resolve().parents[3] / "deploy" / "cave-4wall.toml"


def test_track_json_against_a_simulate_process(capsys, tmp_path):
    sim = subprocess.Popen([sys.executable, "-m", "hypercave", "simulate", "--port", "0",
                            "--duration", "6", "--script", "orbit",
                            "--config", str(CAVE)],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = sim.stdout.readline()
        addr = line.split(" on ", 1)[1].split(":", 2)
        hostport = f"{addr[0]}:{addr[1].split()[0]}"
        rec = tmp_path / "rec.csv"
        from server.config import load_config
        from simulators.motion import make_script

        floor = load_config(CAVE).staging().floor()
        orbit_radius = make_script("orbit", floor=floor).radius_m
        assert main(["track", "--connect", hostport, "--count", "5", "--json",
                     "--csv", str(rec)]) == 0
        rows = [json.loads(r) for r in capsys.readouterr().out.splitlines()]
        assert len(rows) == 5
        for r in rows:
            assert set(r) == {"seq", "t", "lost", "sensors"}
            assert abs(r["t"] - time.time()) < 30
            assert [s["address"] for s in r["sensors"]] == [2, 3, 4]
            head = r["sensors"][0]
            assert set(head) == {"address", "position_m", "quaternion_wxyz", "buttons"}
            x, y, z = head["position_m"]
            # round the CAVE's home, as far out as the floor allows outside the object's box
            assert abs((x * x + z * z) ** 0.5 - orbit_radius) < 1e-3 and abs(y - 1.6) < 1e-3
        assert [r["seq"] for r in rows] == list(range(rows[0]["seq"], rows[0]["seq"] + 5))
        # The recording plays back as a motion script (simulate --script FILE).
        played = make_script(str(rec)).poses(0.0)
        assert played.positions_m.shape == (3, 3)
        assert np.allclose(played.positions_m[0], rows[0]["sensors"][0]["position_m"], atol=1e-5)
    finally:
        sim.kill()
        sim.wait()


def test_track_refused_tells_the_operator(capsys):
    assert main(["track", "--connect", "127.0.0.1:1", "--count", "1"]) == 1
    err = capsys.readouterr().err
    assert "refused" in err and "running" in err


def test_simulate_rejects_a_bad_fault_spec(capsys):
    assert main(["simulate", "--port", "0", "--faults", "explode@1"]) == 2
    assert "cannot read fault" in capsys.readouterr().err


def test_demo_runs_headless_for_a_duration(capsys):
    assert main(["demo", "--duration", "1.0", "--headless"]) == 0
    out = capsys.readouterr().out
    assert "demo:" in out and "head" in out and "Hz" in out
