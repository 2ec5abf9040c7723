"""Timing helpers shared by the benchmarks (not a benchmark itself: no `bench_` prefix)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeats: int = 3) -> float:
    """Best wall time of `repeats` calls of fn, seconds: the cost with the least other load."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


class RoundRobin:
    """Times of several functions sampled in turn: rounds of a few calls of each, so a slow
    spell of a shared machine falls on all of them alike and every one gets samples from the
    whole run (a short function gets more calls per round, ~`slot` seconds' worth, at most
    `most`; `slot` 0: one call each per round)."""

    def __init__(self, slot: float = 0.004, most: int = 200) -> None:
        self.slot, self.most = slot, most
        self.fns: dict[object, Callable[[], object]] = {}
        self.times: dict[object, list[float]] = {}
        self.last: dict[object, object] = {}

    def add(self, key: object, fn: Callable[[], object]) -> None:
        """Time `fn` under `key` (its first call, untimed, warms it and gives its result)."""
        self.fns[key] = fn
        self.last[key] = fn()
        self.times[key] = []

    def run(self, rounds: int) -> None:
        """Sample every function `rounds` times round the list."""
        calls = {key: 1 if self.slot <= 0 else
                 max(1, min(self.most, int(self.slot / max(best_of(fn, 2), 1e-7))))
                 for key, fn in self.fns.items()}
        for _ in range(rounds):
            for key, fn in self.fns.items():
                times = self.times[key]
                for _ in range(calls[key]):
                    t = time.perf_counter()
                    self.last[key] = fn()
                    times.append(time.perf_counter() - t)

    def ms(self, key: object) -> float:
        """The best time of `key`'s function, in milliseconds."""
        return min(self.times[key]) * 1e3

    def median_ms(self, key: object) -> float:
        """The median time of `key`'s function, in milliseconds."""
        return statistics.median(self.times[key]) * 1e3
