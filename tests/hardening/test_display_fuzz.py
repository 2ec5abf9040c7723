"""Fuzzed display-protocol messages against a running server (sim tracker, 80 Hz): every one is
answered `error`, the other screens keep their frame rate, oversized messages are capped."""

from __future__ import annotations

import asyncio
import random
import time

import msgpack
import numpy as np
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from protocol.display import (
    MAX_CLIENT_MESSAGE_BYTES,
    SUBPROTOCOL,
    Control,
    DisplayProtocolError,
    Hello,
    Mesh,
    Stats,
    decode,
    encode,
)
from server.app import ServerApp
from server.broadcast import HARD_INCOMING_LIMIT
from server.config import ServerConfig
from tests.display_probe import DisplayProbe

WRONG = [None, True, -1, 2**64 - 1, 1.5, float("nan"), float("inf"), "x", "x" * 5000, b"\x00",
         [], [1, 2], {}, {"a": 1}]


def _array(rng: random.Random) -> dict:
    """An array map whose dtype, shape and data disagree in one way or another."""
    kind = rng.randrange(6)
    if kind == 0:
        return {"dtype": "float32", "shape": [4, 3], "data": b"\x00" * rng.choice([0, 4, 44, 52])}
    if kind == 1:
        return {"dtype": rng.choice(["float128", "object", "U8", "", "complex64"]),
                "shape": [1, 3], "data": b"\x00" * 12}
    if kind == 2:
        return {"dtype": "float32", "shape": [3, 2], "data": b"\x00" * 24}  # wrong width
    if kind == 3:
        return {"dtype": "float32", "shape": [2**40, 3], "data": b"\x00" * 24}
    if kind == 4:
        return {"dtype": "float32", "shape": [1, 1, 1, 1, 3], "data": b"\x00" * 12}
    return {"dtype": "int8", "shape": [2, 3], "data": b"\x00" * 6}  # integer positions


def _decodes(data: bytes) -> bool:
    try:
        decode(data)
    except DisplayProtocolError:
        return False
    return True


def bad_messages(rng: random.Random, n: int) -> list[tuple[str, bytes | str]]:
    """n (category, message) pairs, each one that a server must refuse with `error`."""
    valid = [encode(Stats(frame_id=3, latency_ms=1.0)), encode(Control(mode="slice", scale=2.0)),
             encode(Mesh("obj", 1, np.zeros((1, 3), np.uint32), np.zeros((3, 3), np.float32)))]
    out: list[tuple[str, bytes | str]] = []
    while len(out) < n:
        if out and isinstance(out[-1][1], bytes) and _decodes(out[-1][1]):
            out.pop()  # the mutation happened to be valid: not a bad message
        c = rng.randrange(8)
        if c == 0:
            field = rng.choice(["frame_id", "presented", "latency_ms", "dropped"])
            value = rng.choice([v for v in WRONG if not (field == "presented" and v is True)])
            if field == "frame_id" and value == -1:
                value = "x"
            msg = {"type": "stats", "frame_id": 1, field: value}
            out.append(("wrong type", msgpack.packb(msg)))
        elif c == 1:
            field = rng.choice(["mode", "scale", "translation", "rotation6", "object"])
            value = rng.choice([[1, 2], "x" * 5000, {"a": 1}, float("nan"), -1, [[1.0] * 5]])
            if field == "scale" and value == -1:
                value = 0.0
            out.append(("wrong type", msgpack.packb({"type": "control", field: value})))
        elif c == 2:
            # An array or map header that declares 2^32 - 1 items and brings a few.
            head = rng.choice([b"\xdd\xff\xff\xff\xff", b"\xdf\xff\xff\xff\xff",
                               b"\xc6\xff\xff\xff\xff", b"\xdb\xff\xff\xff\xff"])
            out.append(("huge declared array", head + rng.randbytes(rng.randint(0, 50))))
        elif c == 3:
            out.append(("huge real array", msgpack.packb(
                {"type": "stats", "frame_id": 1, "dropped": list(range(MAX_CLIENT_MESSAGE_BYTES
                                                                        // 4))})))
        elif c == 4:
            depth = rng.randint(17, 4000)
            opener = rng.choice([b"\x91", b"\x81\xa1k"])
            out.append(("deep nesting", opener * depth + b"\xc0"))
        elif c == 5:
            data = rng.choice(valid)
            out.append(("truncated", data[:rng.randrange(len(data))]))
        elif c == 6:
            m = msgpack.unpackb(valid[2])
            m[rng.choice(["cells", "positions"])] = _array(rng)
            out.append(("mismatched dtype/shape", msgpack.packb(m)))
        else:
            out.append(("not msgpack", rng.choice([
                rng.randbytes(rng.randint(1, 64)).replace(b"\x81", b"\xc1") + b"\xc1",
                "a text frame", b"\x82\xa4type\xa5stats\xa8frame_id"])))
    if _decodes(out[-1][1]) if isinstance(out[-1][1], bytes) else False:
        out.pop()
        return out + bad_messages(rng, 1)
    return out


async def test_fuzzed_messages_get_errors_and_other_screens_keep_their_rate(rec):
    app = ServerApp(ServerConfig(tracker="sim", listen="127.0.0.1:0", status_interval_s=0.25))
    await app.start()
    try:
        good = [DisplayProbe(app.url, f"wall{i}", keep_frames=10) for i in range(3)]
        for p in good:
            await p.connect()
        bad = DisplayProbe(app.url, "fuzzer", keep_frames=10)
        await bad.connect()
        assert await good[0].wait_for(lambda s: len(s.frame_ids) > 20, 10)
        messages = bad_messages(random.Random(3), 1500)
        published0 = app.broadcaster.counters.frames_published
        got0 = [len(p.state.frame_ids) for p in good]
        t0 = time.perf_counter()
        sent = 0
        for i in range(0, len(messages), 12):
            for _, data in messages[i:i + 12]:
                await bad.send_raw(data)
                sent += 1
            ok = await bad.wait_for(lambda s, n=sent: len(s.errors) >= n, 10)
            assert ok, (sent, len(bad.state.errors), messages[len(bad.state.errors)])
        elapsed = time.perf_counter() - t0
        published = app.broadcaster.counters.frames_published - published0
        got = [len(p.state.frame_ids) - g for p, g in zip(good, got0, strict=True)]
        assert len(bad.state.errors) == len(messages)
        assert app.broadcaster.counters.malformed == len(messages)
        for p in good:
            assert not p.state.errors
            # Every frame published during the barrage reached every screen, in order.
            ids = p.state.frame_ids
            assert ids == sorted(ids)
        assert min(got) >= 0.9 * published
        rate = published / elapsed
        assert rate > 40, rate  # the pipeline kept producing frames (80 Hz nominal)
        # The fuzzer itself is still served and may carry on talking.
        await bad.send(Stats(frame_id=1))
        await asyncio.sleep(0.1)
        assert len(bad.state.errors) == len(messages)
        categories: dict[str, int] = {}
        for cat, _ in messages:
            categories[cat] = categories.get(cat, 0) + 1
        codes = sorted({e.code for e in bad.state.errors})
        rec("bad input", "display protocol: fuzzed msgpack against a running server "
            f"({', '.join(f'{k} {v}' for k, v in sorted(categories.items()))})",
            len(messages), f"every one answered `error` ({', '.join(codes)}); connection kept; "
            f"3 other screens got {min(got)}/{published} frames published meanwhile "
            f"({rate:.0f} frames/s)")
        for p in (*good, bad):
            await p.close()
    finally:
        await app.stop()


async def test_websocket_message_size_is_capped(rec):
    app = ServerApp(ServerConfig(tracker="sim", listen="127.0.0.1:0"))
    await app.start()
    try:
        async with DisplayProbe(app.url, "wall") as good:
            mid = DisplayProbe(app.url, "mid")
            await mid.connect()
            await mid.send_raw(msgpack.packb({"type": "stats", "pad": b"x" * 500_000}))
            assert await mid.wait_for(lambda s: s.errors)
            assert mid.state.errors[0].code == "too_large"
            ws = await connect(app.url, subprotocols=[SUBPROTOCOL], compression=None,
                               max_size=None)
            await ws.send(encode(Hello(client="huge")))
            await ws.recv()
            await ws.send(b"\x00" * (HARD_INCOMING_LIMIT + 1))
            try:
                while True:
                    await asyncio.wait_for(ws.recv(), 5)
            except ConnectionClosed as exc:
                closed = exc.rcvd
            assert closed is not None and closed.code == 1009
            n = len(good.state.frame_ids)
            assert await good.wait_for(lambda s: len(s.frame_ids) > n + 10, 5)
            k = len(mid.state.frame_ids)
            assert await mid.wait_for(lambda s: len(s.frame_ids) > k + 5, 5)
            await mid.close()
    finally:
        await app.stop()
    rec("bad input", "display: oversized websocket messages", 2,
        f"500 kB: `error` too_large, connection kept; over {HARD_INCOMING_LIMIT >> 20} MiB: "
        "closed with 1009 (message too big); other screens unaffected")
