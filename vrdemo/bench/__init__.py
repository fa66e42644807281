"""Benchmarks (`vrdemo bench ...`); results go to docs/benchmarks.md, never into tests."""
