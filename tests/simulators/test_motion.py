"""Motion scripts: the walk goes beyond the antipode and closes its loop, hands gesture, orbit
faces the centre, noise is seeded and of the stated size, CSV playback interpolates."""

import math

import numpy as np
import pytest

from protocol.motionstar.frames import matrix_from_quat
from simulators.motion import (
    WALK_PERIOD_S,
    CsvPlayback,
    ScriptError,
    make_script,
)

T = np.arange(0.0, WALK_PERIOD_S, 1 / 80)


def forward(q):
    return matrix_from_quat(q) @ np.array([0.0, 0.0, -1.0])


def test_walk_goes_beyond_the_antipode_and_back_then_closes_a_loop():
    walk = make_script("walk")
    heads = np.array([walk.poses(t).positions_m[0] for t in T])
    start = heads[0]
    dist = np.linalg.norm(heads - start, axis=1)
    assert dist.max() >= 1.2 * math.pi * 0.95  # beyond pi*R for R = 0.95 m, with margin
    # The out-and-back leg is a straight line along -z.
    leg = heads[T < 8.0]
    assert np.allclose(leg[:, 0], start[0]) and np.allclose(leg[:, 1], start[1])
    assert np.allclose(walk.poses(8.0).positions_m[0], start, atol=1e-9)
    # Then a closed loop: away from the line, and back at the start at the period.
    loop = heads[T >= 8.0]
    assert np.abs(loop[:, 0]).max() > 1.5
    assert np.allclose(walk.poses(WALK_PERIOD_S).positions_m, walk.poses(0.0).positions_m)
    # Continuous: no step over 1/80 s is faster than a brisk walk (2.5 m/s).
    steps = np.linalg.norm(np.diff(heads, axis=0), axis=1)
    assert steps.max() < 2.5 / 80


def test_walk_hands_move_apart_and_together_and_turn():
    walk = make_script("walk")
    poses = [walk.poses(t) for t in T]
    spread = np.array([np.linalg.norm(p.positions_m[1] - p.positions_m[2]) for p in poses])
    assert spread.min() < 0.25 and spread.max() > 0.75
    # The right hand turns about the forearm: the angle between its orientations at two
    # times reaches well over 90 degrees.
    q = np.array([p.quaternions_wxyz[2] for p in poses])
    angles = 2 * np.degrees(np.arccos(np.clip(np.abs(q @ q[0]), 0, 1)))
    assert angles.max() > 90
    assert {int(p.buttons[2]) for p in poses} == {0, 1}


def test_orbit_faces_the_centre_at_constant_radius():
    orbit = make_script("orbit")
    for t in np.linspace(0, 20, 37):
        p = orbit.poses(t)
        head = p.positions_m[0]
        assert math.hypot(head[0], head[2]) == pytest.approx(1.2)
        f = forward(p.quaternions_wxyz[0])
        horizontal = np.array([-head[0], 0, -head[2]]) / 1.2
        # The head looks at the centre (pitched down by 8 degrees).
        assert f @ horizontal == pytest.approx(math.cos(math.radians(8)), abs=1e-9)


def test_still_does_not_move():
    still = make_script("still", sensors=4)
    a, b = still.poses(0.0), still.poses(123.4)
    assert a.positions_m.shape == (4, 3)
    assert np.array_equal(a.positions_m, b.positions_m)
    assert np.allclose(forward(a.quaternions_wxyz[0]), forward(b.quaternions_wxyz[0]))


def test_noise_is_seeded_and_has_the_stated_deviation():
    a = make_script("still", seed=7, noise_m=0.01, noise_deg=0.5)
    b = make_script("still", seed=7, noise_m=0.01, noise_deg=0.5)
    c = make_script("still", seed=8, noise_m=0.01)
    pa = np.array([a.poses(t).positions_m for t in range(2000)])
    pb = np.array([b.poses(t).positions_m for t in range(2000)])
    assert np.array_equal(pa, pb)
    assert not np.array_equal(pa[:10], np.array([c.poses(t).positions_m for t in range(10)]))
    clean = make_script("still").poses(0).positions_m
    err = pa - clean
    assert np.std(err) == pytest.approx(0.01, rel=0.05)
    assert abs(np.mean(err)) < 0.001


def test_csv_playback_interpolates_and_loops(tmp_path):
    f = tmp_path / "rec.csv"
    f.write_text("t,address,x,y,z,qw,qx,qy,qz,buttons\n"
                 "0,2,0,1.5,0,1,0,0,0,0\n1,2,1,1.5,-2,1,0,0,0,1\n2,2,0,1.5,0,1,0,0,0,0\n"
                 "0,3,0,1,0,1,0,0,0,0\n2,3,0,1,0,0,0,1,0,0\n")
    script = CsvPlayback(f)
    assert script.sensors == 2
    p = script.poses(0.5)
    assert np.allclose(p.positions_m[0], [0.5, 1.5, -1.0])
    assert int(script.poses(1.2).buttons[0]) == 1
    # Halfway between identity and 180 degrees about y: 90 degrees about y.
    q = script.poses(1.0).quaternions_wxyz[1]
    assert np.allclose(q, [math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
    assert np.allclose(script.poses(2.5).positions_m, script.poses(0.5).positions_m)


def test_script_errors_say_what_is_wrong(tmp_path):
    with pytest.raises(ScriptError, match="unknown motion script"):
        make_script("dance")
    bad = tmp_path / "bad.csv"
    bad.write_text("0,2,1,2\n")
    with pytest.raises(ScriptError, match="columns"):
        make_script(str(bad))
    with pytest.raises(ScriptError, match="cannot read"):
        make_script(str(tmp_path / "absent.csv"))
