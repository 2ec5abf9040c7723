"""End-to-end latency: chassis packet sent to display frame decoded, 80 Hz, 1/4/16 screens."""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import time

import numpy as np

RATE = 80.0
SCENES = {
    # name: (object, mode, resolution)
    "tesseract projection": ("tesseract", "projection", None),
    "3-sphere slice, 105k tets": ("3-sphere", "slice", 13),
}


def _chassis_process(port_out, stop, log_out) -> None:  # noqa: ANN001 - mp pipes and events
    """A simulated chassis in its own process; sends back (sequence, monotonic send) pairs."""
    from simulators.chassis import SimulatedChassis

    async def main() -> None:
        chassis = SimulatedChassis("walk", rate_hz=RATE, record_sends=True)
        port_out.send(await chassis.start("127.0.0.1", 0))
        while not stop.is_set():
            await asyncio.sleep(0.05)
        log_out.send([(seq, sent) for seq, sent, _ in chassis.send_log])
        await chassis.close()

    asyncio.run(main())


def _server_process(tracker: str, obj: str, mode: str, resolution, port_out, stop, mark,
                    counters_out) -> None:  # noqa: ANN001
    """The server (tracker client, mapping, scene, broadcast) in its own process."""
    from server.app import ServerApp
    from server.config import ServerConfig

    async def main() -> None:
        cfg = ServerConfig(tracker=tracker, listen="127.0.0.1:0", object_name=obj, mode=mode,
                           resolution=resolution,
                           # the walk script's button would toggle the mode: held fixed here
                           mapping={"mode_button_mask": 0, "freeze_button_mask": 0})
        app = ServerApp(cfg)
        await app.start()
        port_out.send(app.port)
        base = None
        while not stop.is_set():
            await asyncio.sleep(0.01)
            if base is None and mark.is_set():
                # the measured window starts: count from here
                base = (app.counters.superseded, len(app.counters.compute_ms))
                app.counters.compute_ms.clear()
        c = app.counters
        counters_out.send({"samples": c.samples, "frames": c.frames,
                           "superseded": c.superseded - (base[0] if base else 0),
                           "lost_frames": c.lost_frames,
                           "compute_p50": float(np.percentile(list(c.compute_ms), 50)),
                           "compute_p99": float(np.percentile(list(c.compute_ms), 99)),
                           "replaced": app.broadcaster.counters.frames_replaced})
        await app.stop()

    asyncio.run(main())


def _stampable(frame: bytes) -> tuple[bytes, int, int, int]:
    """A captured encoded frame made re-stampable in place: the template (its tracker sequence
    widened to msgpack uint16) and the offsets of that sequence, of sensor_time and of sent_time
    (msgpack float64: 8 big-endian bytes after the 0xcb marker)."""
    key = b"\xb0tracker_sequence"
    at = frame.rindex(key) + len(key)
    width = {0xCC: 2, 0xCD: 3}.get(frame[at], 1)  # positive fixint, uint8, uint16 (or nil)
    template = frame[:at] + b"\xcd\xff\xff" + frame[at + width:]
    offsets = [template.index(k) + len(k) + 1 for k in (b"\xabsensor_time\xcb",
                                                        b"\xa9sent_time\xcb")]
    return template, at + 1, offsets[0] - 1, offsets[1] - 1


def _relay_process(chassis_port: int, groups: list[list[bytes]], port_out, stop) -> None:  # noqa: ANN001
    """The peer server: bare asyncio reading the bare chassis' 64-byte blobs and, for each,
    bare websockets sending one captured group of hypercave messages (the meshes a frame
    introduced, then the frame, its tracker sequence and times stamped in place) to every
    connection: the same hops and the same bytes as the server, with none of its work."""
    import struct

    from websockets.asyncio.server import serve

    from protocol.display import MAX_MESSAGE_BYTES

    clients: set = set()
    stamped = [(group[:-1], *_stampable(group[-1])) for group in groups]

    async def handler(ws) -> None:  # noqa: ANN001
        clients.add(ws)
        try:
            await ws.wait_closed()
        finally:
            clients.discard(ws)

    async def main() -> None:
        async with serve(handler, "127.0.0.1", 0, compression=None,
                         max_size=MAX_MESSAGE_BYTES) as server:
            port_out.send(next(iter(server.sockets)).getsockname()[1])
            reader, _writer = await asyncio.open_connection("127.0.0.1", chassis_port)
            while not stop.is_set():
                try:
                    async with asyncio.timeout(0.5):
                        blob = await reader.readexactly(64)
                except TimeoutError:
                    continue
                except (asyncio.IncompleteReadError, OSError):
                    break
                received = time.time()
                k = struct.unpack_from(">I", blob)[0]
                meshes, template, at_seq, at_sensor, at_sent = stamped[k % len(stamped)]
                frame = bytearray(template)
                frame[at_seq:at_seq + 2] = struct.pack(">H", k & 0xFFFF)
                frame[at_sensor:at_sensor + 8] = struct.pack(">d", received)
                frame[at_sent:at_sent + 8] = struct.pack(">d", time.time())
                for ws in list(clients):
                    try:
                        for data in (*meshes, frame):
                            await ws.send(data)
                    except Exception:  # noqa: BLE001 - a closing screen
                        clients.discard(ws)

    asyncio.run(main())


async def _screens(url: str, n: int, duration: float, warmup: float, mark,
                   keep: int = 0) -> tuple[list[list[tuple]], list[list[bytes]]]:  # noqa: ANN001
    """n display connections; per screen a list of (tracker sequence, monotonic decoded, bytes,
    sensor time, sent time, wall clock), and up to `keep` groups of screen 0's messages (the
    meshes before a frame, then the frame) as received, for the peer to replay."""
    import gc

    from websockets.asyncio.client import connect

    from protocol.display import MAX_MESSAGE_BYTES, SUBPROTOCOL, Frame, Hello, decode, encode

    # The harness, like the server, keeps its start-up objects out of the collector's walks,
    # so that its own pauses do not count as the server's latency.
    gc.collect()
    gc.freeze()
    records: list[list[tuple]] = [[] for _ in range(n)]
    groups: list[list[bytes]] = []
    pending = [0] * n
    start = time.monotonic()

    async def one(k: int) -> None:
        async with connect(url, subprotocols=[SUBPROTOCOL], compression=None,
                           max_size=MAX_MESSAGE_BYTES) as ws:
            await ws.send(encode(Hello(client=f"bench{k}", role="display")))
            group: list[bytes] = []
            # one deadline for the whole run: a timeout per message (wait_for) would cost a
            # task per message, in this process that stands for every screen at once
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout_at(asyncio.get_running_loop().time() + warmup
                                              + duration):
                    while True:
                        data = await ws.recv()
                        msg = decode(data)
                        t = time.monotonic()
                        if t - start < warmup:
                            continue
                        mark.set()
                        if k == 0 and len(groups) < keep:
                            group.append(data)
                        if isinstance(msg, Frame):
                            records[k].append((msg.tracker_sequence, t, len(data) + pending[k],
                                               msg.sensor_time, msg.sent_time, time.time()))
                            pending[k] = 0
                            if group:
                                groups.append(group)
                                group = []
                        else:
                            pending[k] += len(data)  # meshes count toward the next frame's

    await asyncio.gather(*(one(k) for k in range(n)))
    return records, groups


def _figures(records: list[list[tuple]], sends: dict[int, float], duration: float) -> dict:
    """Latency, hops, gaps and bytes of what the screens recorded against the chassis' sends."""
    latencies = []
    hops = []
    gaps = 0
    frames = 0
    nbytes = []
    for rec in records:
        seqs = [r[0] for r in rec if r[0] is not None]
        gaps += sum(int((b - a) % 65536) - 1 for a, b in zip(seqs, seqs[1:], strict=False)
                    if (b - a) % 65536 != 1)
        frames += len(rec)
        for seq, t, size, sensor, encoded, wall in rec:
            sent = sends.get(seq)
            if sent is not None and 0 <= t - sent < 10:
                latencies.append((t - sent) * 1000.0)
                # the same frame's hops on the wall clock: to the server, through it, to here
                sent_wall = wall - (t - sent)
                hops.append(((sensor - sent_wall) * 1e3, (encoded - sensor) * 1e3,
                             (wall - encoded) * 1e3))
            nbytes.append(size)
    lat = np.array(latencies) if latencies else np.array([np.nan])
    clients = max(len(records), 1)
    return {
        "frames_per_client": frames / clients, "rate_hz": frames / clients / duration,
        "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
        "max": float(np.max(lat)), "client_gaps": gaps,
        "bytes": float(np.mean(nbytes)) if nbytes else float("nan"),
        "latencies": latencies, "hops": hops,
    }


def measure_peer(groups: list[list[bytes]], clients: int, duration: float,
                 warmup: float = 1.5) -> dict:
    """The same screens against the peer: bare chassis -> bare relay -> screens, replaying
    `groups` (captured from the server's run), measured exactly as `measure` measures."""
    from bench.bench_tracker_latency import bare_child

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    mark = ctx.Event()
    c_port, c_log, c_stop = ctx.Queue(), ctx.Queue(), ctx.Event()
    r_port, r_port_in = ctx.Pipe(duplex=False)
    chassis = ctx.Process(target=bare_child, args=(c_port, c_stop, c_log, RATE, 0.0015))
    chassis.start()
    try:
        relay = ctx.Process(target=_relay_process,
                            args=(c_port.get(timeout=30), groups, r_port_in, stop))
        relay.start()
        try:
            records, _ = asyncio.run(_screens(f"ws://127.0.0.1:{r_port.recv()}", clients,
                                              duration, warmup, mark))
        finally:
            c_stop.set()
            sends = {k & 0xFFFF: t for k, t, _due in c_log.get(timeout=30)}
            stop.set()
            relay.join(20)
    finally:
        c_stop.set()
        chassis.join(20)
    return {"clients": clients, **_figures(records, sends, duration)}


def measure(scene: str, clients: int, duration: float, warmup: float = 1.5,
            keep: int = 0) -> dict:
    """One configuration: chassis, server and screens in three processes on loopback; with
    `keep`, up to that many groups of screen 0's messages come back as "groups"."""
    obj, mode, resolution = SCENES[scene]
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    mark = ctx.Event()
    c_port, c_port_in = ctx.Pipe(duplex=False)
    c_log, c_log_in = ctx.Pipe(duplex=False)
    s_port, s_port_in = ctx.Pipe(duplex=False)
    s_cnt, s_cnt_in = ctx.Pipe(duplex=False)
    chassis = ctx.Process(target=_chassis_process, args=(c_port_in, stop, c_log_in))
    chassis.start()
    try:
        port = c_port.recv()
        server = ctx.Process(target=_server_process, args=(
            f"tcp://127.0.0.1:{port}", obj, mode, resolution, s_port_in, stop, mark, s_cnt_in))
        server.start()
        try:
            ws_port = s_port.recv()
            records, groups = asyncio.run(_screens(f"ws://127.0.0.1:{ws_port}", clients,
                                                   duration, warmup, mark, keep))
        finally:
            stop.set()
            counters = s_cnt.recv() if s_cnt.poll(20) else {}
            server.join(20)
        sends = dict(c_log.recv()) if c_log.poll(20) else {}
    finally:
        stop.set()
        chassis.join(20)
    return {
        "scene": scene, "clients": clients, **_figures(records, sends, duration),
        "superseded": counters.get("superseded", -1),
        "compute_p50": counters.get("compute_p50", float("nan")),
        "compute_p99": counters.get("compute_p99", float("nan")),
        "groups": groups,
    }


TARGET_RATIO = 1.5  # p99 against the peer's, measured back to back (issue 19)


def _row(label: str, runs: list[dict], peers: list[dict]) -> list:
    """One table row: the median over the repetitions of each figure, and the p99 ratio to
    the peer of the same repetition (median, and the range)."""
    med = {k: float(np.median([r[k] for r in runs])) for k in ("rate_hz", "p50", "p99", "max")}
    hops = np.array([h for r in runs for h in r["hops"]]) if any(r["hops"] for r in runs) \
        else np.full((1, 3), np.nan)
    h99 = np.percentile(hops, 99, axis=0)
    ratios = [r["p99"] / p["p99"] for r, p in zip(runs, peers, strict=True)]
    extra = [*(int(np.median([r[k] for r in runs])) for k in ("superseded", "client_gaps")),
             float(np.median([r["compute_p50"] for r in runs]))] \
        if "superseded" in runs[0] else ["", "", ""]
    return [label, runs[0]["clients"], round(med["rate_hz"], 1), med["p50"], med["p99"],
            med["max"], float(np.median(ratios)),
            f"{min(ratios):.2f}-{max(ratios):.2f}", *extra, float(h99[0]), float(h99[1]),
            float(h99[2]), int(np.median([r["bytes"] for r in runs]))]


def run(quick: bool, repeats: int | None = None) -> None:
    """Every scene at 1, 4 and 16 screens against the peer, back to back, `repeats` times
    (default 3; quick: once, without 16 screens); a table, a chart."""
    from bench.results import results_dir, write_results

    duration = 2.0 if quick else 6.0
    counts = (1, 4) if quick else (1, 4, 16)
    repeats = repeats or (1 if quick else 3)
    rows, results = [], []
    for scene in SCENES:
        for n in counts:
            runs, peers = [], []
            for _ in range(repeats):
                r = measure(scene, n, duration, keep=160)
                peer = measure_peer(r.pop("groups"), n, duration)
                runs.append(r)
                peers.append(peer)
                print(f"{scene} x{n}: p99 {r['p99']:.2f} ms, peer {peer['p99']:.2f} ms "
                      f"({r['p99'] / peer['p99']:.2f}x), {r['rate_hz']:.1f} Hz, superseded "
                      f"{r['superseded']}, load {os.getloadavg()[0]:.2f}", flush=True)
            results.append(runs[len(runs) // 2] | {"p99": float(np.median([r["p99"]
                                                                        for r in runs]))})
            rows.append(_row(scene, runs, peers))
            rows.append(_row("  peer: bare relay, same bytes", peers, peers))
    ours = [r for r in rows if not r[0].startswith(" ")]
    met = [r for r in ours if r[6] <= TARGET_RATIO]
    notes = [
        "latency: the chassis' send of a data packet (its process) to the frame decoded by a "
        "display connection (the screens' process), same machine, monotonic clock",
        "three processes on loopback: chassis, server (tracker client, mapping, scene, "
        "broadcast), screens (asyncio websockets, msgpack decode and validation; no drawing)",
        "peer rows: the same three processes and the same screens with no hypercave in "
        "between: a bare asyncio chassis writing 64-byte blobs on the same 80 Hz grid, a bare "
        "relay (asyncio read, websockets send) replaying the messages the screens received "
        "from the server in the row above (same bytes, same meshes, stamped in place)",
        f"each configuration {repeats}x, ours then the peer back to back; figures are medians "
        "over the repetitions, ratio: our p99 / the peer's p99 of the same repetition",
        f"target ratio <= {TARGET_RATIO}: met in {len(met)} of {len(ours)} rows",
        "superseded: tracker samples the server never made a frame of (a newer one came "
        "first); client gaps: tracker sequences a screen never saw (server or screen skipped)",
        f"{duration:.0f} s per configuration after 1.5 s warm-up, {RATE:.0f} Hz",
        "p99 per hop (wall clock): chassis send -> server receive, receive -> frame encoded, "
        "encoded -> decoded by a screen (the peer: to the relay, through it, to the screen)",
        "bytes/frame: every message a screen received per frame (a slice's new mesh included)",
        "server and screens run with gc.freeze() after start-up (ServerConfig.gc_freeze)",
        f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores",
    ]
    write_results("server_latency",
                  ["scene", "screens", "Hz/screen", "p50 ms", "p99 ms", "max ms",
                   "p99 / peer", "ratio range", "superseded", "client gaps", "compute p50 ms",
                   "p99 to server",
                   "p99 in server", "p99 to screen", "bytes/frame"],
                  rows, title="Server end-to-end latency (chassis packet -> frame decoded), "
                              "against a bare relay",
                  notes=notes, extra={"target_ratio": TARGET_RATIO})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for scene in SCENES:
        sub = [r for r in results if r["scene"] == scene]
        xs = [r["clients"] for r in sub]
        ax.plot(xs, [r["p50"] for r in sub], "o-", label=f"{scene} p50")
        ax.plot(xs, [r["p99"] for r in sub], "s--", label=f"{scene} p99")
    ax.axhline(5.0, color="red", lw=0.8, label="target p99")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("display connections")
    ax.set_ylabel("ms, chassis send -> frame decoded")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(results_dir() / "server_latency.png", dpi=120)
    plt.close(fig)
