"""Speed of the Lie group methods (pytest-benchmark): exp vs Cayley per step, and ensembles by vmap.

    pytest tests/benchmarks/test_lie_group_bench.py --benchmark-enable

Per-step cost is measured warm on the free rigid body and on the regular 3D
pendulum, 10^4 steps for the LGVIs and RK4; the spectral Lie group VIs take
the seed's setting (h = 0.6, 20 steps, t = 12, regular pendulum) for
N = 5, 10, 20 nodes in each chart; the HP Lie group collocation methods
the free body at h = 0.1, 1000 steps, s = 2 and 4; the ensemble case integrates N initial conditions of
the 3D pendulum at once with jax.vmap (N = 10^4 by default; 10^5 with -m slow)
and records sample-steps per second.
"""

import time

import jax
import numpy as np
import pytest

import integrators
from integrators import integrate, so3
from suites import pendulum3d, rigid_body

SUITES = {"rigid_body": (rigid_body.make, 0.1), "pendulum3d_regular": (pendulum3d.make_regular, 0.05)}


def _timed_run(benchmark, suite_name, suite, name, h, steps, rounds):
    """Compile, time ``rounds`` warm runs, record cost and accuracy; the summary metrics for the checks."""
    method = integrators.get(name)
    integrate(method, suite.problems[0], suite.state0, h, steps)  # compiles
    traj = benchmark.pedantic(integrate, args=(method, suite.problems[0], suite.state0, h, steps), rounds=rounds,
                              iterations=1)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    benchmark.extra_info.update({"suite": suite_name, "integrator": name, "h": h, "steps": steps,
                                 "per_step_us": traj.wall_time_s / steps * 1e6,
                                 "newton_iterations_mean": float(traj.iterations.mean()), **summary})
    return method, summary


@pytest.mark.parametrize("suite_name", list(SUITES))
@pytest.mark.parametrize("name", ["lgvi-exp", "lgvi-cayley", "rk4-so3"])
def test_per_step_cost(benchmark, name, suite_name):
    make, h = SUITES[suite_name]
    method, summary = _timed_run(benchmark, suite_name, make(), name, h, 10_000, rounds=3)
    if method.on_group:
        assert summary["max_orthogonality_error"] < 1e-13


@pytest.mark.parametrize("nodes", [5, 10, pytest.param(20, marks=pytest.mark.slow)])
@pytest.mark.parametrize("chart", ["exp", "cayley"])
def test_spectral_lie_per_step_cost(benchmark, chart, nodes):
    _, summary = _timed_run(benchmark, "pendulum3d_regular", pendulum3d.make_regular(),
                            f"spectral-lie-{chart}-{nodes}", 0.6, 20, rounds=5)
    assert summary["max_orthogonality_error"] < 1e-13


@pytest.mark.parametrize("stages", [2, pytest.param(4, marks=pytest.mark.slow)])
@pytest.mark.parametrize("chart", ["exp", "cayley"])
def test_hp_lie_per_step_cost(benchmark, chart, stages):
    _, summary = _timed_run(benchmark, "rigid_body", rigid_body.make(), f"hp-lie-{chart}-{stages}", 0.1, 1000,
                            rounds=3)
    assert summary["max_orthogonality_error"] < 1e-13 and summary["max_rel_casimir_error"] < 1e-13


@pytest.mark.parametrize("n_samples", [10_000, pytest.param(100_000, marks=pytest.mark.slow)], ids=["1e4", "1e5"])
def test_ensemble_throughput(benchmark, n_samples):
    method, problem, steps, h = integrators.get("lgvi-cayley"), pendulum3d.PROBLEM, 20, 0.05
    rng = np.random.default_rng(0)
    R0 = np.asarray(jax.vmap(so3.exp)(0.5 * rng.standard_normal((n_samples, 3))))
    Pi0 = rng.standard_normal((n_samples, 3)) * 0.3

    @jax.jit
    def final_states(R, Pi):
        def one(R, Pi):
            (q, p), info = integrators.solve(method, problem, (R, Pi), h, steps)
            return q[-1], p[-1], info.converged.all()
        return jax.vmap(one)(R, Pi)

    jax.block_until_ready(final_states(R0, Pi0))  # compile

    def run():
        t0 = time.perf_counter()
        out = jax.block_until_ready(final_states(R0, Pi0))
        return out, time.perf_counter() - t0

    (R, _, converged), wall = benchmark.pedantic(run, rounds=1, iterations=1)
    benchmark.extra_info.update({"samples": n_samples, "steps": steps,
                                 "sample_steps_per_s": n_samples * steps / wall})
    assert bool(np.all(converged))
    assert float(np.max(jax.vmap(so3.orthogonality_error)(R))) < 1e-13
