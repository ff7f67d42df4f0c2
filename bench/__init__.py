"""Benchmarks: ratios measured side by side in one run; figures recorded in bench/README.md."""
