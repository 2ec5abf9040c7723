"""Security: loopback by default, control token, Origin check, no pickle/eval/shell, per-address
connection limit; each on real sockets where it concerns the network."""

from __future__ import annotations

import ast
import asyncio
from pathlib import Path

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from protocol.display import SUBPROTOCOL, Control, ErrorCode, Hello, decode, encode
from server import tokens
from server.broadcast import BroadcastConfig, Broadcaster
from server.config import ServerConfig, load_config
from tests.display_probe import DisplayProbe

ROOT = Path(__file__).resolve().parents[2]


async def test_default_listen_address_is_loopback(rec):
    assert ServerConfig().listen_host_port()[0] == "127.0.0.1"
    b = Broadcaster(BroadcastConfig(port=0, ping_interval_s=None))
    async with b:
        hosts = {s.getsockname()[0] for s in b._server.sockets}
    assert hosts == {"127.0.0.1"}
    rec("security", "default listen address", 1, f"bound to {sorted(hosts)} only")


async def test_control_token_wrong_refused_right_accepted(rec, monkeypatch):
    token = "s3cret-token-0123456789"
    guesses = ["", "s", token[:-1], token[:-1] + "X", token + "0", "x" * len(token), "é" * 4]
    async with Broadcaster(BroadcastConfig(port=0, control_token=token,
                                           ping_interval_s=None)) as b:
        async with DisplayProbe(b.url, "op", role="control") as p:
            for guess in guesses:
                await p.send(Control(token=guess, mode="slice"))
            await p.send(Control(mode="slice"))  # no token at all, from loopback
            assert await p.wait_for(lambda s: len(s.errors) == len(guesses) + 1)
            assert {e.code for e in p.state.errors} == {ErrorCode.UNAUTHORIZED}
            assert b.take_controls() == []
            await p.send(Control(token=token, mode="slice"))
            await asyncio.sleep(0.1)
            assert [c.mode for _, c in b.take_controls()] == ["slice"]
    # Constant time: both sides are hashed to 32 bytes before hmac.compare_digest, so neither
    # a guess's right prefix nor its length changes the comparison's work.
    seen = []
    real = tokens.hmac.compare_digest
    monkeypatch.setattr(tokens.hmac, "compare_digest",
                        lambda a, b: seen.append((len(a), len(b))) or real(a, b))
    results = [tokens.tokens_match(g, token) for g in [*guesses, None, token]]
    assert results == [False] * (len(guesses) + 1) + [True]
    assert set(seen) == {(32, 32)} and len(seen) == len(guesses) + 2
    tree = ast.parse((ROOT / "server/tokens.py").read_text())
    fn = next(n for n in ast.walk(tree)
              if isinstance(n, ast.FunctionDef) and n.name == "tokens_match")
    assert not any(isinstance(c, ast.Compare) and any(isinstance(o, ast.Eq | ast.NotEq)
                                                      for o in c.ops) for c in ast.walk(fn))
    rec("security", "control with a wrong / missing token", len(guesses) + 1,
        "each answered `error` unauthorized, none applied; the right token applied "
        "(SHA-256 digests of both, 32 bytes each, through hmac.compare_digest)")


async def _handshake(url: str, origin: str | None):
    headers = {"Origin": origin} if origin else None
    ws = await connect(url, subprotocols=[SUBPROTOCOL], compression=None,
                       additional_headers=headers, open_timeout=3)
    await ws.send(encode(Hello(client="browser")))
    reply = decode(await asyncio.wait_for(ws.recv(), 3))
    await ws.close()
    return reply


async def test_origin_checked_for_browser_connections(rec):
    cfg = BroadcastConfig(port=0, ping_interval_s=None,
                          allowed_origins=("https://cave.example.org",))
    async with Broadcaster(cfg) as b:
        assert (await _handshake(b.url, None)).TYPE == "welcome"  # a tool: no Origin header
        assert (await _handshake(b.url, "https://cave.example.org")).TYPE == "welcome"
        refused = ["https://evil.example.com", "null", "http://cave.example.org",
                   "https://cave.example.org.evil.com"]
        for origin in refused:
            with pytest.raises(InvalidStatus) as err:
                await _handshake(b.url, origin)
            assert err.value.response.status_code == 403
            assert b"Origin" in err.value.response.body
        assert b.counters.connections == 2
    async with Broadcaster(BroadcastConfig(port=0, ping_interval_s=None)) as b:
        with pytest.raises(InvalidStatus) as err:  # default: no browser origin at all
            await _handshake(b.url, "http://localhost:8000")
        assert err.value.response.status_code == 403
    rec("security", "browser Origin not configured", len(refused) + 1,
        "HTTP 403 'invalid Origin header'; no Origin and configured origins accepted")


async def test_connections_per_address_limited_with_a_clear_reason(rec):
    limit = 4
    async with Broadcaster(BroadcastConfig(port=0, ping_interval_s=None,
                                           max_connections_per_address=limit)) as b:
        probes = [DisplayProbe(b.url, f"d{i}") for i in range(limit)]
        for p in probes:
            await p.connect()
        extra = []
        for _ in range(3):
            ws = await connect(b.url, subprotocols=[SUBPROTOCOL], compression=None)
            with pytest.raises(ConnectionClosed) as closed:
                await asyncio.wait_for(ws.recv(), 3)
            extra.append(closed.value.rcvd)
        assert all(c.code == 1008 and "too many connections from 127.0.0.1 (limit 4)" in c.reason
                   for c in extra)
        assert b.counters.refused_connections == 3
        await probes[0].close()
        await asyncio.sleep(0.1)
        late = DisplayProbe(b.url, "late")
        assert (await late.connect()).client_id > 0  # a freed slot is usable again
        await late.close()
        for p in probes[1:]:
            await p.close()
    rec("security", "connections over the per-address limit", 3,
        "closed at once, code 1008 'too many connections from 127.0.0.1 (limit 4)'; a freed "
        "slot is usable again")


def test_config_file_sets_origins_and_connection_limit(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[server]\norigins = ["https://a.example"]\nmax_connections_per_address = 3\n')
    cfg = load_config(path)
    assert cfg.allowed_origins == ("https://a.example",)
    assert cfg.max_connections_per_address == 3
    path.write_text('[server]\norigins = "https://a.example"\n')
    with pytest.raises(ValueError, match="origins: expected a list of strings"):
        load_config(path)


FORBIDDEN_MODULES = {"pickle", "cPickle", "marshal", "shelve", "subprocess", "dill"}
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__", "os.system", "os.popen",
                   "pickle.loads", "pickle.load", "yaml.load", "np.load", "numpy.load"}


def test_no_pickle_eval_or_shell_in_any_input_path(rec):
    found = []
    files = [p for d in ("protocol", "server", "client", "simulators")
             for p in sorted((ROOT / d).rglob("*.py"))]
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module.split(".")[0]]
            found += [f"{path.relative_to(ROOT)}:{node.lineno} imports {n}"
                      for n in names if n in FORBIDDEN_MODULES]
            if isinstance(node, ast.Call):
                name = ast.unparse(node.func)
                if name in FORBIDDEN_CALLS:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} calls {name}")
                if any(k.arg == "shell" for k in node.keywords):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} passes shell=")
                if name in ("msgpack.unpackb", "msgpack.Unpacker") and any(
                        k.arg in ("ext_hook", "object_hook", "object_pairs_hook")
                        for k in node.keywords):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} msgpack hooks")
    assert len(files) > 50
    assert not found, found
    rec("security", "pickle / eval / exec / shell in protocol, server, client, simulators",
        len(files), "none found (AST scan of every module)")
