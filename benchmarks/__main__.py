"""``make bench``: every benchmark in turn, results as JSON under benchmarks/results/."""

from __future__ import annotations

import importlib
import sys
import time

BENCHMARKS = ("bench_collectors", "bench_datasets", "bench_position", "bench_orientation",
              "bench_learning")


def main(names: list[str]) -> None:
    for name in names or BENCHMARKS:
        start = time.perf_counter()
        print(f"== {name}", flush=True)
        sys.argv = [name]  # benchmarks that parse arguments get their defaults
        importlib.import_module(f"benchmarks.{name}").main()
        print(f"== {name}: {time.perf_counter() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
