"""Timing helpers shared by the benchmarks (not a benchmark itself: no `bench_` prefix)."""

from __future__ import annotations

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
    """Best times of several functions sampled in turn: rounds of a few calls of each, so a
    slow spell of a shared machine falls on all of them alike and every one gets samples from
    the whole run (a short function gets more calls per round, ~`slot` seconds' worth)."""

    def __init__(self, slot: float = 0.004) -> None:
        self.slot = slot
        self.fns: dict[object, Callable[[], object]] = {}
        self.best: dict[object, float] = {}
        self.last: dict[object, object] = {}

    def add(self, key: object, fn: Callable[[], object]) -> None:
        """Time `fn` under `key` (its first call, untimed, warms it and gives its result)."""
        self.fns[key] = fn
        self.last[key] = fn()
        self.best[key] = float("inf")

    def run(self, rounds: int) -> None:
        """Sample every function `rounds` times round the list."""
        calls = {key: max(1, min(200, int(self.slot / max(best_of(fn, 2), 1e-7))))
                 for key, fn in self.fns.items()}
        for _ in range(rounds):
            for key, fn in self.fns.items():
                for _ in range(calls[key]):
                    t = time.perf_counter()
                    self.last[key] = fn()
                    self.best[key] = min(self.best[key], time.perf_counter() - t)

    def ms(self, key: object) -> float:
        """The best time of `key`'s function, in milliseconds."""
        return self.best[key] * 1e3
