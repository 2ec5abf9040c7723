"""Configuration files: the shipped ones load, and every kind of mistake names file, key, need."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from client.config import DESK_WALL, load_config
from client.errors import ConfigError
from tests.client.conftest import FLOOR, FRONT, LEFT, RIGHT

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_shipped_configurations_load():
    cave = load_config(DEPLOY / "cave-4wall.toml")
    assert set(cave.walls) == {"front", "left", "right", "floor"}
    for expected in (FRONT, LEFT, RIGHT, FLOOR):
        got = cave.walls[expected.name].wall
        for a, b in zip(got.corners(), expected.corners(), strict=True):
            np.testing.assert_allclose(a, b)
        assert got.width == pytest.approx(3.0) and got.height == pytest.approx(3.0)
        # Every wall's normal points into the room (toward its centre at y = 1.5).
        _, _, normal = got.basis()
        centre = (np.asarray(got.lower_right) + np.asarray(got.upper_left)) / 2
        assert normal @ (np.array([0, 1.5, 0]) - centre) > 0
    assert cave.walls["left"].monitor == 1 and cave.stereo == "quad-buffer"
    desk = load_config(DEPLOY / "desk.toml")
    assert desk.wall(None).wall.width == pytest.approx(0.6)
    assert desk.server.startswith("ws://")


def write(tmp_path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, needle", [
    ("[client]\nstereo = 'holo'\n", "[client] stereo: expected one of mono"),
    ("[client]\nsize = [640]\n", "[client] size: expected a list of 2 integers"),
    ("[client]\neye_separation = 'wide'\n", "[client] eye_separation: expected a number"),
    ("[client]\nserver = 'http://x'\n", "[client] server: expected a ws://HOST:PORT"),
    ("[client]\ncolour = 1\n", "[client] colour: unknown key"),
    ("[render]\nfloor_grid = 1\n", "[render] floor_grid: expected true or false"),
    ("[render]\nnear = 1.0\nfar = 0.5\n", "[render] far: expected a value above [render] near"),
    ("[walls.front]\nlower_left = [0, 0, 0]\nlower_right = [1, 0, 0]\n",
     "[walls.front] upper_left: missing"),
    ("[walls.front]\nlower_left = [0,0,0]\nlower_right = [1,0,0]\nupper_left = [1,1,0]\n",
     "[walls.front]: wall 'front': the lower and left edges must be perpendicular"),
    ("[walls.front]\nlower_left = [0,0,0]\nlower_right = [1,0,0]\nupper_left = [0,1,0]\n"
     "monitr = 1\n", "[walls.front] monitr: unknown key"),
    ("[client\n", "not valid TOML"),
])
def test_errors_name_file_key_and_expectation(tmp_path, text, needle):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(str(path))
    assert needle in str(err.value)


def test_missing_file_and_wall_choice(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "none.toml")
    cave = load_config(DEPLOY / "cave-4wall.toml")
    with pytest.raises(ConfigError, match="several walls"):
        cave.wall(None)
    with pytest.raises(ConfigError, match="no wall 'ceiling'"):
        cave.wall("ceiling")
    empty = load_config(write(tmp_path, ""))
    assert empty.wall(None).wall == DESK_WALL
