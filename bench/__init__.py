"""Benchmarks: each `bench_*.py` has `run(quick: bool) -> None`, writing under bench/results/."""
