"""Benchmarks behind ``make bench``: each writes a JSON report under ``reports/`` (never asserted in tests)."""
