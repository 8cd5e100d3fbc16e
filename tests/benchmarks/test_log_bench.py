"""Logging throughput (pytest-benchmark): a Kepler run logged to MCAP, messages per second in extra_info.

    pytest tests/benchmarks/test_log_bench.py --benchmark-enable              # 10^5 steps
    pytest tests/benchmarks/test_log_bench.py -m slow --benchmark-enable      # 10^6 steps (the issue's case)

The unlogged run of the same steps is timed too, so ``log_overhead_s`` and
``messages_per_s`` (3 messages per step over the logging overhead) are the
logger's own cost.
"""

import time

import pytest

from suites import kepler
from suites.harness import log_mcap, runner


def _logged_run(tmp_path, steps):
    return runner.run_one(kepler.make(), "stormer-verlet", 1e-3, steps, log_dir=tmp_path)


@pytest.mark.parametrize("steps", [100_000, pytest.param(1_000_000, marks=pytest.mark.slow)], ids=["1e5", "1e6"])
def test_logging_throughput(benchmark, tmp_path, steps):
    suite = kepler.make()
    runner.run_one(suite, "stormer-verlet", 1e-3, steps)  # compile
    t0 = time.perf_counter()
    runner.run_one(suite, "stormer-verlet", 1e-3, steps)
    unlogged = time.perf_counter() - t0
    result = benchmark.pedantic(_logged_run, args=(tmp_path, steps), rounds=1, iterations=1)
    logged = benchmark.stats.stats.max if benchmark.stats else None
    info = log_mcap.inspect_log(result.log_path)
    assert info["messages"] == 3 * (steps + 1)
    if logged is not None:
        benchmark.extra_info.update({
            "steps": steps, "messages": info["messages"], "unlogged_s": unlogged, "log_overhead_s": logged - unlogged,
            "messages_per_s": info["messages"] / (logged - unlogged),
            "bytes": result.log_path.stat().st_size,
        })
