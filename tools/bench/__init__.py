"""Benchmarks: each times one part of the stack against a baseline measured in the same run
(figures in BENCHMARKS.md)."""
