"""Hamilton-Pontryagin spectral collocation (Yi, Yue & Deng 2021) on vector spaces: the stated equivalences,
geometric convergence in s on Kepler, and long-time invariants.

Equivalences are checked two ways.  Trajectories of 100 steps at h = 0.1 against the SPRK methods
(few stages: the difference stays at round-off, below 5e-13).  For the high-degree schemes the orbit amplifies round-off
by ~100 over 100 steps whatever the implementation (two bases of the one spectral VI differ by ~1e-11
at h = 2), so there the identity is checked on the one-step map, from 100 states along the exact orbit,
to 1e-13, and the 100-step trajectories to no more than the spread between the spectral VI's two bases.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import integrate
from integrators.galerkin import GalerkinVI
from integrators.hp_collocation import HPCollocation, HPPositive
from suites import kepler, metrics
from suites.harness import runner

STEPS = 100


def _problems(suite):
    lagrangian, hamiltonian = suite.problems
    assert isinstance(lagrangian, integrators.LagrangianProblem)
    return lagrangian, hamiltonian


@pytest.mark.parametrize(("hp", "sprk"), [*[(f"hp-gauss-{s}", f"sprk-gauss-{s}") for s in (1, 2, 3, 4)],
                                          *[(f"hp-lobatto-{s}", f"sprk-lobatto-{s}") for s in (2, 3, 4)]])
def test_matching_nodes_reproduce_the_sprk(hp, sprk, kepler_suite):
    lagrangian, hamiltonian = _problems(kepler_suite)
    a = integrate(integrators.get(hp), lagrangian, kepler_suite.state0, 0.1, STEPS)
    b = integrate(integrators.get(sprk), hamiltonian, kepler_suite.state0, 0.1, STEPS)
    # the same map in different arithmetic: a few ulps of |p| <= 2 per step, 100 steps, amplified
    # through the pericentre passage
    assert np.max(np.abs(a.q - b.q)) <= 5e-13 and np.max(np.abs(a.p - b.p)) <= 5e-13


def _step_map(method, problem, h):
    def one(q, p):
        carry, info = method.step(problem, method.init(problem, (q, p), h), h)
        return *carry.state, info.converged
    return jax.jit(jax.vmap(one))


def _states_along_the_orbit():
    q, p = kepler.kepler_orbit(np.linspace(0.0, 2 * np.pi, STEPS, endpoint=False), 0.6)
    return jnp.asarray(q), jnp.asarray(p)


@pytest.mark.parametrize(("hp", "galerkin", "h"), [
    (HPPositive(19, "cheb"), GalerkinVI(19, "cheb", "gauss", 20), 2.0),  # = spectral-cheb-20
    (HPPositive(6, "lobatto", "lobatto", 8), GalerkinVI(6, "lobatto", "lobatto", 8), 0.5),
    (HPCollocation(12, "cheb"), GalerkinVI(12, "lobatto", "cheb", 12), 0.5),  # reverse order = Galerkin too
    (HPCollocation(5, "gauss", "gauss", 8), GalerkinVI(5, "modal", "gauss", 8), 0.5),
], ids=["positive-cheb-19", "positive-lobatto-6-lobatto-8", "reverse-cheb-12", "reverse-gauss-5-gauss-8"])
def test_one_step_maps_equal_the_galerkin_vi(hp, galerkin, h, kepler_suite):
    lagrangian, _ = _problems(kepler_suite)
    q, p = _states_along_the_orbit()
    qa, pa, ok_a = _step_map(hp, lagrangian, h)(q, p)
    qb, pb, ok_b = _step_map(galerkin, lagrangian, h)(q, p)
    assert bool(ok_a.all() and ok_b.all())
    assert float(jnp.max(jnp.abs(qa - qb))) <= 1e-13 and float(jnp.max(jnp.abs(pa - pb))) <= 1e-13


def test_positive_order_trajectory_is_the_spectral_vi(kepler_suite):
    lagrangian, _ = _problems(kepler_suite)
    run = {name: integrate(integrators.get(name), lagrangian, kepler_suite.state0, 2.0, STEPS)
           for name in ("hp-positive-cheb-19", "spectral-cheb-20", "spectral-legendre-20")}
    spread = np.max(np.abs(run["spectral-cheb-20"].q - run["spectral-legendre-20"].q))  # one method, two bases
    assert spread < 1e-9
    assert np.max(np.abs(run["hp-positive-cheb-19"].q - run["spectral-cheb-20"].q)) <= 2 * spread


def _rate(family, counts):
    study = runner.converge_nodes(kepler.SPEC, {}, family, counts)
    return study.fit, [p["error"] for p in study.points]


def test_positive_order_converges_at_the_spectral_vi_rate():
    fit, errors = _rate("hp-positive-cheb", range(8, 49, 4))
    predicted = 2 * math.log10(kepler.predicted_rho(0.6, 2.0))  # 0.256 decades per stage
    assert len(fit.used_points) >= 5 and fit.r2 >= 0.9, (fit, errors)
    assert abs(math.log(fit.value / predicted)) < math.log(1.25), (fit, predicted)


@pytest.mark.slow
@pytest.mark.parametrize("s", [48, 56])
def test_reverse_order_chebyshev_does_not_superconverge(s, kepler_suite):
    # Same Chebyshev velocity nodes, same polynomial space: only the rule differs.  The s-point
    # Clenshaw-Curtis rule is exact to degree ~s, the s-point Gauss rule to 2s - 1 (superconvergent
    # step points); measured at h = 2, 100 steps: 4.2e-6 vs 9.3e-9 (s = 48), 2.7e-6 vs 1.0e-10 (s = 56).
    lagrangian, _ = _problems(kepler_suite)
    errors = []
    for method in (HPCollocation(s, "cheb"), HPCollocation(s, "cheb", "gauss", s)):
        traj = integrate(method, lagrangian, kepler_suite.state0, 2.0, STEPS)
        errors.append(kepler_suite.metrics(traj.times, traj.q, traj.p)[1]["final_position_error"])
    assert errors[0] >= 100 * errors[1], errors


@pytest.mark.parametrize(("name", "h"), [("hp-gauss-2", 0.1), ("hp-cheb-10", 0.3), ("hp-positive-cheb-20", 2.0)])
def test_energy_and_angular_momentum_bounded_over_ten_thousand_steps(name, h, kepler_suite):
    # At h = 2 the 20-point orbit is chaotic (a 1e-15 change of p0 grows to 1e-8 within 300 steps), so the
    # drift ratio of one 10^4-step run is a random variable over round-off: from p0 + (0, k 1e-15),
    # k = -4..4, it exceeded 0.5 in 2 of 9 runs of the code before the structured Newton matrices and in
    # 1-2 of 9 after.  The claim is the method's, so each run is classified and most of five runs from
    # round-off-level changes of p0 (k = -2..2, the unperturbed start among them) must be bounded.
    lagrangian, _ = _problems(kepler_suite)
    q0, p0 = kepler_suite.state0
    classes = []
    for k in range(-2, 3):
        traj = integrate(integrators.get(name), lagrangian, (q0, p0 + np.array([0.0, k * 1e-15])), h, 10_000)
        per_step, summary = kepler_suite.metrics(traj.times, traj.q, traj.p)
        assert per_step["energy_error"].max() > 1e-9  # truncation, not round-off, is measured
        assert summary["max_angular_momentum_error"] < 1e-11  # a quadratic invariant: kept up to round-off
        classes.append(metrics.drift_class(per_step["energy_error"]))
    assert classes.count("bounded") >= 3, classes


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"stages": 0}, "`stages` must be an integer >= 1"),
    ({"stages": 1, "node_family": "cheb"}, "`stages` must be an integer >= 2 for 'cheb'"),
    ({"stages": 3, "node_family": "chebyshev"}, "must be one of"),
    ({"stages": 3, "quadrature": "lobatto", "quad_points": 1}, "`quad_points` must be an integer >= 2"),
])
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        HPCollocation(**kwargs)


def test_positive_order_needs_end_nodes():
    with pytest.raises(ValueError, match="include both step ends"):
        HPPositive(4, "gauss")
