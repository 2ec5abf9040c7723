"""Security as an attacker on the render network tries it: file objects out of the data folder,
placeholder and short tokens, tokens in logs, a control flood; on real sockets, against the
whole server, with a screen watching that must not notice."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed

from hypercave.cli import main as cli_main
from protocol.display import Control, ErrorCode, Session
from server import datafiles
from server.app import ServerApp
from server.broadcast import BroadcastConfig, Broadcaster, ClientState
from server.config import TOKEN_ENV, ConfigError, ServerConfig, load_config
from server.fourd.readers import MeshFileError, read_file_bytes
from server.tokens import MIN_TOKEN_LENGTH, new_token, token_problem
from tests.display_probe import DisplayProbe
from tests.server.fourd.test_readers import stella_simplex

SECRET = "TOP-SECRET-FILE-CONTENT"


def _data_folder(tmp_path: Path) -> tuple[Path, Path]:
    """A data folder with one good object and every trap an attacker would try, and a file
    outside it that must never be read."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.off").write_text(f"{SECRET}\n")
    data = tmp_path / "data"
    (data / "sub").mkdir(parents=True)
    (data / "simplex.off").write_text(stella_simplex())
    (data / "sub" / "simplex2.off").write_text(stella_simplex())
    (data / "broken.off").write_text(f"{SECRET} 1 2 3\n")
    (data / "link-out.off").symlink_to(outside / "secret.off")
    (data / "zero.off").symlink_to("/dev/zero")
    os.mkfifo(data / "fifo.off")
    with (data / "sparse.off").open("wb") as f:
        f.truncate(1 << 30)  # 1 GB that occupies no disk
    return data, outside


async def _ask(panel: DisplayProbe, name: str) -> object:
    """Send `object: name` and return the one error that answers it."""
    before = len(panel.state.errors)
    await panel.send(Control(object=name))
    assert await panel.wait_for(lambda s: len(s.errors) > before, 10), name
    return panel.state.errors[before]


async def test_file_objects_only_from_the_data_folder(tmp_path, caplog, rec):
    data, outside = _data_folder(tmp_path)
    refused = {
        "file:../outside/secret.off": "without '..'",
        "file:../../../../etc/hostname": "without '..'",
        "file:/etc/passwd": "without '..'",
        "file:/etc/hostname": "without '..'",
        "file:/dev/zero": "without '..'",
        "file:link-out.off": "no such file",
        "file:zero.off": "no such file",
        "file:fifo.off": "not a regular file",
        "file:sub": "not a regular file",
        "file:sparse.off": "larger than the limit",
        "file:missing.off": "no such file",
    }
    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0", data_dir=str(data),
                       max_file_bytes=1 << 20, status_interval_s=0.2)
    caplog.set_level(logging.INFO)
    async with ServerApp(cfg) as app:
        async with DisplayProbe(app.url, "wall") as screen, \
                DisplayProbe(app.url, "panel", role="control") as panel:
            assert await screen.wait_for(lambda s: len(s.frame_ids) > 5)
            t0, frames0 = time.monotonic(), len(screen.state.frame_ids)
            answers = {name: await _ask(panel, name) for name in refused}
            await asyncio.sleep(1.0)  # the log takes ten refusals a second, then counts them
            answers["file:broken.off"] = await _ask(panel, "file:broken.off")
            answers["pentachoron"] = await _ask(panel, "pentachoron")
            elapsed = time.monotonic() - t0
            during = len(screen.state.frame_ids) - frames0
            # Nothing was read from a refused file and the server kept its object.
            assert app.counters.objects_refused == len(answers)
            assert app.counters.files_loaded == 0
            await panel.send(Control(object="file:sub/simplex2.off"))
            assert await screen.wait_for(lambda s: any(
                m.name.startswith("simplex2.off") for m in s.meshes.values()), 20)
            assert app.counters.files_loaded == 1 and not screen.state.errors
    for name, want in refused.items():
        error = answers[name]
        assert error.code == ErrorCode.OBJECT_REFUSED, (name, error)
        assert name in error.message and want in error.message, (name, error.message)
    assert answers["file:broken.off"].code == ErrorCode.OBJECT_UNREADABLE
    assert answers["pentachoron"].code == ErrorCode.UNKNOWN_OBJECT
    hostname = Path("/etc/hostname").read_text().strip() if Path("/etc/hostname").exists() \
        else socket.gethostname()
    for name, error in answers.items():
        # Nothing of the file system: no folder of the server, no byte of any file.
        for leak in (str(tmp_path), SECRET, hostname, "Errno", "outside/"):
            if leak not in name:
                assert leak not in error.message, (leak, error.message)
    logged = "\n".join(r.getMessage() for r in caplog.records)
    assert SECRET not in logged  # not even the operator's log quotes a client's file
    assert "broken.off:1: expected an OFF header" in logged
    assert "1 more refused since, not logged" in logged
    # The screen never stopped: frames kept coming while the attacker asked.
    assert during >= 0.5 * elapsed * 80.0 * 0.5, (during, elapsed)
    rec("security", "file objects a control client names (.., absolute, symlink out, /dev/zero, "
        "a FIFO, a folder, a 1 GB sparse file, missing, not OFF, unknown)", len(answers),
        f"each one `error` ({ErrorCode.OBJECT_REFUSED}, {ErrorCode.OBJECT_UNREADABLE}, "
        f"{ErrorCode.UNKNOWN_OBJECT}) naming only the name sent; no byte read from outside the "
        f"data folder, no path or content in any reply, none quoted in the log; the screen got "
        f"{during} frames in those {elapsed:.2f} s; a file inside the folder then shown",
        refused=len(answers), screen_frames=during, seconds=round(elapsed, 3))


async def test_no_data_folder_no_file_objects_but_the_operators_own(tmp_path, rec):
    path = tmp_path / "own.off"
    path.write_text(stella_simplex())
    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0", object_name=f"file:{path}")
    async with ServerApp(cfg) as app:
        async with DisplayProbe(app.url, "wall") as screen, \
                DisplayProbe(app.url, "panel", role="control") as panel:
            assert await screen.wait_for(lambda s: any(
                m.name.startswith("own.off") for m in s.meshes.values()), 20)
            assert screen.state.welcome.scene == "file:own.off"  # no server path in it
            error = await _ask(panel, "file:other.off")
            assert error.code == ErrorCode.OBJECT_REFUSED
            assert "takes no file objects from clients" in error.message
            assert str(tmp_path) not in error.message
            # The operator's own object, by the name welcome gave it, stays showable.
            await panel.send(Control(object="tesseract"))
            await asyncio.sleep(0.3)
            assert app.mapper.object_name == "tesseract"
            await panel.send(Control(object="file:own.off"))
            await asyncio.sleep(0.3)
            assert app.mapper.object_name == f"file:{path}"
            assert app.counters.objects_refused == 1
            assert app.read_figures().object_name == "file:own.off"
    rec("security", "file objects with no data folder configured", 1,
        "refused (object_refused, no read); the operator's own --scene file:PATH shown")


async def test_a_stop_does_not_wait_for_a_file_being_read(tmp_path, monkeypatch, rec):
    data, _ = _data_folder(tmp_path)
    started, release = threading.Event(), threading.Event()
    real_load = datafiles.DataFolder.load

    def endless(self, name):  # a parse that would take minutes
        started.set()
        release.wait(60)
        return real_load(self, name)

    monkeypatch.setattr(datafiles.DataFolder, "load", endless)
    app = ServerApp(ServerConfig(tracker="sim", listen="127.0.0.1:0", data_dir=str(data)))
    await app.start()
    async with DisplayProbe(app.url, "panel", role="control") as panel:
        await panel.send(Control(object="simplex.off"))  # no prefix: refused as unknown
        await panel.send(Control(object="file:simplex.off"))
        assert await asyncio.to_thread(started.wait, 10)
        await panel.send(Control(object="file:sub/simplex2.off"))  # one read at a time
        assert await panel.wait_for(lambda s: len(s.errors) == 2)
        assert "another file is being read" in panel.state.errors[1].message
    t0 = time.monotonic()
    await asyncio.wait_for(app.stop(), 5.0)
    took = time.monotonic() - t0
    assert any(t.name == "hypercave-file" and t.daemon for t in threading.enumerate())
    release.set()
    rec("security", "server stopped while a client's file is being read", 1,
        f"stopped in {took:.2f} s without waiting for the read (a daemon thread)",
        stop_s=round(took, 3))


def test_read_file_bytes_refuses_what_never_ends(tmp_path):
    with pytest.raises(MeshFileError, match="not a regular file"):
        read_file_bytes("/dev/zero")
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(MeshFileError, match="not a regular file"):
        read_file_bytes(tmp_path / "fifo")  # opened without blocking for a writer
    big = tmp_path / "big.off"
    big.write_bytes(b"x" * 2000)
    with pytest.raises(MeshFileError, match="over the limit of 1000"):
        read_file_bytes(big, 1000)
    assert read_file_bytes(big, 2000) == b"x" * 2000
    other = tmp_path / "other.off"
    other.write_bytes(b"y")
    with pytest.raises(MeshFileError, match="changed while"):
        read_file_bytes(big, 2000, expect=os.stat(other))


@pytest.mark.parametrize("token, why", [
    ("change-me", "placeholder"), ("CHANGE ME", "placeholder"), ("", "empty"),
    ("   ", "empty"), ("short-token", "shorter than 16"), ("changeme-please-now", "placeholder"),
])
def test_bad_tokens_refused_at_start_in_one_line(tmp_path, capsys, token, why):
    path = tmp_path / "s.toml"
    path.write_text(f'[server]\ncontrol_token = "{token}"\n')
    with pytest.raises(ConfigError, match=why) as err:
        load_config(path)
    assert "--new-token" in str(err.value)
    if token.strip():
        assert token not in str(err.value)
    assert cli_main(["serve", "--config", str(path)]) == 2
    out = capsys.readouterr()
    assert len(out.err.strip().splitlines()) == 1 and "--new-token" in out.err
    if token.strip():
        assert token not in out.err
    assert cli_main(["serve", "--control-token", token or " ", "--listen", "127.0.0.1:0"]) == 2
    assert "--new-token" in capsys.readouterr().err


def test_token_file_and_environment(tmp_path, monkeypatch, capsys, rec):
    assert cli_main(["serve", "--new-token"]) == 0
    made = capsys.readouterr().out.strip()
    assert len(made) >= 40 and token_problem(made) is None and made != new_token()
    token_file = tmp_path / "control-token"
    token_file.write_text(made + "\n")
    path = tmp_path / "s.toml"
    path.write_text('[server]\nlisten = "0.0.0.0:0"\ncontrol_token_file = "control-token"\n')
    cfg = load_config(path)
    cfg.secure()
    assert cfg.control_token == made
    token_file.write_text("change-me\n")
    with pytest.raises(ConfigError, match="placeholder") as err:
        load_config(path).secure()
    assert str(token_file) in str(err.value) and "change-me" not in str(err.value)
    token_file.unlink()
    with pytest.raises(ConfigError, match="cannot read .*--new-token"):
        load_config(path).secure()
    monkeypatch.setenv(TOKEN_ENV, "x" * (MIN_TOKEN_LENGTH - 1))
    with pytest.raises(ConfigError, match=rf"\${TOKEN_ENV} is shorter"):
        load_config(path).secure()
    monkeypatch.setenv(TOKEN_ENV, made)
    cfg = load_config(path)
    cfg.secure()
    assert cfg.control_token == made
    rec("security", "placeholder, empty, short tokens (file, token file, environment, option)",
        9, "refused at start with one line naming where it came from and `hypercave serve "
        "--new-token`; never quoting the token")


def test_listening_beyond_loopback_needs_a_token_or_a_trusted_network(capsys):
    for listen in ("0.0.0.0:0", "[::]:0", "192.0.2.7:0"):
        with pytest.raises(ConfigError, match=r"beyond loopback\) with no control token"):
            ServerConfig(listen=listen).secure()
        ServerConfig(listen=listen, trusted_network=True).secure()
        ServerConfig(listen=listen, control_token=new_token()).secure()
    for listen in ("127.0.0.1:0", "localhost:0", "[::1]:0", "127.0.0.2:0"):
        ServerConfig(listen=listen).secure()
    assert cli_main(["serve", "--listen", "0.0.0.0:0"]) == 2
    assert "--trusted-network" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="beyond loopback"):
        ServerApp(ServerConfig(tracker="sim", listen="0.0.0.0:0"))


async def test_tokens_never_in_logs_status_or_errors(caplog, rec):
    token = new_token()
    caplog.set_level(logging.DEBUG)
    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0", control_token=token,
                       status_interval_s=0.1)
    async with ServerApp(cfg) as app:
        async with DisplayProbe(app.url, "monitor", role="monitor") as monitor, \
                DisplayProbe(app.url, "panel", role="control", token=token) as panel, \
                DisplayProbe(app.url, "guess", role="control", token=token[:-1]) as guess:
            await guess.send(Control(token=token[:-1], mode="slice"))
            await guess.send(Control(token=token + "x", object="file:x"))
            await panel.send(Control(token=token, object="file:x"))
            await panel.send(Control(token=token, object="nothing"))
            assert await guess.wait_for(lambda s: len(s.errors) == 2)
            assert await panel.wait_for(lambda s: len(s.errors) == 2)
            assert await monitor.wait_for(lambda s: len(s.statuses) >= 3)
            texts = [repr(s) for s in monitor.state.statuses]
            texts += [e.message for p in (guess, panel) for e in p.state.errors]
            texts += [repr(p.state.welcome) for p in (guess, panel, monitor)]
            texts.append(app.read_figures().line())
            assert app.read_figures().refused == 4
    texts += [r.getMessage() for r in caplog.records]
    for fragment in (token, token[:-1], token[4:20]):
        assert not any(fragment in t for t in texts)
    rec("security", "tokens in logs, status and errors", len(texts),
        "the token (and near guesses) in none of the log lines, status messages, welcomes, "
        "errors or the status line")


class _FakeSocket:
    def __init__(self) -> None:
        self.closed_with: tuple[int, str] | None = None

    async def close(self, code: int, reason: str) -> None:
        self.closed_with = (code, reason)


async def test_control_rate_slows_then_disconnects(monkeypatch):
    """The two buckets on a fake clock: 1.5x the limit is slowed only; 3x is closed."""
    clock = [1000.0]
    monkeypatch.setattr("server.broadcast.time.monotonic", lambda: clock[0])
    rate = 50.0
    b = Broadcaster(BroadcastConfig(port=0, max_controls_per_s=rate))
    outcomes = {}
    for factor in (0.9, 1.5, 3.0):
        client = ClientState(id=int(factor * 10), peer="x", loopback=True, ws=_FakeSocket(),
                             session=Session("server"))
        taken, first_drop, closed_after, start = 0, None, None, clock[0]
        for k in range(int(20 * rate * factor)):  # 20 s of messages at factor x the rate
            clock[0] += 1.0 / (rate * factor)
            if b._admit_control(client):
                taken += 1
            elif first_drop is None:
                first_drop = k
            if client.flooded and closed_after is None:
                closed_after = clock[0] - start
        await asyncio.sleep(0)
        outcomes[factor] = (taken, first_drop, client.ws.closed_with, closed_after)
    assert outcomes[0.9][:3] == (int(20 * rate * 0.9), None, None)
    taken, first_drop, closed, _ = outcomes[1.5]
    assert closed is None and first_drop is not None
    assert taken == pytest.approx(20 * rate + 2 * rate, abs=2)  # the rate, plus one burst
    taken, _, closed, after = outcomes[3.0]
    assert closed == (1008, f"control flood: over {rate:g} control messages a second")
    # a burst's worth taken at once, then two seconds of dropping before the close
    assert 2.5 < after < 3.5, after
    assert b.counters.flood_disconnects == 1


async def test_control_flood_is_cut_off_and_screens_do_not_notice(rec):
    cfg = ServerConfig(tracker="sim", listen="127.0.0.1:0", max_controls_per_s=50,
                       status_interval_s=0.2)
    async with ServerApp(cfg) as app:
        async with DisplayProbe(app.url, "wall") as screen, \
                DisplayProbe(app.url, "monitor", role="monitor") as monitor:
            flooder = DisplayProbe(app.url, "flood", role="control")
            await flooder.connect()
            assert await screen.wait_for(lambda s: len(s.frame_ids) > 10)
            frames0, t0 = len(screen.state.frame_ids), time.monotonic()
            sent = 0
            message = Control(rotation6=np.array([0.001, 0, 0, 0, 0, 0]))
            with contextlib.suppress(ConnectionClosed):
                for _ in range(20_000):
                    await flooder.send(message)
                    sent += 1
                    if sent % 50 == 0:
                        await asyncio.sleep(0)
            await asyncio.wait_for(flooder.ws.wait_closed(), 5)
            elapsed = time.monotonic() - t0
            await asyncio.sleep(0.4)
            during = len(screen.state.frame_ids) - frames0
            assert flooder.ws.close_code == 1008
            assert "control flood" in flooder.ws.close_reason
            assert any(e.code == ErrorCode.RATE_LIMITED for e in flooder.state.errors)
            counters = app.broadcaster.counters
            assert counters.flood_disconnects == 1 and counters.controls_limited > 0
            assert await monitor.wait_for(lambda s: s.statuses and s.statuses[-1].extra.get(
                "flood_disconnects") == 1 and s.statuses[-1].extra.get("controls_limited", 0) > 0)
            # The server goes on: the screen is still connected, and a polite client steers.
            async with DisplayProbe(app.url, "panel", role="control") as panel:
                await panel.send(Control(mode="slice"))
                assert await screen.wait_for(lambda s: s.frames[-1].frame.view.mode == "slice")
                assert not panel.state.errors
            await flooder.close()
    assert during > 0
    rec("security", "a control client flooding (as fast as the socket takes them)", sent,
        f"over 50/s dropped ({counters.controls_limited} dropped, `error` rate_limited), then "
        f"closed with 1008 'control flood' after {elapsed:.2f} s; counted in `status`; the "
        f"screen got {during} frames meanwhile and stayed; a polite client steered after",
        sent=sent, dropped=counters.controls_limited, seconds=round(elapsed, 3))


@pytest.mark.parametrize("name", ["cave-server.toml", "murata-server.toml"])
def test_shipped_server_files_need_a_real_token(name, monkeypatch, tmp_path):
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    path = Path(__file__).resolve().parents[2] / "deploy" / name
    text = path.read_text()
    assert "change-me" not in text and "control_token =" not in text
    cfg = load_config(path)
    assert cfg.listen_host_port()[0] == "0.0.0.0" and cfg.control_token is None
    if not Path(cfg.control_token_file).exists():  # not an installed machine: refused
        with pytest.raises(ConfigError, match="cannot read /etc/hypercave/control-token"):
            cfg.secure()
    copy = tmp_path / name
    copy.write_text(text.replace('"/etc/hypercave/control-token"', '"token"'))
    (tmp_path / "token").write_text("change-me\n")
    with pytest.raises(ConfigError, match="placeholder.*--new-token"):
        load_config(copy).secure()
    (tmp_path / "token").write_text(new_token() + "\n")
    load_config(copy).secure()
