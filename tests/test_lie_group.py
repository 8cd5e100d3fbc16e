"""Lie group variational integrators on SO(3): group, invariants, order, exp vs Cayley, vmap, checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import RigidBodyProblem, integrate, so3
from suites import metrics, rigid_body
from suites.harness import runner

GROUP_METHODS = ["lgvi-exp", "lgvi-cayley"]

# 3D pendulum about a fixed pivot (Lee, Leok & McClamroch 2005): J about the pivot, rho from the pivot
# to the centre of mass (body frame), e3 along gravity, V(R) = -m g e3^T R rho.  The regular variant.
J_PEND = jnp.diag(jnp.array([0.13, 0.28, 0.17]))
RHO, E3, MG = jnp.array([0.0, 0.0, 0.3]), jnp.array([0.0, 0.0, 1.0]), 9.81


def _pendulum_potential(R):
    return -MG * E3 @ R @ RHO


def _pendulum_energy(R, Pi):
    return 0.5 * Pi @ jnp.linalg.solve(J_PEND, Pi) + _pendulum_potential(R)


PENDULUM = RigidBodyProblem(J_PEND, _pendulum_potential, (("energy", _pendulum_energy),), name="pendulum3d")
PENDULUM_STATE0 = (np.asarray(so3.exp(0.3 * np.array([1.0, 1.0, 0.0]) / np.sqrt(2))),
                   np.asarray(J_PEND @ jnp.array([0.5, -1.0, 2.0])))


def _case(suite_name):
    """(problem, state0, h): the free rigid body at h = 0.1 or the regular 3D pendulum at h = 0.05."""
    if suite_name == "rigid_body":
        suite = rigid_body.make()
        return suite.problems[0], suite.state0, 0.1
    return PENDULUM, PENDULUM_STATE0, 0.05


def _orthogonality(R):
    return np.asarray(jax.vmap(so3.orthogonality_error)(R))


@pytest.mark.parametrize("suite_name", ["rigid_body", "pendulum"])
@pytest.mark.parametrize("name", [*GROUP_METHODS, "rk4-so3"])
def test_group_is_kept_over_10k_steps(name, suite_name):
    problem, state0, h = _case(suite_name)
    traj = integrate(integrators.get(name), problem, state0, h, 10_000)
    err = _orthogonality(traj.q)
    if integrators.get(name).on_group:
        assert err.max() <= 1e-13
        np.testing.assert_allclose(np.linalg.det(traj.q), 1.0, atol=1e-13)
    else:
        assert err.max() > 1e-8  # RK4 drifts off SO(3) (no projection)


@pytest.mark.parametrize("name", GROUP_METHODS)
def test_free_body_invariants(name):
    suite = rigid_body.make()
    traj = integrate(integrators.get(name), suite.problems[0], suite.state0, 0.1, 10_000)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    assert summary["max_rel_casimir_error"] <= 1e-13  # |Pi| is kept to round-off: Pi_{k+1} = F^T Pi_k
    assert summary["max_momentum_map_error"] <= 1e-12  # R Pi is the momentum map of the left-invariant flow
    # The torque-free LGVI is the Moser-Veselov discrete rigid body, which conserves the energy exactly.
    assert summary["max_rel_energy_error"] <= 1e-12


@pytest.mark.parametrize("name", GROUP_METHODS)
def test_pendulum_energy_is_bounded_and_rk4_drifts(name):
    errors = {}
    for method in (name, "rk4-so3"):
        traj = integrate(integrators.get(method), PENDULUM, PENDULUM_STATE0, 0.05, 10_000)
        energy = np.asarray(jax.vmap(_pendulum_energy)(traj.q, traj.p))
        errors[method] = np.abs(energy - energy[0])
    assert metrics.drift_class(errors[name]) == "bounded", metrics.drift_ratio(errors[name])
    assert metrics.drift_class(errors["rk4-so3"]) == "linear", metrics.drift_ratio(errors["rk4-so3"])


def test_exp_and_cayley_give_the_same_trajectory():
    # Both solve (1) for the same F_k; only the coordinates of Newton's iteration differ.
    for problem, state0, h in ((rigid_body.make().problems[0], rigid_body.make().state0, 0.1),
                               (PENDULUM, PENDULUM_STATE0, 0.05)):
        a = integrate(integrators.get("lgvi-exp"), problem, state0, h, 1000)
        b = integrate(integrators.get("lgvi-cayley"), problem, state0, h, 1000)
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.p, b.p, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", GROUP_METHODS)
def test_free_body_order_against_the_elliptic_reference(name):
    study = runner.converge_h(rigid_body.SPEC, {}, name, rigid_body.default_h0(2), 6)
    assert abs(study.fit.value - 2) < 0.35, (study.fit, study.points)


@pytest.mark.parametrize("name", GROUP_METHODS)
def test_pendulum_order_against_a_tight_rk4_reference(name):
    # The forced form (moments in (1) and (3)) decides this: a wrong sign or a missing F^T drops the order.
    t_end = 2.0
    ref = integrate(integrators.get("rk4-so3"), PENDULUM, PENDULUM_STATE0, t_end / 20_000, 20_000)
    hs, errs = [], []
    for n in (20, 40, 80, 160, 320):
        traj = integrate(integrators.get(name), PENDULUM, PENDULUM_STATE0, t_end / n, n)
        hs.append(t_end / n)
        errs.append(float(so3.geodesic_angle(traj.q[-1], ref.q[-1])) + float(np.linalg.norm(traj.p[-1] - ref.p[-1])))
    fit = metrics.fit_order(hs, errs)
    assert abs(fit.value - 2) < 0.35, (fit, errs)


def test_vmap_over_1000_initial_conditions_matches_the_loop():
    method = integrators.get("lgvi-cayley")
    rng = np.random.default_rng(0)
    axes = rng.standard_normal((1000, 3))
    R0 = np.asarray(jax.vmap(so3.exp)(0.5 * axes))
    Pi0 = np.asarray(J_PEND @ rng.standard_normal((1000, 3)).T).T
    run = jax.jit(jax.vmap(lambda R, Pi: integrators.solve(method, PENDULUM, (R, Pi), 0.05, 40)[0]))
    R_batch, Pi_batch = run(R0, Pi0)
    for i in (0, 1, 499, 999):
        single = integrate(method, PENDULUM, (R0[i], Pi0[i]), 0.05, 40)
        np.testing.assert_allclose(R_batch[i], single.q, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Pi_batch[i], single.p, rtol=0, atol=1e-13)


@pytest.mark.parametrize(("inertia", "message"), [
    (np.diag([1.0, -1.0, 2.0]), "positive definite"),
    (np.array([[1.0, 0.1, 0], [0, 1.0, 0], [0, 0, 1.0]]), "symmetric"),
    (np.eye(2), "3x3"),
], ids=["indefinite", "asymmetric", "shape"])
def test_bad_inertia(inertia, message):
    with pytest.raises(ValueError, match=message):
        RigidBodyProblem(inertia)


@pytest.mark.parametrize(("state0", "message"), [
    ((np.eye(3) * 1.001, np.zeros(3)), r"R0 must be in SO\(3\) within 1e-10"),
    ((np.diag([1.0, 1.0, -1.0]), np.zeros(3)), r"R0 must be in SO\(3\)"),
    ((np.eye(3), np.zeros(4)), r"Pi0 must be a finite vector of shape \(3,\)"),
    ((np.zeros((2, 2)), np.zeros(3)), "R0 must be a finite 3x3 matrix"),
], ids=["scaled", "reflection", "pi-shape", "r-shape"])
def test_bad_rigid_body_state(state0, message):
    with pytest.raises(ValueError, match=message):
        integrate(integrators.get("lgvi-exp"), PENDULUM, state0, 0.1, 10)


def test_lgvi_refuses_vector_problems():
    from suites import kepler

    with pytest.raises(TypeError, match="cannot be integrated by LGVI"):
        integrate(integrators.get("lgvi-exp"), kepler.HAMILTONIAN, kepler.initial_state(0.6), 0.1, 10)


@pytest.mark.parametrize("suite_name", ["rigid_body", "pendulum"])
@pytest.mark.parametrize("name", [*GROUP_METHODS, "rk4-so3"])
def test_symplecticity_defect_on_the_rigid_body_phase_space(name, suite_name):
    problem, state0, h = _case(suite_name)
    defect = integrators.symplecticity_defect(integrators.get(name), problem, state0, h)
    if integrators.get(name).symplectic:
        assert defect <= 1e-13
    else:
        assert defect > 1e-8  # RK4: O(h^5) times the flow's second derivatives, far above round-off


def test_symplecticity_defect_refuses_an_unconverged_step():
    # h = 0.6 on the pendulum is beyond LGVI's Newton iteration from the h Omega guess
    with pytest.raises(integrators.ConvergenceError):
        integrators.symplecticity_defect(integrators.get("lgvi-cayley", max_iter=2), PENDULUM, PENDULUM_STATE0, 0.6)
