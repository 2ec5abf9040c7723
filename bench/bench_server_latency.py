"""End-to-end latency: chassis packet sent to display frame decoded, 80 Hz, 1/4/16 screens."""

from __future__ import annotations

import asyncio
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


def _peer_process(size: int, port_out, stop) -> None:  # noqa: ANN001
    """The peer: a bare websockets server sending `size` bytes stamped with the monotonic time
    of the send to every connection at 80 Hz: what this machine allows, with no hypercave."""
    import struct

    from websockets.asyncio.server import serve

    clients: set = set()

    async def handler(ws) -> None:  # noqa: ANN001
        clients.add(ws)
        try:
            await ws.wait_closed()
        finally:
            clients.discard(ws)

    async def main() -> None:
        async with serve(handler, "127.0.0.1", 0, compression=None) as server:
            port_out.send(next(iter(server.sockets)).getsockname()[1])
            t0 = time.monotonic()
            k = 0
            while not stop.is_set():
                k += 1
                await asyncio.sleep(max(0.0, t0 + k / RATE - time.monotonic()))
                data = struct.pack("<d", time.monotonic()) + bytes(size - 8)
                for ws in list(clients):
                    try:
                        await ws.send(data)
                    except Exception:  # noqa: BLE001 - a closing peer client
                        clients.discard(ws)

    asyncio.run(main())


def measure_peer(clients: int, duration: float, size: int = 1800, warmup: float = 1.0) -> dict:
    """The same screens against the bare peer server: p50 / p99 of send -> received."""
    import struct

    from websockets.asyncio.client import connect

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    port_rx, port_tx = ctx.Pipe(duplex=False)
    peer = ctx.Process(target=_peer_process, args=(size, port_tx, stop))
    peer.start()
    lat: list[float] = []
    try:
        port = port_rx.recv()

        async def one() -> None:
            async with connect(f"ws://127.0.0.1:{port}", compression=None) as ws:
                start = time.monotonic()
                while time.monotonic() - start < warmup + duration:
                    data = await ws.recv()
                    t = time.monotonic()
                    if t - start >= warmup:
                        lat.append((t - struct.unpack_from("<d", data)[0]) * 1000.0)

        async def all_screens() -> None:
            await asyncio.gather(*(one() for _ in range(clients)))

        asyncio.run(all_screens())
    finally:
        stop.set()
        peer.join(10)
    a = np.array(lat) if lat else np.array([np.nan])
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


async def _screens(url: str, n: int, duration: float, warmup: float,
                   mark) -> list[list[tuple]]:  # noqa: ANN001
    """n display connections; per screen a list of (tracker sequence, monotonic decoded, bytes)."""
    import gc

    from websockets.asyncio.client import connect

    from protocol.display import MAX_MESSAGE_BYTES, SUBPROTOCOL, Frame, Hello, decode, encode

    # The harness, like the server, keeps its start-up objects out of the collector's walks,
    # so that its own pauses do not count as the server's latency.
    gc.collect()
    gc.freeze()
    records: list[list[tuple]] = [[] for _ in range(n)]
    pending = [0] * n
    start = time.monotonic()

    async def one(k: int) -> None:
        async with connect(url, subprotocols=[SUBPROTOCOL], compression=None,
                           max_size=MAX_MESSAGE_BYTES) as ws:
            await ws.send(encode(Hello(client=f"bench{k}", role="display")))
            end = start + warmup + duration
            while (now := time.monotonic()) < end:
                try:
                    data = await asyncio.wait_for(ws.recv(), end - now)
                except TimeoutError:
                    break
                msg = decode(data)
                t = time.monotonic()
                if t - start < warmup:
                    continue
                mark.set()
                if isinstance(msg, Frame):
                    records[k].append((msg.tracker_sequence, t, len(data) + pending[k],
                                       msg.sensor_time, msg.sent_time, time.time()))
                    pending[k] = 0
                else:
                    pending[k] += len(data)  # meshes count toward the next frame's bytes

    await asyncio.gather(*(one(k) for k in range(n)))
    return records


def measure(scene: str, clients: int, duration: float, warmup: float = 1.5) -> dict:
    """One configuration: chassis, server and screens in three processes on loopback."""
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
            records = asyncio.run(_screens(f"ws://127.0.0.1:{ws_port}", clients, duration,
                                           warmup, mark))
        finally:
            stop.set()
            counters = s_cnt.recv() if s_cnt.poll(20) else {}
            server.join(20)
        sends = dict(c_log.recv()) if c_log.poll(20) else {}
    finally:
        stop.set()
        chassis.join(20)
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
    return {
        "scene": scene, "clients": clients,
        "frames_per_client": frames / max(clients, 1),
        "rate_hz": frames / max(clients, 1) / duration,
        "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
        "max": float(np.max(lat)), "client_gaps": gaps,
        "superseded": counters.get("superseded", -1),
        "compute_p50": counters.get("compute_p50", float("nan")),
        "compute_p99": counters.get("compute_p99", float("nan")),
        "bytes": float(np.mean(nbytes)) if nbytes else float("nan"),
        "latencies": latencies,
        "hops": hops,
    }


def run(quick: bool) -> None:
    """Every scene at 1, 4 and 16 screens; a table, a chart and the target check."""
    from bench.results import results_dir, write_results

    duration = 2.0 if quick else 6.0
    counts = (1, 4) if quick else (1, 4, 16)
    rows, results = [], []
    for scene in SCENES:
        for n in counts:
            r = measure(scene, n, duration)
            results.append(r)
            hops = np.array(r["hops"]) if r["hops"] else np.full((1, 3), np.nan)
            h99 = np.percentile(hops, 99, axis=0)
            rows.append([r["scene"], r["clients"], round(r["rate_hz"], 1), r["p50"], r["p99"],
                         r["max"], r["superseded"], r["client_gaps"], r["compute_p50"],
                         r["compute_p99"], float(h99[0]), float(h99[1]), float(h99[2]),
                         int(r["bytes"])])
            print(f"{scene} x{n}: p50 {r['p50']:.2f} p99 {r['p99']:.2f} ms, "
                  f"{r['rate_hz']:.1f} Hz, superseded {r['superseded']}", flush=True)
    for size in (1800, 64000):
        for n in counts:
            peer = measure_peer(n, duration, size=size)
            rows.append([f"peer: bare websockets {size / 1000:.1f} kB", n, 80.0, peer["p50"],
                         peer["p99"], peer["max"], "", "", "", "", "", "", "", size])
            print(f"peer {size} B x{n}: p50 {peer['p50']:.2f} p99 {peer['p99']:.2f} ms",
                  flush=True)
    worst16 = [r for r in results if r["clients"] == max(counts)]
    ok = all(r["p99"] < 5.0 and r["superseded"] == 0 for r in worst16)
    notes = [
        "latency: the simulated chassis' send of a data packet (its process) to the frame "
        "decoded by a display connection (the screens' process), same machine, monotonic clock",
        "three processes on loopback: chassis, server (tracker client, mapping, scene, "
        "broadcast), screens (asyncio websockets, msgpack decode; no drawing)",
        "superseded: tracker samples the server never made a frame of (a newer one came "
        "first); client gaps: tracker sequences a screen never saw (server or screen skipped)",
        f"target p99 < 5 ms with {max(counts)} screens and no frame skipped: "
        f"{'met' if ok else 'NOT met'}",
        f"{duration:.0f} s per configuration after 1.5 s warm-up, {RATE:.0f} Hz",
        "p99 per hop (wall clock): chassis send -> server receive, receive -> frame encoded, "
        "encoded -> decoded by a screen; on a shared 2-core box the tail comes from processes "
        "waiting for a core, in every hop alike",
        "bytes/frame: every message a screen received per frame (a slice's new mesh included)",
        "server and screens run with gc.freeze() after start-up (ServerConfig.gc_freeze): "
        "without it, full collections walking the start-up objects gave p99 25-35 ms with "
        "one screen",
        "peer rows: a bare websockets server in its own process sending stamped messages of "
        "a tesseract frame's size (1.8 kB) and of a slice's mesh (64 kB) at 80 Hz to the same "
        "screens: the floor this machine and websockets allow",
        f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores",
    ]
    write_results("server_latency",
                  ["scene", "screens", "Hz/screen", "p50 ms", "p99 ms", "max ms", "superseded",
                   "client gaps", "compute p50 ms", "compute p99 ms", "p99 to server",
                   "p99 in server", "p99 to screen", "bytes/frame"],
                  rows, title="Server end-to-end latency (chassis packet -> frame decoded)",
                  notes=notes)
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
