"""The structured LGVI step against its autodiff reference: residuals, Jacobians, steps, analytic moments,
the component form of the 3x3 algebra and of Newton's method, and the fixed-iteration ensemble mode.

Tolerances: both sides evaluate the same formulas in float64 with O(1) condition numbers (the inertias
below have eigenvalue ratios <= 3 and |f| <= 2), so they differ by a few tens of ulps of the largest
term; 1e-14 relative is ~45 ulps, and 1e-12 leaves room where a derivative coefficient cancels (a', b'
of exp just above the series switch have relative error eps / t^2 <= eps^(3/4) = 2e-12, multiplying
terms of relative size t^2: integrators/so3.py, exp_coefficients).
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import NewtonSettings, RigidBodyProblem, so3
from integrators.lie_group import LGVI, CayleyMap, ExpMap
from integrators.newton import newton_solve

EPS = float(np.finfo(np.float64).eps)
MAPS = {"exp": ExpMap(), "cayley": CayleyMap()}
# (4) of integrators/lie_group.py: the structured residual is this factor times vee(F J_d - J_d F^T) - mu.
SCALE = {"exp": lambda f: 1.0, "cayley": lambda f: 1 + f @ f / 4}

# 3D pendulum (Lee, Leok & McClamroch 2005), V(R) = -m g e3^T R rho; M = m g rho x (R^T e3) in closed form.
J_PEND = np.diag([0.13, 0.28, 0.17])
RHO, E3, MG = jnp.array([0.0, 0.0, 0.3]), jnp.array([0.0, 0.0, 1.0]), 9.81


def _pendulum_potential(R):
    return -MG * E3 @ R @ RHO


def _pendulum_moment(R):
    return MG * jnp.cross(RHO, R[2])  # R^T e3 is the third row of R


def _tilted_inertia():
    Q = np.asarray(so3.exp(jnp.array([0.3, -0.7, 0.5])))
    return Q @ np.diag([2.0, 1.0, 2 / 3]) @ Q.T


PROBLEMS = {
    "free_body": RigidBodyProblem(np.diag([2.0, 1.0, 2 / 3])),
    "free_body_tilted": RigidBodyProblem(_tilted_inertia()),  # every entry of J nonzero
    "pendulum": RigidBodyProblem(J_PEND, _pendulum_potential),
    "pendulum_analytic": RigidBodyProblem(J_PEND, _pendulum_potential, analytic_moment=_pendulum_moment),
}


def _random_states(n, seed, problem):
    """n attitudes, body momenta Pi = J Omega (Omega normal, 2 rad/s per axis: a step of h = 0.1 turns
    by ~0.35 rad) and map coordinates f, |f| log-uniform in [1e-4, 2] (so some lie below exp's series
    switch, |f| < 0.011)."""
    rng = np.random.default_rng(seed)
    R = np.asarray(jax.vmap(so3.exp)(jnp.asarray(rng.standard_normal((n, 3)))))
    Pi = 2 * rng.standard_normal((n, 3)) @ J_of(problem).T
    axis = rng.standard_normal((n, 3))
    f = axis / np.linalg.norm(axis, axis=1, keepdims=True) * 10 ** rng.uniform(-4, np.log10(2), (n, 1))
    return R, Pi, f


def _mu(problem, R, Pi, h=0.1):
    return h * Pi + h * h / 2 * problem.moment(R)


def J_of(problem):
    return np.asarray(problem.inertia)


def _rel_max(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


@pytest.mark.parametrize("problem_name", ["free_body", "free_body_tilted", "pendulum"])
@pytest.mark.parametrize("map_name", list(MAPS))
def test_structured_residual_and_jacobian_equal_the_autodiff_reference(map_name, problem_name):
    tau, problem = MAPS[map_name], PROBLEMS[problem_name]
    reference = LGVI(tau, reference=True)
    J = problem.inertia

    @jax.jit
    def evaluate(R, Pi, f):
        mu = _mu(problem, R, Pi)

        def scaled_reference(f):
            return SCALE[map_name](f) * reference.reference_residual(problem, mu, f)

        structured = so3.from_components(tau.lgvi_residual(so3.components(f), J, so3.components(mu)))
        jacobian = so3.from_components(tau.lgvi_jacobian(so3.components(f), J, so3.components(mu)))
        return structured, scaled_reference(f), jacobian, jax.jacfwd(scaled_reference)(f)

    for R, Pi, f in zip(*_random_states(50, 1, problem)):
        r, r_ref, jac, jac_ref = evaluate(R, Pi, f)
        # r is a difference of terms of size |J| (|f| + |f|^2) and |mu|: round-off relative to those.
        size = np.abs(f).max()
        terms = np.max(np.abs(J_of(problem))) * (size + size**2) + np.abs(_mu(problem, R, Pi)).max()
        assert np.max(np.abs(r - r_ref)) <= 1e-14 * SCALE[map_name](f) * terms, (f, r, r_ref)
        assert _rel_max(jac, jac_ref) <= 1e-12, (f, jac, jac_ref)


@pytest.mark.parametrize("map_name", list(MAPS))
def test_structured_jacobian_is_finite_and_differentiable_at_zero(map_name):
    # The double where of integrators/so3.py: no inf/nan from the untaken branch, also in the derivative.
    tau, J, mu = MAPS[map_name], PROBLEMS["pendulum"].inertia, (0.1, -0.2, 0.3)

    def jacobian(f):
        return so3.from_components(tau.lgvi_jacobian(so3.components(f), J, mu))

    assert np.all(np.isfinite(jacobian(jnp.zeros(3))))
    assert np.all(np.isfinite(jax.jacfwd(jacobian)(jnp.zeros(3))))
    # At f = 0 both maps' Jacobians are J (a = 1, b = 1/2, exp's slopes a' = -1/3, b' = -1/12 times f = 0;
    # Cayley's -mu f^T / 2 vanishes).
    np.testing.assert_array_equal(jacobian(jnp.zeros(3)), J_PEND)


def test_exp_coefficients_against_extended_precision():
    # Reference in long double (64-bit mantissa): the Taylor series to 9 terms for t < 1/2 (truncation
    # below 1e-19 relative), the closed forms above (cancellation there < 1e-17 relative).
    t = np.concatenate([np.geomspace(1e-4, 3.0, 400), [0.0]])
    t2 = t * t
    a, b, da, db = (np.asarray(c) for c in so3.exp_coefficients(jnp.asarray(t2)))
    tl = t.astype(np.longdouble)
    x = tl * tl

    def series(k0, slope):  # sum_k (-x)^k / (2k + 1 + k0)!, or its slope 2 d/dx
        if slope:
            return sum(2 * k * (-1) ** k * x ** (k - 1) / np.longdouble(math.factorial(2 * k + 1 + k0))
                       for k in range(1, 10))
        return sum((-x) ** k / np.longdouble(math.factorial(2 * k + 1 + k0)) for k in range(9))

    with np.errstate(divide="ignore", invalid="ignore"):
        a_closed, b_closed = np.sin(tl) / tl, (1 - np.cos(tl)) / x
        closed = {"a": a_closed, "b": b_closed, "da": (np.cos(tl) - a_closed) / x, "db": (a_closed - 2 * b_closed) / x}
    ref = {name: np.where(t < 0.5, series(k0, slope), closed[name]).astype(np.float64)
           for name, k0, slope in (("a", 0, False), ("b", 1, False), ("da", 0, True), ("db", 1, True))}
    # float64: a and b within a few ulps.  a' and b' below the switch (t^2 < eps^(1/4)) are the series
    # (truncation < eps, Horner rounding a few ulps); above it, numerators cos t - a and a - 2b are
    # differences of O(1) values each within 2 ulps, so their absolute error is <= 4 eps, relative
    # 4 eps / |numerator| = 4 eps / |a' t^2|.
    series_branch = t2 < EPS ** 0.25
    for name, value in (("a", a), ("b", b), ("da", da), ("db", db)):
        bound = np.full_like(t, 8 * EPS)
        if name in ("da", "db"):
            with np.errstate(divide="ignore"):  # t = 0 is on the series branch
                bound = np.where(series_branch, bound, bound + 4 * EPS / np.abs(ref[name] * t2))
        err = np.abs(value - ref[name]) / np.abs(ref[name])
        assert np.all(err <= bound), (name, t[np.argmax(err / bound)], err.max())


@pytest.mark.parametrize("map_name", list(MAPS))
def test_component_rotation_equals_the_matrix_map(map_name):
    tau = MAPS[map_name]
    for f in _random_states(50, 2, PROBLEMS["free_body"])[2] * 3:  # up to |f| = 6 (past pi for exp)
        F = so3.from_components(tau.matrix3(so3.components(jnp.asarray(f))))
        np.testing.assert_allclose(F, tau(jnp.asarray(f)), rtol=0, atol=4 * EPS)


def test_component_algebra_equals_the_array_algebra():
    rng = np.random.default_rng(3)
    A, B = rng.standard_normal((2, 3, 3))
    u, v = rng.standard_normal((2, 3))
    c = so3.components
    np.testing.assert_allclose(so3.from_components(so3.matmul3(c(A), c(B))), A @ B, rtol=0, atol=8 * EPS)
    np.testing.assert_allclose(so3.from_components(so3.matvec3(c(A), c(u))), A @ u, rtol=0, atol=8 * EPS)
    np.testing.assert_allclose(so3.from_components(so3.cross3(c(u), c(v))), np.cross(u, v), rtol=0, atol=8 * EPS)
    np.testing.assert_allclose(so3.from_components(so3.hat3(c(u))), so3.hat(u), rtol=0, atol=0)
    np.testing.assert_allclose(so3.from_components(so3.transpose3(c(A))), A.T, rtol=0, atol=0)
    # Constant (Python float) entries: exact zeros are skipped, the rest multiply as arrays would.
    D = ((2.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.5))
    np.testing.assert_array_equal(so3.from_components(so3.matvec3(D, c(u))), np.diag(D) * u)


@pytest.mark.parametrize("problem_name", ["free_body", "free_body_tilted", "pendulum"])
@pytest.mark.parametrize("map_name", list(MAPS))
def test_structured_step_equals_the_reference_step(map_name, problem_name):
    # One step from 50 random states, h = 0.1: both solve (1) to the Newton tolerance, in the quadratic
    # regime, so both end at the root to round-off; R and Pi then agree to a few ulps of their size.
    tau, problem, h = MAPS[map_name], PROBLEMS[problem_name], 0.1
    R0, Pi0, _ = _random_states(50, 4, problem)

    def step(method):
        def one(R, Pi):
            carry, info = method.step(problem, method.init(problem, (R, Pi), h), h)
            return carry.state, info.converged
        return jax.jit(jax.vmap(one))(R0, Pi0)

    (R, Pi), ok = step(LGVI(tau))
    (R_ref, Pi_ref), ok_ref = step(LGVI(tau, reference=True))
    assert np.all(ok) and np.all(ok_ref)
    np.testing.assert_allclose(R, R_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Pi, Pi_ref, rtol=0, atol=1e-14 * np.max(np.abs(Pi_ref)))


@pytest.mark.parametrize("map_name", list(MAPS))
def test_structured_trajectory_equals_the_reference_trajectory(map_name):
    # 1000 steps of the regular pendulum orbit (h = 0.05): per-step round-off ~ 1e-16 accumulates, with the
    # linear error growth of an integrable-like orbit, to ~ n^2 eps / (period in steps) < 1e-12.
    problem, h = PROBLEMS["pendulum"], 0.05
    state0 = (np.asarray(so3.exp(0.3 * np.array([1.0, 1.0, 0.0]) / np.sqrt(2))), J_PEND @ np.array([0.5, -1.0, 2.0]))
    a = integrators.integrate(LGVI(MAPS[map_name]), problem, state0, h, 1000)
    b = integrators.integrate(LGVI(MAPS[map_name], reference=True), problem, state0, h, 1000)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.p, b.p, rtol=0, atol=1e-12)


@pytest.mark.parametrize("rho", ["pendulum", "random"])
def test_analytic_moment_equals_the_autodiff_moment(rho):
    rng = np.random.default_rng(5)
    rho = RHO if rho == "pendulum" else jnp.asarray(rng.standard_normal(3))
    R = jax.vmap(so3.exp)(jnp.asarray(2 * rng.standard_normal((50, 3))))
    auto = RigidBodyProblem(J_PEND, lambda R: -MG * E3 @ R @ rho)
    analytic = RigidBodyProblem(J_PEND, lambda R: -MG * E3 @ R @ rho,
                                analytic_moment=lambda R: MG * jnp.cross(rho, R[2]))
    M, M_ref = jax.vmap(analytic.moment)(R), jax.vmap(auto.moment)(R)
    # |M| <= m g |rho|; each side is a few products of O(1) entries.
    np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-14 * MG * float(jnp.linalg.norm(rho)))


def test_analytic_moment_needs_the_potential():
    with pytest.raises(ValueError, match="give the potential too"):
        RigidBodyProblem(J_PEND, analytic_moment=_pendulum_moment)


def _lgvi_residual_pair(f0):
    """The Cayley LGVI residual of the pendulum at a fixed state (h = 0.1), in array form and in component
    form; f0 = h Omega is the LGVI's start."""
    problem, tau = PROBLEMS["pendulum_analytic"], CayleyMap()
    Pi = jnp.asarray(J_PEND @ np.array([0.5, -1.0, 2.0]))  # the regular orbit's Omega0
    mu = so3.components(_mu(problem, jnp.asarray(so3.exp(jnp.array([0.4, -0.2, 0.9]))), Pi))
    J = problem.inertia

    def F_c(f):
        return tau.lgvi_residual(f, J, mu)

    def J_c(f):
        return tau.lgvi_jacobian(f, J, mu)

    def F_a(f):
        return so3.from_components(F_c(so3.components(f)))

    def J_a(f):
        return so3.from_components(J_c(so3.components(f)))

    return (F_a, J_a, jnp.asarray(f0)), (F_c, J_c, so3.components(jnp.asarray(f0)))


@pytest.mark.parametrize("settings", [NewtonSettings(), NewtonSettings(jacobian="simplified"),
                                      NewtonSettings(fixed_iterations=4)], ids=["full", "simplified", "fixed"])
def test_component_newton_takes_the_iterates_of_the_array_newton(settings):
    (F_a, J_a, x_a), (F_c, J_c, x_c) = _lgvi_residual_pair([0.05, -0.1, 0.2])
    a = newton_solve(F_a, x_a, settings, J_a)
    c = newton_solve(F_c, x_c, settings, J_c)
    assert bool(a.converged) and bool(c.converged) and int(a.iterations) == int(c.iterations)
    np.testing.assert_allclose(so3.from_components(c.x), a.x, rtol=0, atol=4 * EPS)
    assert float(c.residual) <= 1e-15 and float(a.residual) <= 1e-15


def test_component_newton_needs_three_components_and_a_jacobian():
    (_, _, _), (F_c, _, x_c) = _lgvi_residual_pair([0.05, -0.1, 0.2])
    with pytest.raises(ValueError, match="component form"):
        newton_solve(F_c, x_c, NewtonSettings())
    with pytest.raises(ValueError, match="component form"):
        newton_solve(lambda x: x, x_c[:2], NewtonSettings(), lambda x: ((1.0, 0.0), (0.0, 1.0)))


def _ensemble_run(method, problem, states, h=0.05, n_steps=20):
    return jax.jit(integrators.solve_ensemble, static_argnums=(0, 1, 4))(method, problem, states, h, n_steps)


@pytest.mark.parametrize("map_name", list(MAPS))
def test_fixed_iterations_equal_adaptive_iterations_on_the_benchmark_ensemble(map_name, pendulum3d_ensemble):
    # The adaptive solve takes at most 4 corrections on this ensemble (checked); 4 fixed ones reach the
    # same root, and past the stopping rule a correction moves x by round-off only (quadratic regime).
    problem, states = PROBLEMS["pendulum_analytic"], pendulum3d_ensemble(10_000)
    (R_a, Pi_a), info_a = _ensemble_run(LGVI(MAPS[map_name]), problem, states)
    (R_f, Pi_f), info_f = _ensemble_run(LGVI(MAPS[map_name], newton=NewtonSettings(fixed_iterations=4)),
                                        problem, states)
    assert np.all(info_a.converged) and int(np.max(info_a.iterations)) <= 4
    assert np.all(info_f.converged) and np.all(info_f.iterations == 4)
    np.testing.assert_allclose(R_f, R_a, rtol=0, atol=1e-13)
    np.testing.assert_allclose(Pi_f, Pi_a, rtol=0, atol=1e-13)
    assert float(np.max(jax.vmap(so3.orthogonality_error)(R_f))) < 1e-13


def test_a_member_that_does_not_converge_in_the_fixed_count_is_reported(pendulum3d_ensemble):
    problem = PROBLEMS["pendulum_analytic"]
    R0, Pi0 = (np.array(x) for x in pendulum3d_ensemble(1000))
    Pi0[123] = [300.0, -200.0, 100.0]  # |f| ~ h |J^-1 Pi| ~ 100: far outside the quadratic regime of 4 steps
    method = LGVI(CayleyMap(), newton=NewtonSettings(fixed_iterations=4))
    _, info = _ensemble_run(method, problem, (R0, Pi0))
    assert not bool(info.converged[123])
    assert np.all(np.delete(np.asarray(info.converged), 123))
    with pytest.raises(integrators.ConvergenceError, match="member 123") as caught:
        info.check()
    assert caught.value.sample == 123
    # One correction from f = h J^-1 Pi leaves an error ~ |f|^2: no member meets the stopping rule.
    _, info = _ensemble_run(dataclasses.replace(method, newton=NewtonSettings(fixed_iterations=1)), problem,
                            (R0, Pi0))
    assert not np.any(info.converged)
