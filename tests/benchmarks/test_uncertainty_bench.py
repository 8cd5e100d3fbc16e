"""Speed of uncertainty propagation (pytest-benchmark): ensemble throughput, SO(3) transforms, case B end to end.

    pytest tests/benchmarks/test_uncertainty_bench.py --benchmark-enable [-m slow]

- Ensemble throughput (sample-steps/s): Kepler (the e = 0.6 orbit, Stormer-Verlet and Yoshida-6, vmapped over
  samples with an uncertain GM) and the LGVI on the free rigid body (case B's ensemble); 10^4 samples by
  default, 10^5 with -m slow (the README's figures).
  The LGVI also runs in the 3D pendulum bench (tests/benchmarks/test_lie_group_bench.py).
- Transforms at L = 16, 32, 64: s2fft's forward and inverse (numpy, precomputed kernel), the coefficients of
  10^5 scattered rotations (finufft type 1 + the Delta contraction) and evaluation at 10^5 rotations (type 2).
- End to end (slow): case B at L = 32 with 10^5 samples, Monte Carlo and pull-back, one integrator.
"""

import time

import jax
import numpy as np
import pytest

import integrators
from suites import kepler, uncertainty_kepler
from suites import uncertainty_so3 as U
from suites.harness import runner
from suites.uncertainty import liouville, matrix_fisher, so3_harmonic

M = 100_000
ENSEMBLE_SIZES = [10_000, pytest.param(100_000, marks=pytest.mark.slow)]


@pytest.mark.parametrize("M", ENSEMBLE_SIZES, ids=["1e4", "1e5"])
@pytest.mark.parametrize("name", ["stormer-verlet", "yoshida-6"])
def test_kepler_ensemble_throughput(benchmark, name, M):
    """One Kepler orbit per sample, GM carried as a configuration direction (suites/uncertainty_kepler.py)."""
    rng = np.random.default_rng(0)
    q0, p0 = kepler.initial_state(0.6)
    q = np.concatenate([q0 + 0.01 * rng.standard_normal((M, 2)), 1 + 0.01 * rng.standard_normal((M, 1))], axis=1)
    p = np.concatenate([p0 + 0.01 * rng.standard_normal((M, 2)), np.zeros((M, 1))], axis=1)
    method, problem, h, steps = integrators.get(name), uncertainty_kepler.augmented_kepler(1)[0], 0.05, 100
    liouville.advect(method, q, p, h, steps, problem)  # compiles
    start = time.perf_counter()
    benchmark.pedantic(liouville.advect, args=(method, q, p, h, steps, problem), rounds=3, iterations=1)
    wall = (time.perf_counter() - start) / 3
    benchmark.extra_info.update({"integrator": name, "samples": M, "steps": steps,
                                 "sample_steps_per_s": M * steps / wall})


@pytest.mark.parametrize("M", ENSEMBLE_SIZES, ids=["1e4", "1e5"])
@pytest.mark.parametrize("name", ["lgvi-cayley", "lgvi-exp"])
def test_rigid_body_ensemble_throughput(benchmark, name, M):
    c = U.CASES["B"]
    rng = np.random.default_rng(0)
    R = matrix_fisher.sample(c.F0, M, rng)
    Pi = c.Pi_mean + c.Pi_std * rng.standard_normal((M, 3))
    method, steps = integrators.get(name), 20
    jax.block_until_ready(U.advect(method, U.problem("B"), R, Pi, 0.1, steps))  # compiles
    start = time.perf_counter()
    benchmark.pedantic(lambda: jax.block_until_ready(U.advect(method, U.problem("B"), R, Pi, 0.1, steps)),
                       rounds=3, iterations=1)
    wall = (time.perf_counter() - start) / 3
    benchmark.extra_info.update({"integrator": name, "samples": M, "steps": steps,
                                 "sample_steps_per_s": M * steps / wall})


@pytest.mark.parametrize("L", [16, 32, pytest.param(64, marks=pytest.mark.slow)])
@pytest.mark.parametrize("kind", ["forward", "inverse", "samples", "evaluate"])
def test_transform_time(benchmark, kind, L):
    rng = np.random.default_rng(1)
    f = rng.standard_normal((2 * L - 1, L, 2 * L - 1))
    flmn = so3_harmonic.forward(f, L)  # also builds the cached kernel
    R = matrix_fisher.sample(np.zeros((3, 3)), M, rng)
    run = {"forward": lambda: so3_harmonic.forward(f, L), "inverse": lambda: so3_harmonic.inverse(flmn),
           "samples": lambda: so3_harmonic.coefficients_from_samples(R, L),
           "evaluate": lambda: so3_harmonic.evaluate(flmn, R)}[kind]
    benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info.update({"kind": kind, "band_limit": L, "points": M if kind in ("samples", "evaluate")
                                 else int(f.size)})


@pytest.mark.slow
@pytest.mark.parametrize("method", ["montecarlo", "pullback"])
def test_case_b_end_to_end(benchmark, method):
    """geomint run uncertainty_so3 --case B --band-limit 32 --samples 1e5 --method ... (one integrator)."""
    suite = U.make(case="B", method=method, band_limit=32, samples=M, frames=1)
    runner.run_one(suite, "lgvi-cayley")  # compiles
    result = benchmark.pedantic(runner.run_one, args=(suite, "lgvi-cayley"), rounds=1, iterations=1)
    benchmark.extra_info.update({"method": method, "band_limit": 32, "samples": M, **result.metrics})
