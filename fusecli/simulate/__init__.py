"""Simulators producing sensor logs with known truth (for tests, benchmarks and sample logs)."""
