"""Guessing the control token by timing: how long the server's check takes for guesses that
share nothing, all but the last character, or nothing of the real token's length.

An attacker who can time `tokens_match` finely could, with a naive comparison, find the token
one character at a time. The check compares SHA-256 digests with `hmac.compare_digest`, so
every guess should cost the same; this bench measures it (median of many rounds, sampled in
turn so that a busy spell of the machine falls on every guess alike) and records the largest
relative difference in the reliability table.
"""

from __future__ import annotations

import statistics
import time


def _ns_per_call(fn, calls: int) -> float:
    t = time.perf_counter_ns()
    for _ in range(calls):
        fn()
    return (time.perf_counter_ns() - t) / calls


def run(quick: bool) -> None:
    """Time the token check for each kind of guess; write the table and a reliability row."""
    from bench.bench_reliability import record
    from bench.results import write_results
    from server.tokens import new_token, tokens_match

    token = new_token()
    guesses = {
        "right token": token,
        "first character wrong": ("A" if token[0] != "A" else "B") + token[1:],
        "last character wrong": token[:-1] + ("A" if token[-1] != "A" else "B"),
        "one character short": token[:-1],
        "16 characters": token[:16],
        "10x as long": token * 10,
    }
    rounds, calls = (60, 500) if quick else (300, 2000)
    samples: dict[str, list[float]] = {k: [] for k in guesses}
    for _ in range(rounds):
        for name, guess in guesses.items():
            samples[name].append(_ns_per_call(lambda g=guess: tokens_match(g, token), calls))
    medians = {k: statistics.median(v) for k, v in samples.items()}
    same_length = [medians[k] for k in ("first character wrong", "last character wrong",
                                        "right token")]
    spread = (max(same_length) - min(same_length)) / min(same_length)
    rows = [(name, len(guess), round(medians[name], 1),
             round(medians[name] / medians["first character wrong"], 3))
            for name, guess in guesses.items()]
    write_results(
        "token_timing", ["guess", "characters", "median ns", "vs first character wrong"], rows,
        title="Control token check: time per guess",
        notes=[f"{rounds} rounds of {calls} calls per guess, sampled in turn",
               f"same-length guesses differ by {spread:.1%} at most (the digests are "
               "compared whole; a longer guess costs only its own hashing)"],
        extra={"spread_same_length": spread})
    record("security", "control token guessed by timing", rounds * calls * len(guesses),
           f"same-length guesses (first or last character wrong, right) within {spread:.1%} "
           "of each other (SHA-256 digests compared with hmac.compare_digest); a longer guess "
           "costs only its hashing", ok=spread < 0.05, source="bench/bench_token_timing.py",
           spread=spread)
