"""Simulator schedule: send jitter vs the ideal 80 Hz grid (p99 < 1 ms), 60 s count 4800 +- 2."""

from __future__ import annotations

import os

import numpy as np

TARGET_P99_MS = 1.0
RATE_HZ = 80.0


def _measure(seconds: float, spin_s: float) -> dict:
    from bench.bench_tracker_latency import run_against_child

    got, sends = run_against_child(seconds + 0.5, RATE_HZ, spin_s)
    t_send = np.array([s[1] for s in sends])
    due = np.array([s[2] for s in sends])
    # The ideal grid: first due time plus k / rate (the ticker never re-anchors without faults).
    k = np.rint((due - due[0]) * RATE_HZ)
    ideal = due[0] + k / RATE_HZ
    jitter_ms = (t_send - ideal) * 1e3
    window = (t_send >= t_send[0]) & (t_send < t_send[0] + seconds)
    return {"count": int(window.sum()), "expected": int(round(seconds * RATE_HZ)),
            "jitter": jitter_ms, "received": len(got)}


def _bare_ticker(seconds: float) -> np.ndarray:
    """The machine's own jitter: the same Ticker in this process, no sockets, no encoding."""
    import asyncio
    import time

    from simulators.schedule import Ticker

    async def main() -> np.ndarray:
        ticker = Ticker(RATE_HZ)
        late = []
        while time.monotonic() - ticker.t0 < seconds:
            due = await ticker.wait()
            late.append((time.monotonic() - due) * 1e3)
        return np.array(late)

    return asyncio.run(main())


def run(quick: bool) -> None:
    """Count and jitter of the chassis' data packets, with and without the final spin."""
    from bench.results import results_dir, write_results

    seconds = 5.0 if quick else 60.0
    cases = [("sleep + 1.5 ms spin (default)", 0.0015, seconds),
             ("asyncio.sleep only", 0.0, min(seconds, 10.0))]
    rows, extra, series = [], {}, {}
    for label, spin, secs in cases:
        m = _measure(secs, spin)
        j = m["jitter"]
        p50, p99 = np.percentile(j, [50, 99])
        ok_count = abs(m["count"] - m["expected"]) <= 2
        rows.append([label, secs, m["count"], f"{m['expected']} +- 2", "yes" if ok_count else "NO",
                     round(p50, 4), round(p99, 4), round(j.max(), 4)])
        extra[label] = {"count": m["count"], "p99_ms": p99}
        series[label] = j
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.2))
        for label, j in series.items():
            ax.hist(j, bins=80, alpha=0.6, label=label)
        ax.axvline(TARGET_P99_MS, color="r", ls="--", label="p99 target")
        ax.set_xlabel("send time - ideal grid time, ms")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
        fig.tight_layout()
        chart = results_dir() / "sim_schedule.png"
        fig.savefig(chart, dpi=100)
        plt.close(fig)
    except ImportError:
        chart = None
    bare_s = min(seconds, 10.0)
    j = _bare_ticker(bare_s)
    p50, p99 = np.percentile(j, [50, 99])
    rows.append(["peer: bare Ticker, no sockets", bare_s, len(j), "-", "-", round(p50, 4),
                 round(p99, 4), round(j.max(), 4)])
    extra["bare"] = {"p99_ms": p99}
    default_p99 = rows[0][6]
    write_results(
        "sim_schedule",
        ["schedule", "seconds", "packets", "expected", "count ok", "jitter p50 ms",
         "jitter p99 ms", "jitter max ms"], rows,
        title=f"Simulated chassis schedule at {RATE_HZ:g} Hz (monotonic grid)",
        notes=[f"target jitter p99 < {TARGET_P99_MS} ms (default schedule): "
               f"{'PASS' if default_p99 < TARGET_P99_MS else 'FAIL'}",
               "jitter = time.monotonic() at the socket write - ideal grid time; the peer row "
               "is the scheduler alone (what this machine allows)",
               "share of sends over 1 ms late (default schedule): "
               f"{100 * np.mean(series[cases[0][0]] > 1.0):.1f} %",
               f"load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores",
               *([f"chart: {chart.name}"] if chart else [])],
        extra=extra)
