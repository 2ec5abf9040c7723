"""Soak: 16 displays + 4 monitors at 80 Hz, 10 min (--quick 30 s): skips, latency, memory, CPU."""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import time

import numpy as np

RATE = 80.0
DISPLAYS, MONITORS = 16, 4
CLIENT_PROCESSES = 2
FULL_S, QUICK_S = 600.0, 30.0
BASELINE_S = 10.0
WARMUP_S = 3.0


def _chassis_process(port_out, stop) -> None:  # noqa: ANN001 - mp pipes and events
    from simulators.chassis import SimulatedChassis

    async def main() -> None:
        chassis = SimulatedChassis("walk", rate_hz=RATE)
        port_out.send(await chassis.start("127.0.0.1", 0))
        while not stop.is_set():
            await asyncio.sleep(0.05)
        await chassis.close()

    asyncio.run(main())


def _server_process(tracker: str, port_out, stop, counters_out) -> None:  # noqa: ANN001
    from server.app import ServerApp
    from server.config import ServerConfig

    async def main() -> None:
        cfg = ServerConfig(tracker=tracker, listen="127.0.0.1:0", status_interval_s=1.0,
                           mapping={"mode_button_mask": 0, "freeze_button_mask": 0})
        app = ServerApp(cfg)
        await app.start()
        port_out.send(app.port)
        while not stop.is_set():
            await asyncio.sleep(0.05)
        c, b = app.counters, app.broadcaster.counters
        counters_out.send({"frames": c.frames, "lost_frames": c.lost_frames,
                           "superseded": c.superseded, "frame_errors": c.frame_errors,
                           "replaced": b.frames_replaced, "malformed": b.malformed,
                           "connections": b.connections, "samples": c.samples})
        await app.stop()

    asyncio.run(main())


def _clients_process(url: str, displays: int, monitors: int, start, stop, out) -> None:  # noqa: ANN001
    """`displays` reporting displays and `monitors` monitors; sends back what each received."""
    from tests.display_probe import DisplayProbe

    async def main() -> None:
        probes = [DisplayProbe(url, f"soak-d{i}", report=True, keep_frames=1_000_000)
                  for i in range(displays)]
        probes += [DisplayProbe(url, f"soak-m{i}", role="monitor") for i in range(monitors)]
        for p in probes:
            await p.connect(timeout=20)
        while not start.is_set():
            await asyncio.sleep(0.02)
        for p in probes:  # the measured window starts now
            p.state.frames.clear()
            p.state.frame_ids.clear()
            p.state.statuses.clear()
        latencies: list[float] = []
        in_server: list[float] = []
        while not stop.is_set():
            await asyncio.sleep(0.5)
            for p in probes[:displays]:
                latencies += [f.latency_ms for f in p.state.frames]
                in_server += [(f.frame.sent_time - f.frame.sensor_time) * 1000.0
                              for f in p.state.frames]
                p.state.frames.clear()
        result = {"ids": [list(p.state.frame_ids) for p in probes[:displays]],
                  "statuses": [len(p.state.statuses) for p in probes[displays:]],
                  "errors": sum(len(p.state.errors) for p in probes),
                  "mismatched": sum(p.state.mismatched for p in probes),
                  "latency": latencies, "in_server": in_server}
        for p in probes:
            await p.close()
        out.send(result)

    asyncio.run(main())


def _proc_sample(pid: int) -> tuple[float, int]:
    """(CPU seconds user+system, RSS bytes) of a process."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    with open(f"/proc/{pid}/statm") as f:
        rss = int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    return cpu, rss


def soak(duration_s: float, baseline_s: float = BASELINE_S) -> dict:
    """Run the soak and return its figures (see `run`)."""
    ctx = mp.get_context("spawn")
    stop_all = ctx.Event()
    port_rx, port_tx = ctx.Pipe(False)
    chassis = ctx.Process(target=_chassis_process, args=(port_tx, stop_all), daemon=True)
    chassis.start()
    tracker = f"tcp://127.0.0.1:{port_rx.recv()}"
    cnt_rx, cnt_tx = ctx.Pipe(False)
    server = ctx.Process(target=_server_process, args=(tracker, port_tx, stop_all, cnt_tx),
                         daemon=True)
    server.start()
    url = f"ws://127.0.0.1:{port_rx.recv()}"
    time.sleep(WARMUP_S)
    # Baseline: the server with no screen at all.
    cpu0, _ = _proc_sample(server.pid)
    time.sleep(baseline_s)
    cpu1, _ = _proc_sample(server.pid)
    base_cpu = (cpu1 - cpu0) / baseline_s
    start, stop = ctx.Event(), ctx.Event()
    clients, pipes = [], []
    per = [(DISPLAYS // CLIENT_PROCESSES, MONITORS // CLIENT_PROCESSES)] * CLIENT_PROCESSES
    for d, m in per:
        rx, tx = ctx.Pipe(False)
        p = ctx.Process(target=_clients_process, args=(url, d, m, start, stop, tx), daemon=True)
        p.start()
        clients.append(p)
        pipes.append(rx)
    time.sleep(WARMUP_S + 2.0)  # connected and warm
    start.set()
    t0 = time.monotonic()
    series = []
    cpu_start, rss_start = _proc_sample(server.pid)
    clients_cpu0 = sum(_proc_sample(p.pid)[0] for p in clients)
    while (now := time.monotonic()) - t0 < duration_s:
        time.sleep(min(1.0, duration_s - (now - t0)))
        cpu, rss = _proc_sample(server.pid)
        series.append((time.monotonic() - t0, cpu, rss))
    cpu_end, rss_end = _proc_sample(server.pid)
    clients_cpu = (sum(_proc_sample(p.pid)[0] for p in clients) - clients_cpu0)
    elapsed = time.monotonic() - t0
    stop.set()
    results = [rx.recv() for rx in pipes]
    for p in clients:
        p.join(30)
    stop_all.set()
    counters = cnt_rx.recv()
    server.join(30)
    chassis.join(30)

    skipped, received = [], []
    for r in results:
        for ids in r["ids"]:
            if not ids:
                skipped.append(int(elapsed * RATE))
                received.append(0)
                continue
            span = ids[-1] - ids[0] + 1
            skipped.append(span - len(set(ids)))
            received.append(len(ids))
    lat = np.array([x for r in results for x in r["latency"]])
    in_server = np.array([x for r in results for x in r["in_server"]])
    t, cpu, rss = (np.array(v) for v in zip(*series, strict=True))
    rate_cpu = np.diff(cpu) / np.diff(t)
    slope = float(np.polyfit(t, rss, 1)[0]) if len(t) > 2 else 0.0
    clients_n = DISPLAYS + MONITORS
    load_cpu = (cpu_end - cpu_start) / elapsed
    return {
        "duration_s": elapsed, "displays": DISPLAYS, "monitors": MONITORS,
        "frames_per_display_per_s": float(np.mean(received)) / elapsed,
        "skipped_total": int(sum(skipped)), "received_total": int(sum(received)),
        "skipped_max": int(max(skipped)),
        "skipped_fraction": float(sum(skipped) / max(1, sum(skipped) + sum(received))),
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p99_ms": float(np.percentile(lat, 99)),
        "latency_max_ms": float(lat.max()),
        "in_server_p50_ms": float(np.percentile(in_server, 50)),
        "in_server_p99_ms": float(np.percentile(in_server, 99)),
        "client_processes_cpu": clients_cpu / elapsed,
        "load_average": os.getloadavg()[0],
        "rss_start_mb": rss_start / 1e6, "rss_end_mb": rss_end / 1e6,
        "rss_slope_mb_per_h": slope * 3600 / 1e6,
        "server_cpu_idle": base_cpu, "server_cpu_loaded": load_cpu,
        "cpu_per_client_pct": 100.0 * (load_cpu - base_cpu) / clients_n,
        "statuses_per_monitor_per_s": float(np.mean([s for r in results
                                                     for s in r["statuses"]])) / elapsed,
        "errors": sum(r["errors"] for r in results),
        "mismatched": sum(r["mismatched"] for r in results),
        "server": counters, "series": (t.tolist(), rate_cpu.tolist(), (rss / 1e6).tolist()),
        "latencies": lat,
    }


def _chart(fig_data: dict, path) -> None:  # noqa: ANN001
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, cpu, rss = fig_data["series"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    axes[0].plot(t, rss)
    axes[0].set_xlabel("s")
    axes[0].set_ylabel("server RSS, MB")
    axes[0].set_title("server memory")
    axes[1].plot(t[1:], np.array(cpu) * 100)
    axes[1].set_xlabel("s")
    axes[1].set_ylabel("server CPU, % of a core")
    axes[1].set_title(f"server CPU ({DISPLAYS} displays + {MONITORS} monitors)")
    lat = fig_data["latencies"]
    axes[2].hist(lat, bins=100, log=True)
    axes[2].axvline(fig_data["latency_p99_ms"], color="r", label="p99")
    axes[2].set_xlabel("ms, tracker packet at server -> frame decoded at screen")
    axes[2].set_title("latency")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(quick: bool) -> None:
    """One soak (30 s with --quick, 10 min otherwise); table, chart and reliability record."""
    from bench.bench_reliability import record
    from bench.results import results_dir, write_results

    duration = float(os.environ.get("HYPERCAVE_SOAK_S", QUICK_S if quick else FULL_S))
    r = soak(duration, baseline_s=5.0 if quick else BASELINE_S)
    _chart(r, results_dir() / "soak.png")
    s = r["server"]
    rows = [
        ["duration", f"{r['duration_s']:.0f} s"],
        ["frames per display", f"{r['frames_per_display_per_s']:.1f} /s (target 80)"],
        ["frames skipped (all displays)",
         f"{r['skipped_total']} ({100 * r['skipped_fraction']:.3f} %), worst display "
         f"{r['skipped_max']}"],
        ["latency p50 / p99 / max", f"{r['latency_p50_ms']:.2f} / {r['latency_p99_ms']:.2f} / "
         f"{r['latency_max_ms']:.1f} ms"],
        ["  of which in the server p50 / p99", f"{r['in_server_p50_ms']:.2f} / "
         f"{r['in_server_p99_ms']:.2f} ms (packet arrival -> frame encoded)"],
        ["client processes' CPU", f"{100 * r['client_processes_cpu']:.0f} % of a core "
         f"({DISPLAYS + MONITORS} probes decoding and reporting every frame)"],
        ["load average (1 min) at the end", f"{r['load_average']:.2f} on {os.cpu_count()} cores"],
        ["server RSS start -> end", f"{r['rss_start_mb']:.1f} -> {r['rss_end_mb']:.1f} MB "
         f"(trend {r['rss_slope_mb_per_h']:+.1f} MB/h)"],
        ["server CPU idle / loaded", f"{100 * r['server_cpu_idle']:.1f} % / "
         f"{100 * r['server_cpu_loaded']:.1f} % of a core"],
        ["server CPU per client", f"{r['cpu_per_client_pct']:.2f} % of a core"],
        ["status per monitor", f"{r['statuses_per_monitor_per_s']:.2f} /s"],
        ["server frames / lost / superseded", f"{s['frames']} / {s['lost_frames']} / "
         f"{s['superseded']}"],
        ["errors / mismatched at screens", f"{r['errors']} / {r['mismatched']}"],
    ]
    write_results("soak", ["figure", "value"], rows,
                  title=f"Soak: {DISPLAYS} displays + {MONITORS} monitors at 80 Hz, tesseract "
                        f"projection, chassis over TCP (3 processes + {CLIENT_PROCESSES} client "
                        "processes on this machine)",
                  notes=["latency: the server's tracker packet arrival to the frame decoded "
                         "at the screen (same clock)", "chart: soak.png"])
    flat = abs(r["rss_end_mb"] - r["rss_start_mb"]) < 20
    ok = (flat and r["errors"] == 0 and r["mismatched"] == 0 and s["frame_errors"] == 0
          and r["skipped_fraction"] < 0.01)
    record("load", f"soak: {DISPLAYS} displays + {MONITORS} monitors at 80 Hz",
           r["received_total"],
           f"{r['duration_s']:.0f} s: {r['frames_per_display_per_s']:.1f} frames/s per display, "
           f"{r['skipped_total']} skipped ({100 * r['skipped_fraction']:.3f} %), latency p99 "
           f"{r['latency_p99_ms']:.1f} ms ({r['in_server_p99_ms']:.1f} ms of it in the server), "
           f"server RSS {r['rss_start_mb']:.0f} -> "
           f"{r['rss_end_mb']:.0f} MB, CPU {r['cpu_per_client_pct']:.2f} % of a core per "
           f"client, {r['errors']} errors (tried: frames delivered to displays)",
           ok=ok, source="bench/bench_soak.py" + (" --quick" if quick else ""))
