"""`hypercave bench`: run the benchmarks in bench/ and write their tables and charts."""

from __future__ import annotations

import argparse

HELP = "run the benchmarks (tables and charts under bench/results/)"
ORDER = 90


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the bench options."""
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all); e.g. decode")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")


def available() -> dict[str, object]:
    """Benchmark name -> module, for every bench/bench_NAME.py."""
    import importlib
    import pkgutil

    import bench

    found = {}
    for info in sorted(pkgutil.iter_modules(bench.__path__), key=lambda i: i.name):
        if info.name.startswith("bench_"):
            found[info.name[len("bench_"):]] = importlib.import_module(f"bench.{info.name}")
    return found


def run(args: argparse.Namespace) -> int:
    """Run the chosen benchmarks in order; non-zero when a name is unknown or one fails."""
    import time
    import traceback

    from bench.results import results_dir

    benches = available()
    if args.list:
        for name, module in benches.items():
            doc = (module.__doc__ or "").strip().splitlines()
            print(f"{name:24s} {doc[0] if doc else ''}")
        return 0
    names = args.names or list(benches)
    unknown = [n for n in names if n not in benches]
    if unknown:
        print(f"unknown benchmark(s): {', '.join(unknown)}; known: {', '.join(benches)}")
        return 2
    failed = []
    for name in names:
        print(f"\n=== bench {name}")
        start = time.perf_counter()
        try:
            benches[name].run(quick=args.quick)
        except Exception:  # one failing benchmark must not hide the others' figures
            traceback.print_exc()
            failed.append(name)
        print(f"=== {name}: {time.perf_counter() - start:.1f} s")
    print(f"\nresults in {results_dir()}")
    if failed:
        print(f"failed: {', '.join(failed)}")
        return 1
    return 0
