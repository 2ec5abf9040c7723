"""`hypercave map` end to end: JSON lines in through a real subprocess, one view line out each."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from server.mapping.jsonl import SampleFormatError, sample_from_line, sample_to_dict
from tests.server.mapping.paths import DT, LEFT, RIGHT, sample

KEYS = {"seq", "mode", "eye_4d", "frame4", "eye_distance", "scale", "slice_depth", "rotation3",
        "rejected"}


def run_map(lines, *args):
    proc = subprocess.run([sys.executable, "-m", "hypercave", "map", *args],
                          input="".join(line + "\n" for line in lines),
                          capture_output=True, text=True, timeout=60)
    return proc.returncode, [json.loads(x) for x in proc.stdout.splitlines()], proc.stderr


def line_at(seq, head, left=LEFT, right=RIGHT, buttons=0):
    return json.dumps(sample_to_dict(sample(seq * DT, head=head, left=left, right=right,
                                            seq=seq, buttons=buttons)))


def test_a_recorded_walk_replays_to_one_view_line_per_sample():
    radius = 0.5
    steps = 60
    end = math.pi * radius  # the antipode
    lines = [line_at(k, (end * k / steps, 1.6, 0.0)) for k in range(steps + 1)]
    rc, outs, err = run_map(lines, "--radius", str(radius))
    assert rc == 0 and len(outs) == steps + 1
    for k, out in enumerate(outs):
        assert set(out) == KEYS and out["seq"] == k and out["mode"] == "projection"
        f = np.array(out["frame4"])
        assert np.allclose(f @ f.T, np.eye(4), atol=1e-12)
        theta = (end * k / steps) / radius
        assert np.allclose(f[3], (math.sin(theta), 0, 0, math.cos(theta)), atol=1e-12)
        assert np.allclose(out["eye_4d"], out["eye_distance"] * f[3])
        assert out["rejected"] == 0
    assert np.allclose(outs[-1]["frame4"][3], (0, 0, 0, -1), atol=1e-12)
    assert np.allclose(outs[-1]["frame4"][0], (-1, 0, 0, 0), atol=1e-12)
    assert "61 samples, 0 malformed lines" in err


def test_home_mode_and_sensor_addresses_are_options():
    # head on address 7 and hands swapped onto 9 and 8, at the home point given
    obj = {"seq": 5, "t": 1.0, "lost": 0, "sensors": [
        {"address": 7, "position_m": [1.0, 1.0, 1.0], "quaternion_wxyz": [1, 0, 0, 0]},
        {"address": 9, "position_m": [-0.5, 1.2, 0.0], "quaternion_wxyz": [1, 0, 0, 0]},
        {"address": 8, "position_m": [0.5, 1.2, 0.0], "quaternion_wxyz": [1, 0, 0, 0]}]}
    rc, outs, _ = run_map([json.dumps(obj)], "--home", "1,1,1", "--mode", "slice",
                          "--head", "7", "--left", "9", "--right", "8")
    assert rc == 0
    (out,) = outs
    assert out["mode"] == "slice" and out["seq"] == 5
    assert np.allclose(out["frame4"], np.eye(4))  # the head is at home
    # 1 m apart: up the default ramp from 0 at 0.55 m to 2 at 1.2 m
    assert out["slice_depth"] == pytest.approx(2 * (1.0 - 0.55) / (1.2 - 0.55))
    assert np.allclose(np.array(out["rotation3"]) @ (1, 0, 0), (1, 0, 0))


def test_malformed_lines_are_reported_counted_and_skipped():
    good = line_at(1, (0.2, 1.6, 0.0))
    nan_head = line_at(3, (math.nan, 1.6, 0.0))  # valid JSON (NaN), a pose the mapper rejects
    lines = ["{not json", good, '{"seq": 2, "t": 0.1}', nan_head, '[1, 2]',
             '{"seq": 4, "t": 0.2, "sensors": [{"address": 2, "position_m": [0, 1],'
             ' "quaternion_wxyz": [1, 0, 0, 0]}]}']
    rc, outs, err = run_map(lines)
    assert rc == 0
    assert [o["seq"] for o in outs] == [1, 3]
    assert outs[1]["rejected"] == 1 and outs[1]["frame4"] == outs[0]["frame4"]
    messages = [x for x in err.splitlines() if "line" in x and "skipped" in x]
    assert len(messages) == 4
    assert "line 1: not JSON" in err and "line 3: missing field 'sensors'" in err
    assert "line 6: sensors[0].position_m must be a list of 3 numbers" in err
    assert "2 samples, 4 malformed lines, 1 rejected poses" in err


def test_bad_options_are_refused():
    proc = subprocess.run([sys.executable, "-m", "hypercave", "map", "--home", "1,2"],
                          input="", capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "x,y,z" in proc.stderr
    rc, _, err = run_map([], "--head", "3")
    assert rc == 2 and "three different addresses" in err


def test_sample_lines_round_trip():
    s = sample(1.5, head=(0.1, 1.6, -0.2), seq=42, buttons=3)
    back = sample_from_line(json.dumps(sample_to_dict(s)))
    assert back.sequence == 42 and back.receive_time == 1.5 and back.chassis_time == 1.5
    assert [p.address for p in back.sensors] == [2, 3, 4]
    assert np.array_equal(back.sensor(2).position_m, (0.1, 1.6, -0.2))
    assert back.sensor(4).buttons == 3 and back.sensor(3).buttons == 0
    with pytest.raises(SampleFormatError, match="seq must be an integer"):
        sample_from_line('{"seq": true, "t": 0, "sensors": []}')
