"""The benchmark matrix (suites/bench.py): suite x integrator x setting, warm, accuracy beside speed.

    geomint bench [--quick] [--json PATH]
    pytest tests/benchmarks/test_matrix_bench.py --benchmark-enable [-m quick | -m ""]

Each case compiles once, then is timed; ``extra_info`` records the schema, the setting, the compile
time and the suite's summary metrics (``accuracy``).  After timing each case checks what the accuracy
tests establish, so a fast wrong answer does not pass as a benchmark: every metric finite, energy
resolved, quadratic invariants kept by the symplectic methods, SO(3) kept by the group methods.
"""

import math

import pytest

import integrators
from integrators import integrate
from suites import SUITES
from suites.bench import MATRIX, SCHEMA


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=pytest.mark.quick if c.quick else pytest.mark.slow)
                                  for c in MATRIX])
def test_matrix(benchmark, case):
    suite = SUITES[case.suite].make()
    method = integrators.get(case.integrator, **suite.options_for(case.integrator))
    problem = suite.problem_for(method)
    first = integrate(method, problem, suite.state0, case.h, case.steps)  # compiles
    traj = benchmark.pedantic(integrate, args=(method, problem, suite.state0, case.h, case.steps), rounds=3,
                              iterations=1)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    summary["newton_iterations_mean"] = float(traj.iterations.mean())
    benchmark.extra_info.update({"schema": SCHEMA, "suite": case.suite, "integrator": case.integrator, "h": case.h,
                                 "steps": case.steps, "compile_time_s": first.compile_time_s,
                                 "error_metric": suite.error_metric, "accuracy": summary})
    assert all(math.isfinite(v) for v in summary.values()), summary
    assert summary.get("max_rel_energy_error", 0.0) < 5e-2
    if method.symplectic:
        for key in ("max_angular_momentum_error", "max_rel_casimir_error", "max_rel_angular_momentum_error"):
            assert summary.get(key, 0.0) < 1e-10, (key, summary[key])
    if method.on_group:
        assert summary["max_orthogonality_error"] < 1e-13
