"""Mapping cost per sample (target < 20 us) and One-Euro lag against residual jitter at 80 Hz."""

from __future__ import annotations

import gc
import math
import statistics
import time

import numpy as np

from bench.results import results_dir, write_results
from bench.timing import best_of
from server.mapping import (
    Mapper,
    MappingConfig,
    OneEuroConfig,
    PositionFilter,
    TransportedFrame,
    orthonormality_error,
)
from server.tracking.sample import Sample, SensorPose

RATE_HZ = 80.0
NOISE_M = 1e-3  # Gaussian, per axis, independent per sample: the simulator's --noise model
HOME = np.array([0.0, 1.6, 0.0])


def walk_samples(n: int, noise_m: float = NOISE_M, seed: int = 0) -> list[Sample]:
    """n samples at 80 Hz of a head walking loops through the CAVE and hands gesturing."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    head = np.stack([1.2 * np.sin(0.31 * t), 1.6 + 0.03 * np.sin(1.9 * t),
                     1.2 * np.sin(0.23 * t + 1.0)], axis=1)
    spread = 0.3 + 0.2 * np.sin(0.7 * t)
    turn = 0.8 * np.sin(0.4 * t)
    line = np.stack([np.cos(turn), 0.2 * np.sin(0.9 * t), -np.sin(turn)], axis=1)
    centre = head + np.array([0.0, -0.4, -0.3])
    left = centre - line * spread[:, None]
    right = centre + line * spread[:, None]
    q = np.array([1.0, 0.0, 0.0, 0.0])
    out = []
    for k in range(n):
        noise = rng.normal(0.0, noise_m, (3, 3)) if noise_m else np.zeros((3, 3))
        out.append(Sample(t[k], t[k], k % 65536, 0, (
            SensorPose(2, head[k] + noise[0], q), SensorPose(3, left[k] + noise[1], q),
            SensorPose(4, right[k] + noise[2], q))))
    return out


def time_mapper(config: MappingConfig, samples: list[Sample], gc_on: bool = False
                ) -> list[float]:
    """Microseconds per `Mapper.update`, one figure per sample (after a warm-up pass).

    The garbage collector is off while timing unless gc_on, as timeit does: its full passes
    over everything the process holds (here the 10^5 samples themselves) land on whichever
    update happens to trigger them.
    """
    mapper = Mapper(config)
    for s in samples[:200]:
        mapper.update(s)
    mapper = Mapper(config)
    clock = time.perf_counter_ns
    costs = []
    was_on = gc.isenabled()
    if not gc_on:
        gc.disable()
    try:
        for s in samples:
            t0 = clock()
            mapper.update(s)
            costs.append((clock() - t0) / 1000.0)
    finally:
        if was_on:
            gc.enable()
    return costs


def best_mean_us(fn, n: int, repeats: int = 5) -> float:
    """The best of `repeats` mean times of n calls of fn, in us: the cost without other load."""
    def calls() -> None:
        for _ in range(n):
            fn()

    return best_of(calls, repeats) / n * 1e6


def cost_table(quick: bool) -> None:
    """Cost per sample for the default, filtered and predicted configurations."""
    n = 4000 if quick else 20000
    repeats = 3 if quick else 5
    samples = walk_samples(n)
    configs = {
        "default (no filter)": MappingConfig(),
        "One-Euro on": MappingConfig(filter=OneEuroConfig(enabled=True)),
        "One-Euro + 20 ms lead": MappingConfig(filter=OneEuroConfig(enabled=True), lead_s=0.02),
        "slice mode": MappingConfig(mode="slice"),
    }
    rows = []
    for name, cfg in configs.items():
        runs = [time_mapper(cfg, samples) for _ in range(repeats)]
        best = min(statistics.fmean(r) for r in runs)
        pooled = sorted(c for r in runs for c in r)
        with_gc = sorted(time_mapper(cfg, samples, gc_on=True))
        rows.append([name, n * repeats, best, pooled[len(pooled) // 2],
                     pooled[int(0.99 * len(pooled))], statistics.fmean(with_gc),
                     with_gc[int(0.99 * len(with_gc))], "< 20 us",
                     "yes" if pooled[len(pooled) // 2] < 20 else "NO"])
    # the parts: transport of the frame alone, and building the output alone
    frame = TransportedFrame()
    ns = [tuple(v) for v in np.array([
        [math.sin(0.01 * k) * 0.6, math.sin(0.01 * k) * 0.8, 0.0, math.cos(0.01 * k)]
        for k in range(n)]).tolist()]
    it = iter(ns * repeats)
    blank = [math.nan] * 4 + ["", ""]
    rows.append(["part: frame transport step", n * repeats,
                 best_mean_us(lambda: frame.move_to(next(it)), n, repeats), *blank])
    mapper = Mapper()
    mapper.update(samples[0])
    rows.append(["part: building the output", n * repeats,
                 best_mean_us(mapper.output, n, repeats), *blank])
    write_results(
        "mapping_cost", ["configuration", "samples", "best mean us", "p50 us", "p99 us",
                         "mean us, gc on", "p99 us, gc on", "target", "met (p50)"], rows,
        title="Mapping cost per sample (Mapper.update, 3 sensors, 80 Hz walk with 1 mm noise)",
        notes=["best mean: the lowest of the runs' mean cost with the garbage collector off "
               "(the code's own cost; the machine is 2 cores shared with other work); p50 and "
               "p99 over every sample of every run; 'gc on': one more run with it on",
               "parts: TransportedFrame.move_to alone; Mapper.output (View4 + MappingOutput)"])


def lag_and_jitter(cfg: OneEuroConfig, lead_s: float, seconds: float, seed: int
                   ) -> tuple[float, float, float]:
    """(lag ms, residual jitter mm, moving RMS error mm) of one filter setting on one axis.

    Jitter: std of the output around the truth while the sensor is still (after settling).
    Lag: the delay tau that best aligns the output with the truth on a sway of 0.3 m at 0.5 Hz
    (peak 0.94 m/s, a person leaning and stepping); negative when prediction leads.
    """
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    f = PositionFilter(cfg, lead_s)
    still = HOME[0] + rng.normal(0.0, NOISE_M, n)
    out = np.array([f.update(t[k], still[k], 0.0, 0.0)[0] for k in range(n)])
    jitter = float(np.std(out[n // 4:] - HOME[0]))
    f.reset()
    amp, freq = 0.3, 0.5
    truth = amp * np.sin(2 * np.pi * freq * t)
    noisy = truth + rng.normal(0.0, NOISE_M, n)
    out = np.array([f.update(t[k], noisy[k], 0.0, 0.0)[0] for k in range(n)])
    keep = slice(n // 4, n)
    taus = np.linspace(-0.1, 0.3, 801)
    errs = [np.sqrt(np.mean((out[keep] - amp * np.sin(2 * np.pi * freq * (t[keep] - tau))) ** 2))
            for tau in taus]
    best = int(np.argmin(errs))
    rms = float(np.sqrt(np.mean((out[keep] - truth[keep]) ** 2)))
    return 1000.0 * float(taus[best]), 1000.0 * jitter, 1000.0 * rms


def filter_sweep(quick: bool) -> None:
    """The One-Euro trade-off: lag against residual jitter for a sweep of its parameters."""
    seconds = 20.0 if quick else 60.0
    cutoffs = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
    betas = (0.0, 2.0, 8.0, 32.0, 128.0)
    rows = []
    raw = lag_and_jitter(OneEuroConfig(enabled=False), 0.0, seconds, 1)
    rows.append(["off", "", "", 0, *raw])
    curves: dict[float, list[tuple[float, float, float]]] = {}
    for beta in betas:
        for fc in cutoffs:
            cfg = OneEuroConfig(enabled=True, min_cutoff_hz=fc, beta=beta)
            lag, jitter, rms = lag_and_jitter(cfg, 0.0, seconds, 1)
            rows.append(["on", fc, beta, 0, lag, jitter, rms])
            curves.setdefault(beta, []).append((lag, jitter, fc))
    leads = (0.005, 0.01, 0.02)
    lead_points = []
    default = OneEuroConfig(enabled=True)
    for lead in leads:
        lag, jitter, rms = lag_and_jitter(default, lead, seconds, 1)
        rows.append(["default + lead", default.min_cutoff_hz, default.beta, lead * 1000, lag,
                     jitter, rms])
        lead_points.append((lag, jitter, lead))
    write_results(
        "mapping_filter", ["filter", "min_cutoff Hz", "beta", "lead ms", "lag ms",
                           "jitter mm", "moving RMS mm"], rows,
        title=f"One-Euro at {RATE_HZ:.0f} Hz: lag vs residual jitter "
              f"({NOISE_M * 1000:.0f} mm Gaussian noise per axis)",
        notes=["jitter: std of the output of a still sensor; lag: best-aligning delay on a "
               "0.3 m, 0.5 Hz sway (peak 0.94 m/s); d_cutoff 1 Hz",
               "beta 0 is a first-order low-pass: lag = atan(f / fc) / (2 pi f), 148 ms at 1 Hz",
               "filter off by default; when on, defaults min_cutoff 0.5 Hz, beta 32 /m; a lead "
               "(prediction at the filtered velocity) buys lag back at the cost of jitter",
               "chart: mapping_filter.png"])
    chart(raw, curves, lead_points)


def chart(raw: tuple[float, float, float], curves: dict, lead_points: list) -> None:
    """Jitter (mm) against lag (ms), one curve per beta, min_cutoff marked on each point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    for beta, pts in curves.items():
        lags, jitters, fcs = zip(*pts, strict=True)
        ax.plot(lags, jitters, "o-", label=f"beta = {beta:g} /m")
        for x, y, fc in pts:
            ax.annotate(f"{fc:g}", (x, y), textcoords="offset points", xytext=(4, 3), fontsize=7)
    ax.plot([raw[0]], [raw[1]], "ks", label="filter off")
    if lead_points:
        lags, jitters, leads = zip(*lead_points, strict=True)
        ax.plot(lags, jitters, "x--", color="grey",
                label="default (0.5 Hz, beta 32) + lead 5 / 10 / 20 ms")
    ax.set_xlabel("lag on a 0.5 Hz, 0.3 m sway (ms)")
    ax.set_ylabel("residual jitter, still sensor (mm, std)")
    ax.set_yscale("log")
    ax.set_title(f"One-Euro filter at {RATE_HZ:.0f} Hz, {NOISE_M * 1000:.0f} mm noise: "
                 "labels are min_cutoff (Hz)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(results_dir() / "mapping_filter.png", dpi=120)
    plt.close(fig)


def long_chain(quick: bool) -> None:
    """Orthonormality of one frame after a long random walk (10^7 steps in the full run)."""
    steps = 100_000 if quick else 10_000_000
    rng = np.random.default_rng(5)
    radius = 3.0 / math.pi
    frame = TransportedFrame()
    p = np.zeros(3)
    worst = 0.0
    t0 = time.perf_counter()
    chunk = 100_000
    for start in range(0, steps, chunk):
        m = min(chunk, steps - start)
        path = p + np.cumsum(rng.normal(0.0, 0.02, (m, 3)), axis=0)
        p = path[-1]
        r = np.linalg.norm(path, axis=1, keepdims=True)
        ns = np.hstack([np.sin(r / radius) * path / r, np.cos(r / radius)])
        for v in ns.tolist():
            frame.move_to(tuple(v))
        worst = max(worst, orthonormality_error(frame.as_array()))
    elapsed = time.perf_counter() - t0
    write_results(
        "mapping_orthonormality", ["steps", "worst ||F F^T - I||", "target", "seconds",
                                   "us per step"],
        [[steps, worst, "< 1e-12", elapsed, elapsed / steps * 1e6]],
        title="One transported frame on a long random walk (2 cm steps, R = 3/pi)",
        notes=["worst over checkpoints every 10^5 steps; re-orthonormalised every 8 steps"])


def run(quick: bool) -> None:
    """All three: cost per sample, the filter sweep with its chart, the long chain."""
    cost_table(quick)
    filter_sweep(quick)
    long_chain(quick)
