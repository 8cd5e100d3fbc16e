"""Logging cost (pytest-benchmark): a long Kepler run (Stormer-Verlet, h = 1e-3) logged and not, interleaved.

    pytest tests/benchmarks/test_log_bench.py --benchmark-enable              # 10^5 steps
    pytest tests/benchmarks/test_log_bench.py -m slow --benchmark-enable      # 10^6 steps

Each round runs the suite unlogged, with the default log (exact states in blocks, display channels within
the budget) and with ``log_every=1`` (every step on the display channels), interleaved over ``ROUNDS``
rounds after a compiling run; each variant's minimum is kept.  ``extra_info`` records the overhead of each
log as a fraction of the unlogged run (integration and metrics), the file sizes, the display messages per
second of the ``log_every=1`` log, and the time ``geomint view`` takes to convert the default log.
Timings are not asserted; the logs are checked to hold every exact state.
"""

import time

import numpy as np
import pytest

from suites import kepler
from suites.harness import log_mcap, runner, viewer

ROUNDS = 5


def _timed(suite, steps, log_dir=None, log_every=None):
    t0 = time.perf_counter()
    result = runner.run_one(suite, "stormer-verlet", 1e-3, steps, log_dir=log_dir, log_every=log_every)
    return time.perf_counter() - t0, result


@pytest.mark.parametrize("steps", [100_000, pytest.param(1_000_000, marks=pytest.mark.slow)], ids=["1e5", "1e6"])
def test_logging_overhead(benchmark, tmp_path, steps):
    suite = kepler.make()
    _timed(suite, steps)  # compiles
    times = {"unlogged": [], "default": [], "every_step": []}
    logs = {}
    for k in range(ROUNDS):
        times["unlogged"].append(_timed(suite, steps)[0])
        for variant, every in (("default", None), ("every_step", 1)):
            wall, result = _timed(suite, steps, tmp_path / f"{variant}{k}", every)
            times[variant].append(wall)
            logs[variant] = result.log_path
    best = {k: min(v) for k, v in times.items()}
    record = log_mcap.read_run(logs["default"])
    np.testing.assert_array_equal(record.steps, np.arange(steps + 1))
    assert len(record.display_steps) <= log_mcap.DISPLAY_BUDGET + 1
    every = log_mcap.inspect_log(logs["every_step"])
    display_messages = every["messages"] - sum(c["messages"] for c in every["channels"] if c["topic"].endswith("/state"))
    t0 = time.perf_counter()
    viewer.convert(logs["default"], tmp_path / "view.rrd")
    view_s = time.perf_counter() - t0
    benchmark.extra_info.update({
        "steps": steps, **{f"{k}_s": v for k, v in best.items()},
        "default_overhead": (best["default"] - best["unlogged"]) / best["unlogged"],
        "every_step_overhead": (best["every_step"] - best["unlogged"]) / best["unlogged"],
        "default_bytes": logs["default"].stat().st_size, "every_step_bytes": logs["every_step"].stat().st_size,
        "every_step_display_messages_per_s": display_messages / (best["every_step"] - best["unlogged"]),
        "view_convert_s": view_s,
    })
    benchmark.pedantic(_timed, args=(suite, steps, tmp_path / "timed"), rounds=1, iterations=1)
