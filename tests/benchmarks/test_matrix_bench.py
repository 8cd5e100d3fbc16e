"""The benchmark matrix ships in the package (suites/harness/bench_matrix.py, run by `geomint bench`); the checkout's
benchmark run includes it from there."""

from suites.harness.bench_matrix import test_matrix  # noqa: F401
