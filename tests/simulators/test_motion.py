"""Motion scripts: the walk goes beyond the antipode and closes its loop, hands gesture, orbit
faces the centre, noise is seeded and of the stated size, CSV playback interpolates."""

import math

import numpy as np
import pytest

from protocol.motionstar.frames import matrix_from_quat
from simulators.motion import (
    WALK_PERIOD_S,
    CsvPlayback,
    Floor,
    ScriptError,
    make_script,
)

T = np.arange(0.0, WALK_PERIOD_S, 1 / 80)


def forward(q):
    return matrix_from_quat(q) @ np.array([0.0, 0.0, -1.0])


def test_walk_reaches_the_farthest_corner_and_back_then_closes_a_loop():
    floor = Floor()  # a 3 m CAVE less the body's margin, home at the centre
    walk = make_script("walk", floor=floor)
    heads = np.array([walk.poses(t).positions_m[0] for t in T])
    start = heads[0]
    assert start == pytest.approx(floor.home)
    dist = np.linalg.norm(heads - start, axis=1)
    assert dist.max() == pytest.approx(math.hypot(1.25, 1.25))  # pi R for the room's R
    # The out-and-back leg is a straight line at eye height.
    leg = heads[T < 8.0]
    assert np.allclose(leg[:, 1], start[1])
    along = (walk.far - start[[0, 2]]) / np.linalg.norm(walk.far - start[[0, 2]])
    off = leg[:, [0, 2]] - start[[0, 2]]
    assert np.allclose(off[:, 0] * along[1] - off[:, 1] * along[0], 0)
    assert np.allclose(walk.poses(8.0).positions_m[0], start, atol=1e-9)
    # Then a closed loop: away from the line, and back at the start at the period.
    loop = heads[T >= 8.0]
    assert np.linalg.norm(loop - start, axis=1).max() > 1.2  # the floor's half-width
    assert np.allclose(walk.poses(WALK_PERIOD_S).positions_m, walk.poses(0.0).positions_m)
    # Continuous: no step over 1/80 s is faster than a brisk walk (2.5 m/s).
    steps = np.linalg.norm(np.diff(heads, axis=0), axis=1)
    assert steps.max() < 2.5 / 80


@pytest.mark.parametrize("name", ["walk", "orbit", "seated", "still"])
@pytest.mark.parametrize("floor", [
    Floor(),
    Floor(x=(-1.25, 1.25), z=(-1.25, 1.25), keep_out_x=(-0.7, 0.7), keep_out_z=(-1.6, -0.2)),
    Floor(x=(-1.0, 1.0), z=(-0.55, 1.2), home=(0.0, 1.6, 0.3)),
    Floor(x=(-0.3, 0.3), z=(-0.3, 0.3), home=(0.0, 1.17, 0.0), seated=True),
], ids=["cave", "cave-with-object", "screen", "desk"])
def test_every_script_keeps_the_eyes_on_the_floor(name, floor):
    script = make_script(name, floor=floor)
    heads = np.array([script.poses(t).positions_m[0] for t in np.arange(0.0, 20.0, 1 / 40)])
    assert np.all(heads[:, 0] >= floor.x[0] - 1e-9) and np.all(heads[:, 0] <= floor.x[1] + 1e-9)
    assert np.all(heads[:, 2] >= floor.z[0] - 1e-9) and np.all(heads[:, 2] <= floor.z[1] + 1e-9)
    assert all(floor.contains(h[0], h[2]) for h in heads)  # and out of the object's box


def test_seated_sways_within_reach_and_the_hands_work():
    floor = Floor(x=(-0.3, 0.3), z=(-0.3, 0.3), home=(0.0, 1.17, 0.0), seated=True)
    seated = make_script("seated", floor=floor)
    poses = [seated.poses(t) for t in T]
    heads = np.array([p.positions_m[0] for p in poses])
    off = heads - np.array(floor.home)
    assert np.abs(off).max() <= 0.3 and np.abs(off[:, 0]).max() > 0.15  # a real lean
    spread = np.array([np.linalg.norm(p.positions_m[1] - p.positions_m[2]) for p in poses])
    assert spread.max() - spread.min() > 0.5
    assert {int(p.buttons[2]) for p in poses} == {0, 1}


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
