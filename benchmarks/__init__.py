"""Benchmarks: `make bench` runs every bench_*.py; each writes benchmarks/results/NAME.json."""
