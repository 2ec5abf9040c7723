"""Tracker latency: simulator write -> client Sample on loopback, p50/p99 (target p99 < 1 ms)."""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import time

import numpy as np

TARGET_P99_MS = 1.0


def chassis_child(port_q, stop_ev, log_q, rate_hz: float, spin_s: float) -> None:
    """Run a simulated chassis in this (child) process; send back its send log at the end."""
    from simulators.chassis import SimulatedChassis

    async def main() -> None:
        chassis = SimulatedChassis("walk", rate_hz=rate_hz, record_sends=True, spin_s=spin_s)
        port_q.put(await chassis.start("127.0.0.1", 0))
        while not stop_ev.is_set():
            await asyncio.sleep(0.05)
        await chassis.close()
        log_q.put(list(chassis.send_log))

    asyncio.run(main())


def bare_child(port_q, stop_ev, log_q, rate_hz: float, spin_s: float) -> None:
    """The peer to measure against: bare asyncio writing 64-byte blobs on the same grid."""
    import struct

    from simulators.schedule import Ticker

    sends: list[tuple[int, float, float]] = []

    async def serve(reader, writer) -> None:  # noqa: ANN001
        ticker = Ticker(rate_hz, spin_s=spin_s)
        k = 0
        try:
            while not writer.is_closing():
                due = await ticker.wait()
                sends.append((k, time.monotonic(), due))
                writer.write(struct.pack(">I", k) + bytes(60))
                k += 1
        except (ConnectionError, OSError, asyncio.CancelledError):
            pass  # the reader left, or the bench is over

    async def main() -> None:
        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port_q.put(server.sockets[0].getsockname()[1])
        while not stop_ev.is_set():
            await asyncio.sleep(0.05)
        server.close()
        log_q.put(sends)

    asyncio.run(main())


async def consume_bare(port: int, seconds: float) -> list[tuple[int, float]]:
    """Read the bare blobs: (number, monotonic arrival)."""
    import struct

    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    got: list[tuple[int, float]] = []
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        blob = await reader.readexactly(64)
        got.append((struct.unpack(">I", blob[:4])[0], time.monotonic()))
    writer.close()
    return got


async def consume(port: int, rate_hz: float, seconds: float) -> list[tuple[int, float]]:
    """Client: (sequence, monotonic time the Sample reached the consumer) for `seconds`."""
    from server.tracking.client import TrackerClient

    client = TrackerClient("127.0.0.1", port, rate_hz=rate_hz)
    got: list[tuple[int, float]] = []
    start = None
    async for sample in client.samples(first_error_fatal=True):
        now = time.monotonic()
        got.append((sample.sequence, now))
        start = start or now
        if now - start >= seconds:
            break
    return got


def run_against_child(seconds: float, rate_hz: float = 80.0, spin_s: float = 0.0015,
                      bare: bool = False):
    """Chassis (or the bare peer) in a child process, reader here; (receipts, send log)."""
    ctx = mp.get_context("spawn")
    port_q, log_q, stop_ev = ctx.Queue(), ctx.Queue(), ctx.Event()
    proc = ctx.Process(target=bare_child if bare else chassis_child,
                       args=(port_q, stop_ev, log_q, rate_hz, spin_s))
    proc.start()
    try:
        port = port_q.get(timeout=30)
        got = asyncio.run(consume_bare(port, seconds) if bare
                          else consume(port, rate_hz, seconds))
        stop_ev.set()
        sends = log_q.get(timeout=30)
    finally:
        stop_ev.set()
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()
    return got, sends


def _chart(lat_ms: np.ndarray, name: str) -> str | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from bench.results import results_dir

    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.hist(lat_ms, bins=80, color="#3060a0")
    ax.axvline(TARGET_P99_MS, color="r", ls="--", label="p99 target")
    ax.set_xlabel("simulator write -> Sample yielded, ms")
    ax.set_ylabel("packets")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    path = results_dir() / f"{name}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name  # beside the results: no machine path in a note


TARGET_RATIO = 1.5  # p99 against the bare peer's, in the same run (issue 19)


def _latencies(got: list[tuple[int, float]], sends: list[tuple[int, float, float]]) -> list:
    """ms from each number's first send to its receipt."""
    sent: dict[int, float] = {}
    for seq, t_send, _due in sends:
        sent.setdefault(seq, t_send)  # first send of a number (the stream starts once)
    return [(t - sent[s]) * 1e3 for s, t in got if s in sent]


def run(quick: bool) -> None:
    """Measure write -> Sample latency on loopback with the chassis in its own process,
    alternating with the bare peer in rounds so that both see the same load."""
    from bench.results import write_results

    rounds = 2 if quick else 5
    seconds = (3.0 if quick else 20.0) / rounds
    paths = [("MotionStar chassis -> TrackerClient Sample", False),
             ("peer: bare asyncio 64-byte write -> read", True)]
    pooled: dict[str, list[float]] = {label: [] for label, _ in paths}
    round_p99: dict[str, list[float]] = {label: [] for label, _ in paths}
    for _ in range(rounds):
        for label, bare in paths:
            lat = _latencies(*run_against_child(seconds, bare=bare))
            pooled[label] += lat
            round_p99[label].append(float(np.percentile(lat, 99)))
    rows = []
    stats = {}
    ratios = [a / b for a, b in zip(*round_p99.values(), strict=True)]
    for label, _ in paths:
        lat = np.array(pooled[label])
        p50, p90, p99 = np.percentile(lat, [50, 90, 99])
        ratio = p99 / np.percentile(pooled[paths[1][0]], 99)
        rows.append([label, len(lat), round(p50, 4), round(p90, 4), round(p99, 4),
                     round(lat.max(), 4), f"{100 * np.mean(lat > 1.0):.1f} %", round(ratio, 2)])
        stats[label] = (lat, p50, p99)
    lat, p50, p99 = stats[rows[0][0]]
    chart = _chart(lat, "tracker_latency")
    verdict = "PASS" if p99 < TARGET_P99_MS else "FAIL"
    ratio = rows[0][-1]
    write_results(
        "tracker_latency",
        ["path", "samples", "p50 ms", "p90 ms", "p99 ms", "max ms", "over 1 ms", "p99 / peer"],
        rows,
        title="Tracker latency, simulator write -> client Sample, loopback, 80 Hz, 3 sensors",
        notes=[f"target p99 < {TARGET_P99_MS} ms: {verdict}",
               f"target p99 within {TARGET_RATIO}x of the peer's: "
               f"{'met' if ratio <= TARGET_RATIO else 'NOT met'} ({ratio:.2f}x; per round "
               f"{', '.join(f'{r:.2f}' for r in ratios)})",
               "the peer row is the same harness with no protocol at all: what this machine's "
               "scheduler and loopback allow",
               f"{rounds} rounds of {seconds:g} s, each ours then the peer's, pooled",
               "writer in a separate process (spawn), both on time.monotonic()",
               f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores",
               *([f"chart: {chart}"] if chart else [])],
        extra={"p50_ms": p50, "p99_ms": p99, "target_p99_ms": TARGET_P99_MS,
               "peer_p99_ms": stats[rows[1][0]][2], "p99_ratio": ratio,
               "target_ratio": TARGET_RATIO})
