"""Benchmarks of the query search against naive reference implementations."""
