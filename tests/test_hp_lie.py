"""HP spectral collocation on SO(3) (Yi, Yue & Deng 2021, Section 3.3 and Appendix B).

With matching Gauss nodes the scheme is a symplectic partitioned Lie group Runge-Kutta method; it is
checked by its properties (symplecticity defect, order 2s at the step points, group and Casimir kept
to round-off), and by the one identity with a method of integrators/lie_group.py: s velocity nodes
and s + 1 Gauss points span the same chart polynomials (degree s, Theta(0) = 0) with the same rule
as the spectral Lie group VI with n = s + 1, so both are the same map.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import integrate, so3
from integrators.hp_collocation import HPLieCollocation
from integrators.lie_group import CayleyMap, ExpMap, SpectralLieVI
from suites import metrics, pendulum3d, rigid_body
from suites.harness import runner


@pytest.mark.parametrize("name", ["hp-lie-cayley-2", pytest.param("hp-lie-exp-2", marks=pytest.mark.slow)])
def test_free_body_invariants_over_ten_thousand_steps(name):
    suite = rigid_body.make()
    traj = integrate(integrators.get(name), suite.problems[0], suite.state0, 0.2, 10_000)
    per_step, summary = suite.metrics(traj.times, traj.q, traj.p)
    assert summary["max_orthogonality_error"] <= 1e-13
    assert summary["max_rel_casimir_error"] <= 1e-13
    assert summary["max_momentum_map_error"] <= 1e-13
    assert per_step["energy_error"].max() > 1e-10  # truncation, not round-off, is measured
    assert metrics.drift_class(per_step["energy_error"]) == "bounded", metrics.drift_ratio(per_step["energy_error"])
    det = np.linalg.det(traj.q)
    assert np.max(np.abs(det - 1)) <= 1e-13


@pytest.mark.parametrize(("name", "order"), [
    ("hp-lie-cayley-2", 4),
    pytest.param("hp-lie-cayley-1", 2, marks=pytest.mark.slow),
    pytest.param("hp-lie-exp-2", 4, marks=pytest.mark.slow),
    pytest.param("hp-lie-exp-3", 6, marks=pytest.mark.slow),
])
def test_order_2s_on_the_regular_pendulum(name, order):
    # t = 2, h = 0.2 / 2^k (k = 0..5, on the reference's 1/320 grid); scans of 10 steps: one compile.
    suite, method = pendulum3d.make_regular(), integrators.get(name)
    assert method.order == order
    hs, errors = [], []
    for k in range(6):
        h = 0.2 / 2**k
        traj = integrate(method, suite.problems[0], suite.state0, h, 10 * 2**k, segment_steps=10)
        _, summary = suite.metrics(traj.times, traj.q, traj.p)
        hs.append(h)
        errors.append(summary["final_attitude_error"])
    fit = metrics.fit_order(hs, errors)
    assert len(fit.used_points) >= 3, errors
    assert abs(fit.value - order) < 0.35, (fit, errors)


@pytest.mark.parametrize(("name", "make"), [("hp-lie-cayley-2", rigid_body.make),
                                            pytest.param("hp-lie-cayley-2", pendulum3d.make_regular,
                                                         marks=pytest.mark.slow),
                                            pytest.param("hp-lie-exp-2", pendulum3d.make_regular,
                                                         marks=pytest.mark.slow)],
                         ids=["cayley-free-body", "cayley-pendulum", "exp-pendulum"])
def test_symplecticity_defect(name, make):
    suite = make()
    method = integrators.get(name)
    assert integrators.symplecticity_defect(method, suite.problems[0], suite.state0, 0.2) <= 1e-13


@pytest.mark.parametrize("tau", [CayleyMap(), pytest.param(ExpMap(), marks=pytest.mark.slow)], ids=["cayley", "exp"])
def test_s_nodes_with_s_plus_one_gauss_points_is_the_spectral_lie_vi(tau):
    suite = pendulum3d.make_regular()
    problem = suite.problems[0]
    hp = HPLieCollocation(tau, 3, "gauss", "gauss", 4)
    spectral = SpectralLieVI(tau, 4)
    ref_R, ref_Pi = suite.reference(np.arange(20) * 0.6)  # 20 states along the orbit

    def step_map(method):
        def one(R, Pi):
            carry, info = method.step(problem, method.init(problem, (R, Pi), 0.6), 0.6)
            return *carry.state, info.converged
        return jax.jit(jax.vmap(one))(jnp.asarray(ref_R), jnp.asarray(ref_Pi))

    Ra, Pa, ok_a = step_map(hp)
    Rb, Pb, ok_b = step_map(spectral)
    assert bool(ok_a.all() and ok_b.all())
    assert float(jnp.max(jax.vmap(so3.geodesic_angle)(Ra, Rb))) <= 1e-13
    assert float(jnp.max(jnp.abs(Pa - Pb))) <= 1e-13


@pytest.mark.slow
@pytest.mark.parametrize("family", ["hp-lie-cayley", "hp-lie-exp"])
def test_geometric_convergence_in_s_on_the_free_body(family):
    # semilog fit over the pre-plateau range (after the last error >= 0.1, before the first < 1e-12), as for
    # the spectral Lie group VI (tests/test_spectral_lie.py)
    study = runner.converge_nodes(rigid_body.SPEC, {}, family, range(1, 9), h=0.6, n_steps=20)
    errors = [p["error"] for p in study.points]
    fit = metrics.fit_rate([p["nodes"] for p in study.points], errors, floor=1e-12)
    assert len(fit.used_points) >= 4 and fit.r2 >= 0.9 and fit.value > 0.3, (fit, errors)
