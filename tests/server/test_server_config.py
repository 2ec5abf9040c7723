"""Server configuration: files (the client's deploy files too), errors that name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from server.config import ConfigError, ServerConfig, load_config, parse_listen
from server.scene_config import SCREEN_LIGHT

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_defaults_are_the_desk_monitor_on_loopback():
    cfg = ServerConfig()
    assert cfg.listen_host_port() == ("127.0.0.1", 8765)
    name, width, height, ppm = cfg.largest_wall()
    assert (name, width, height) == ("desk", pytest.approx(0.6), pytest.approx(0.34))
    assert ppm == pytest.approx(max(1280 / 0.6, 720 / 0.34))
    staging = cfg.staging()
    assert staging.kind == "desk"
    assert staging.object_center_m == pytest.approx((0.0, 1.17, -0.6))  # the screen's middle
    assert 2 * staging.object_radius_m < 0.34  # inside the screen's height
    assert staging.home_m == pytest.approx((0.0, 1.17, 0.0))  # seated in front of it
    assert set(cfg.room()["walls"]) == {"desk"}


@pytest.mark.parametrize(("text", "expected"), [
    ("127.0.0.1:8765", ("127.0.0.1", 8765)),
    ("0.0.0.0:9000", ("0.0.0.0", 9000)),
    (":0", ("127.0.0.1", 0)),
    ("8765", ("127.0.0.1", 8765)),
    ("[::1]:8765", ("::1", 8765)),
])
def test_listen_addresses(text, expected):
    assert parse_listen(text) == expected


@pytest.mark.parametrize("text", ["localhost", "1.2.3.4:x", "1.2.3.4:70000", "a:b:c"])
def test_bad_listen_addresses(text):
    with pytest.raises(ConfigError):
        parse_listen(text)


def test_the_clients_cave_file_gives_four_walls_and_a_room_centre():
    cfg = load_config(DEPLOY / "cave-4wall.toml")
    assert set(cfg.walls) == {"front", "left", "right", "floor"}
    _, width, height, ppm = cfg.largest_wall()
    assert (width, height) == (pytest.approx(3.0), pytest.approx(3.0))
    assert ppm == pytest.approx(1920 / 3.0)  # [client] size is every wall's default
    staging = cfg.staging()
    assert staging.kind == "cave"
    # the farthest walk inside the walls, less the body's margin, reaches the antipode
    assert 3.14159 * staging.radius_m == pytest.approx(2**0.5 * 1.25, rel=1e-6)
    assert staging.object_center_m[2] < staging.home_m[2]  # in front, toward the front wall


def test_a_server_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("""
[server]
listen = "0.0.0.0:9001"
tracker = "tcp://10.0.0.5:6000"
sync = true
control_token = "abc-0123456789-xyz"
[scene]
object = "3-sphere"
mode = "slice"
positions = "float16"
max_error_px = 1.0
center_m = [0, 1.5, 0]
[mapping]
radius_m = 1.2
home_m = [0, 1.7, 0]
[walls.front]
lower_left = [-1.5, 0.0, -1.5]
lower_right = [1.5, 0.0, -1.5]
upper_left = [-1.5, 3.0, -1.5]
size = [1400, 1050]
""")
    cfg = load_config(path)
    assert (cfg.listen, cfg.tracker, cfg.sync, cfg.control_token) == (
        "0.0.0.0:9001", "tcp://10.0.0.5:6000", True, "abc-0123456789-xyz")
    assert (cfg.object_name, cfg.mode, cfg.positions_dtype, cfg.max_error_px) == (
        "3-sphere", "slice", "float16", 1.0)
    assert cfg.mapping == {"radius_m": 1.2, "home_m": (0.0, 1.7, 0.0)}
    assert cfg.largest_wall()[3] == pytest.approx(1400 / 3.0)
    staging = cfg.staging()  # the file's values win over the walls'
    assert (staging.object_center_m, staging.home_m, staging.radius_m) == (
        (0, 1.5, 0), (0, 1.7, 0), 1.2)


@pytest.mark.parametrize(("body", "needle"), [
    ("[server]\nlisten = 5\n", "listen"),
    ("[server]\nsync = 1\n", "sync"),
    ("[server]\nbogus = 1\n", "bogus"),
    ("[scene]\nmode = 'sideways'\n", "mode"),
    ("[scene]\nmax_error_px = -1\n", "max_error_px"),
    ("[walls.w]\nlower_left = [0, 0, 0]\n", "lower_right"),
    ("[walls.w]\nlower_left = [0,0,0]\nlower_right = [0,0,0]\nupper_left = [0,1,0]\n",
     "zero-length"),
    ("[mapping]\nradius_m = 'big'\n", "radius_m"),
    ("[light]\ndirection = [0, 0, 0, 0]\n", "direction"),
    ("[light]\nframe = 'camera'\n", "frame"),
    ("[light]\nshininess = -2\n", "shininess"),
    ("[light]\nposition = [1, 2]\n", "position"),
    ("[light]\ncolour = 'red'\n", "colour"),
    ("not toml at all [", "TOML"),
])
def test_bad_files_name_the_key(tmp_path, body, needle):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert needle in str(exc.value) and str(path) in str(exc.value)


def test_hands_and_buttons_of_the_mapping_table_reach_the_mapper(tmp_path):
    from server.app import mapping_config

    path = tmp_path / "hands.toml"
    path.write_text('[mapping]\nprojection_hands = "scale"\nmode_button_sensor = "left"\n'
                    'mode_button_mask = 0x04\nfreeze_button_sensor = 5\n'
                    'freeze_button_mask = 0\n[mapping.scale]\nat_low = 0.5\nneutral = 1.0\n'
                    'at_high = 2.0\n')
    mapping = mapping_config(load_config(path))
    assert mapping.projection_hands == "scale"
    assert (mapping.mode_button_sensor, mapping.mode_button_mask) == ("left", 4)
    assert (mapping.freeze_button_sensor, mapping.freeze_button_mask) == (5, 0)
    assert mapping.scale.at_high == 2.0
    # hypercave map --hands spells it eye-distance: the file takes it too
    path.write_text('[mapping]\nprojection_hands = "eye-distance"\n')
    assert mapping_config(load_config(path)).projection_hands == "eye_distance"
    default = mapping_config(ServerConfig())
    assert (default.projection_hands, default.mode_button_sensor,
            default.freeze_button_sensor) == ("eye_distance", "right", "right")


@pytest.mark.parametrize("body", [
    "projection_hands = 'bigger'", "projection_hands = 1", "mode_button_sensor = 'wand'",
    "mode_button_sensor = -1", "freeze_button_sensor = true", "mode_button_mask = -1",
    "freeze_button_mask = 0x10000", "mode_button_mask = 1.5",
])
def test_bad_hands_and_buttons_name_the_key(tmp_path, body):
    path = tmp_path / "bad.toml"
    path.write_text(f"[mapping]\n{body}\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    key = body.split(" =")[0]
    assert f"{path} [mapping] {key}" in str(exc.value)


def test_the_server_files_commented_mapping_keys_load_as_they_read(tmp_path):
    # the deploy files show the hands and buttons keys commented out: uncommented they load
    for name in ("cave-server.toml", "murata-server.toml"):
        text = (DEPLOY / name).read_text()
        keys = ("projection_hands", "mode_button_sensor", "mode_button_mask",
                "freeze_button_sensor", "freeze_button_mask")
        for key in keys:
            assert f"\n# {key} = " in text, (name, key)
            text = text.replace(f"\n# {key} = ", f"\n{key} = ")
        path = tmp_path / name
        path.write_text(text)
        cfg = load_config(path)
        assert {k: cfg.mapping[k] for k in keys} == {
            "projection_hands": "eye_distance", "mode_button_sensor": "right",
            "mode_button_mask": 1, "freeze_button_sensor": "right", "freeze_button_mask": 2}


def test_a_light_table_reaches_the_scene(tmp_path):
    from server.app import scene_config

    path = tmp_path / "light.toml"
    path.write_text("[light]\ndirection = [0, 0, 1, 1]\nframe = 'world'\nspecular = 0.5\n"
                    "shininess = 8\ntwo_sided = true\n")
    scene = scene_config(load_config(path))
    assert scene.light_frame == "world"
    assert scene.light.specular == 0.5 and scene.light.shininess == 8 and scene.light.two_sided
    assert scene.light.light_dir == (0.0, 0.0, 1.0, 1.0) and scene.light.mode == "4d"
    plain = tmp_path / "plain.toml"
    plain.write_text("[scene]\nobject = '3-sphere'\n")
    default = scene_config(load_config(plain))
    assert default.light_frame == "view" and default.light == SCREEN_LIGHT


def test_missing_file():
    with pytest.raises(ConfigError, match="cannot read"):
        load_config("/nonexistent/hypercave.toml")
