"""Every file in deploy/ parses and validates; a broken copy of each is refused, naming the key."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest

from client.config import load_config as load_client_config
from hypercave.cli import build_parser
from protocol.config import ConfigError
from server.config import load_config as load_server_config

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"
TOMLS = sorted(DEPLOY.glob("*.toml"))
SERVER_TABLES = {"server", "scene", "mapping", "tracker"}


def is_server_file(path: Path) -> bool:
    """Server files carry a [server] / [scene] / [mapping] / [tracker] table; viewers do not."""
    return bool(SERVER_TABLES & set(tomllib.loads(path.read_text())))


def test_deploy_has_every_installation() -> None:
    names = {p.name for p in TOMLS}
    assert {"desk.toml", "murata-screen.toml", "murata-server.toml", "cave-4wall.toml",
            "cave-4wall-passive.toml", "cave-server.toml"} <= names


@pytest.mark.parametrize("path", TOMLS, ids=lambda p: p.name)
def test_file_validates(path: Path) -> None:
    server = load_server_config(path)  # the server reads viewer files for their walls, too
    assert server.walls
    if is_server_file(path):
        assert server.tracker.startswith("tcp://")
        assert server.tracker_to_room, "a chassis needs its tracker-to-room calibration"
        # The range check of the mapping and the transform must put the transmitter at the
        # same place.
        assert list(server.mapping["transmitter_m"]) == server.tracker_to_room["translation_m"]
        return
    client = load_client_config(path)
    assert client.walls
    for name, settings in client.walls.items():
        wall = settings.wall
        # The server's copy of the walls is the same room.
        assert list(wall.lower_left) == server.walls[name]["lower_left"]


def test_server_files_describe_the_viewers_walls() -> None:
    pairs = [("murata-server.toml", "murata-screen.toml"), ("cave-server.toml", "cave-4wall.toml"),
             ("cave-server.toml", "cave-4wall-passive.toml")]
    for server_name, viewer_name in pairs:
        server = load_server_config(DEPLOY / server_name)
        viewer = load_client_config(DEPLOY / viewer_name)
        assert set(server.walls) == set(viewer.walls), (server_name, viewer_name)
        for name, settings in viewer.walls.items():
            for key in ("lower_left", "lower_right", "upper_left"):
                assert list(getattr(settings.wall, key)) == server.walls[name][key]


def _broken_copies(path: Path) -> list[tuple[str, str, str]]:
    """(description, broken text, the key the error must name) for one file."""
    text = path.read_text()
    out = []
    # A corner that is not three numbers.
    m = re.search(r"^lower_left = .*$", text, re.M)
    assert m, path
    out.append(("corner", text[:m.start()] + 'lower_left = [1.0, "two"]' + text[m.end():],
                "lower_left"))
    # A key nobody knows.
    table = "[server]" if "[server]" in text else "[render]"
    out.append(("unknown key", text.replace(table, f"{table}\nbrightnes = 3", 1), "brightnes"))
    # Not TOML at all.
    out.append(("syntax", text + "\n[walls.front\n", "TOML"))
    if "[tracker]" in text:
        out.append(("tracker rotation", re.sub(r"^rotation = .*$",
                                               "rotation = [[1.0, 0.0], [0.0, 1.0]]", text,
                                               flags=re.M), "rotation"))
        out.append(("sensor address", re.sub(r"^head = 2", 'head = "two"', text, flags=re.M),
                    "head"))
        out.append(("listen", re.sub(r'^listen = .*$', 'listen = "0.0.0.0:http"', text,
                                     flags=re.M), "listen"))
    else:
        out.append(("stereo", re.sub(r'^stereo = .*$', 'stereo = "holographic"', text, count=1,
                                     flags=re.M), "stereo"))
    return out


@pytest.mark.parametrize("path", TOMLS, ids=lambda p: p.name)
def test_broken_copy_is_refused(path: Path, tmp_path: Path) -> None:
    loader = load_server_config if is_server_file(path) else load_client_config
    for what, text, key in _broken_copies(path):
        broken = tmp_path / f"broken-{what.replace(' ', '-')}-{path.name}"
        broken.write_text(text)
        with pytest.raises(ConfigError) as info:
            loader(broken)
        message = str(info.value)
        assert str(broken) in message, (what, message)
        assert key in message, (what, message)


def _unit_commands(path: Path) -> list[list[str]]:
    commands = []
    for line in path.read_text().splitlines():
        if line.startswith("ExecStart="):
            argv = shlex.split(line.removeprefix("ExecStart="))
            commands.append(argv)
    return commands


def test_systemd_units_run_valid_commands() -> None:
    units = sorted((DEPLOY / "systemd").glob("*.service"))
    assert {u.name for u in units} >= {"hypercave-server.service", "hypercave-view@.service"}
    env = dict(line.split("=", 1) for line in (DEPLOY / "systemd" / "view-front-left.env")
               .read_text().splitlines() if line and not line.startswith("#"))
    env["HYPERCAVE_CONFIG"] = str(DEPLOY / "cave-4wall-passive.toml")
    parser = build_parser()
    for unit in units:
        text = unit.read_text()
        assert "[Service]" in text and "[Install]" in text, unit
        for argv in _unit_commands(unit):
            assert argv[0].endswith("/hypercave"), argv
            args = [re.sub(r"\$\{(\w+)\}", lambda m: env[m.group(1)], a)
                    .replace("%i", "front-left").replace("%H", "node1") for a in argv[1:]]
            ns = parser.parse_args(args)  # exits (SystemExit) on an option that does not exist
            if ns.command == "view":
                config = load_client_config(ns.config)
                assert ns.wall in config.walls


def test_chassis_calibration_reaches_the_tracker_client(monkeypatch) -> None:
    from server.app import ServerApp
    from server.tokens import new_token

    # The shipped file reads its token from /etc/hypercave/control-token; the environment's
    # token is the operator's other way to give it.
    monkeypatch.setenv("HYPERCAVE_CONTROL_TOKEN", new_token())
    cfg = load_server_config(DEPLOY / "cave-server.toml")
    cfg.tracker = "tcp://127.0.0.1:9"  # never connected: the app is only constructed
    app = ServerApp(cfg)
    transform = app.source.transform
    # The transmitter origin lands where [tracker] translation_m says; 10 inches along the
    # transmitter's x (Ascension: forward) is 0.254 m toward the front wall (-z).
    assert np.allclose(transform.position_to_room(np.zeros(3)), [0.0, 2.4, -1.2])
    assert np.allclose(transform.position_to_room(np.array([10.0, 0.0, 0.0])),
                       [0.0, 2.4, -1.2 - 0.254])


def test_slice_normal_cuts_the_tesseract_along_the_diagonal(tmp_path: Path) -> None:
    from server.app import ServerApp

    path = tmp_path / "diagonal.toml"
    path.write_text('[scene]\nobject = "tesseract"\nmode = "slice"\n'
                    'slice_normal = [1, 1, 1, 1]\n')
    app = ServerApp(load_server_config(path))
    out = app.mapper.output()  # home: the identity view, depth 0
    app.scene.update(out)  # the server's scene builds on its builder thread
    assert app.scene.wait_for_builds(timeout=60)
    app.scene.update(out)
    solid = app.scene.geometry["solid"]
    frame = np.asarray(out.view.frame)
    world = solid.vertices @ frame[:3] + float(out.view.slice_depth) * frame[3]
    points = world @ np.asarray(out.object_rotation)  # back in the tesseract's own axes
    # The cut at depth 0 perpendicular to (1, 1, 1, 1) is the regular octahedron whose six
    # vertices are the tesseract's vertices with two +1 and two -1 coordinates.
    assert np.allclose(points.sum(axis=1), 0.0, atol=1e-9)
    assert np.all(np.abs(points) <= 1.0 + 1e-9)
    radii = np.linalg.norm(points, axis=1)
    assert np.isclose(radii.max(), 2.0)
    corners = points[np.isclose(radii, 2.0)]
    assert len(np.unique(np.round(corners, 9), axis=0)) == 6


def test_bad_slice_normal_and_tracker_table_are_refused(tmp_path: Path) -> None:
    for text, key in (('[scene]\nslice_normal = [0, 0, 0, 0]\n', "slice_normal"),
                      ('[scene]\nslice_normal = [1, 1, 1]\n', "slice_normal"),
                      ('[tracker]\nmetres_per_unit = -1.0\n', "metres_per_unit"),
                      ('[tracker]\nrotaton = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n', "rotaton"),
                      ('[mapping.slice_depth]\nat_low = 1.0\n', "neutral"),
                      ('[mapping.slice_depth]\nat_low = -1\nneutral = 0\nat_high = 1\n'
                       'low_m = 0.9\n', "slice_depth")):
        path = tmp_path / "bad.toml"
        path.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_server_config(path)
        assert str(path) in str(info.value) and key in str(info.value), str(info.value)


def test_both_ends_read_the_walls_table_alike(tmp_path: Path) -> None:
    # one declaration of [walls.NAME]: the server and the viewer refuse a mistake in one words
    for text, message in (
        ("[walls.front]\nlower_left = [0, 0]\n",
         "[walls.front] lower_left: expected a list of 3 numbers, got [0, 0]"),
        ("[walls.front]\nlower_left = [0, 0, 0]\nlower_right = [1, 0, 0]\n",
         "[walls.front] upper_left: missing; expected a list of 3 numbers"),
        ("walls = 3\n", "[walls]: expected a table, got 3"),
        ("[walls.front]\nlower_left = [0, 0, 0]\nlower_right = [1, 0, 0]\n"
         "upper_left = [0, 1, 0]\nsterio = 'mono'\n", "[walls.front] sterio: unknown key"),
    ):
        path = tmp_path / "walls.toml"
        path.write_text(text)
        for loader in (load_server_config, load_client_config):
            with pytest.raises(ConfigError) as info:
                loader(path)
            assert str(info.value).startswith(f"{path} {message}"), str(info.value)
