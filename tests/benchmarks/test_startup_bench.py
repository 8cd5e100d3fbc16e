"""Start-up cost of the command (pytest-benchmark): ``geomint --help`` against ``import jax``, and a second cold
``geomint run kepler`` (fresh process, warm persistent compilation cache) against the first (cold cache).

    pytest tests/benchmarks/test_startup_bench.py --benchmark-enable [-m slow]

Each pair is interleaved (A, B, A, B, ... over ``ROUNDS`` rounds) and each side's minimum is recorded with
their ratio in ``extra_info``: the targets are ``--help`` at most 0.8x ``import jax`` (it needs no JAX at all)
and the warm-cache run at most 0.6x the cold one.  Timings are not asserted; each run is checked to succeed.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROUNDS = 5
GEOMINT = [sys.executable, "-m", "suites.harness.cli"]
ROOT = Path(__file__).parents[2]


def _timed(argv, env=None) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False)
    elapsed = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr[-2000:]
    return elapsed


def _interleaved(benchmark, a, b, labels):
    times = {labels[0]: [], labels[1]: []}
    for _ in range(ROUNDS):
        times[labels[0]].append(a())
        times[labels[1]].append(b())
    best = {k: min(v) for k, v in times.items()}
    benchmark.extra_info.update({f"{k}_min_s": v for k, v in best.items()})
    benchmark.extra_info["ratio"] = best[labels[0]] / best[labels[1]]
    benchmark.pedantic(a, rounds=1, iterations=1)
    return best


def test_help_against_import_jax(benchmark):
    _interleaved(benchmark, lambda: _timed([*GEOMINT, "--help"]), lambda: _timed([sys.executable, "-c", "import jax"]),
                 ("geomint_help", "import_jax"))


@pytest.mark.slow
def test_second_cold_run_with_a_warm_compile_cache(benchmark, tmp_path):
    warm = {**os.environ, "GEOMINT_CACHE_DIR": str(tmp_path / "warm")}
    _timed([*GEOMINT, "run", "kepler", "--no-log"], warm)  # fills the cache
    rounds = iter(range(ROUNDS + 1))

    def cold():
        env = {**os.environ, "GEOMINT_CACHE_DIR": str(tmp_path / f"cold{next(rounds)}")}  # a new, empty cache
        return _timed([*GEOMINT, "run", "kepler", "--no-log"], env)

    _interleaved(benchmark, lambda: _timed([*GEOMINT, "run", "kepler", "--no-log"], warm), cold,
                 ("warm_cache", "cold_cache"))
