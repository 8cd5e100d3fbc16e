"""The structured steps of the spectral Lie group VI and the HP Lie collocation against their autodiff
references: the tangent maps' closed forms (integrators/so3.py), the chart terms and the chart dynamics
(integrators/lie_group.py), residuals, Jacobians, steps and trajectories.

Tolerances: both sides evaluate formulas with O(1) condition numbers in float64, so they agree to tens
of ulps of the largest term (1e-14 relative is ~45 ulps); the references' own autodiff through so3.py's
closed forms loses up to eps / |x|^2 where a coefficient's derivative cancels (exp just above so3's
series switch, |x| > 0.011), which is why the generic points start at |x| = 0.3 and the small ones stay
below 0.011, on both sides' series.  Jacobians: 1e-12 relative to their largest entry, as the issue
asks; they agree to ~1e-15 (a failing bound there means a wrong term, not round-off).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from integrators import RigidBodyProblem, so3
from integrators.hp_collocation import HPLieCollocation
from integrators.lie_group import CayleyMap, ChartDynamics, ExpMap, SpectralLieVI, chart_lagrangian, chart_terms

EPS = float(np.finfo(np.float64).eps)
MAPS = {"exp": ExpMap(), "cayley": CayleyMap()}
# The left-trivialized tangent T(x) and its inverse as so3.py first wrote them (the references).
LEFT_TANGENT = {"exp": lambda x: so3.dexp_matrix(-x), "cayley": lambda x: so3.dcay_matrix(-x)}
LEFT_TANGENT_INV = {"exp": lambda x: so3.dexp_inv_matrix(-x), "cayley": lambda x: so3.dcay_inv_matrix(-x)}

J_PEND = np.diag([0.13, 0.28, 0.17])
RHO, E3, MG = jnp.array([0.0, 0.0, 0.3]), jnp.array([0.0, 0.0, 1.0]), 9.81


def _pendulum_potential(R):
    return -MG * E3 @ R @ RHO


def _tilted_inertia():
    Q = np.asarray(so3.exp(jnp.array([0.3, -0.7, 0.5])))
    return Q @ np.diag([2.0, 1.0, 2 / 3]) @ Q.T


PROBLEMS = {
    "free_body": RigidBodyProblem(_tilted_inertia()),  # every entry of J nonzero
    "pendulum": RigidBodyProblem(J_PEND, _pendulum_potential),
    "pendulum_analytic": RigidBodyProblem(J_PEND, _pendulum_potential,
                                          analytic_moment=lambda R: MG * jnp.cross(RHO, R[2])),
}
# One member of each family (small, so that the autodiff references compile in seconds), h as in the suites.
FAMILIES = {
    "spectral": (lambda tau, **o: SpectralLieVI(tau, 5, **o), 0.6),
    "hp": (lambda tau, **o: HPLieCollocation(tau, 2, "gauss", "gauss", 3, **o), 0.3),
}


def _rel_max(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


def _points(rng, n, low, high):
    """n vectors with log-uniform norms in [low, high] and random directions."""
    x = rng.standard_normal((n, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True) * np.exp(rng.uniform(np.log(low), np.log(high), (n, 1)))


# --- so3.py: the tangent coefficients and the tangent algebra ------------------------------------------


def test_dexp_coefficients_against_extended_precision():
    # Reference in long double (64-bit mantissa): the series to 14 terms for t < 1.5 (truncation < 1e-19
    # relative), the same closed forms above.  float64 side: below s = 1 the series (a few ulps of Horner
    # rounding); above, the r-th derivative divides r + 1 times by s a difference of O(1) terms each a few
    # ulps off, so its absolute error is <= 4^(r+1) eps / s^(r+1) (each level at most 4 times the last).
    t = np.concatenate([np.geomspace(1e-4, 3.0, 600), [0.0, 1.0, 1.0 + 1e-12]])
    s = t * t
    got = so3.dexp_coefficients(jnp.asarray(s))
    x, tl = s.astype(np.longdouble), t.astype(np.longdouble)

    def series(offset, r):
        return sum((-1) ** (j + r) * math.factorial(j + r) / np.longdouble(math.factorial(j))
                   / np.longdouble(math.factorial(2 * (j + r) + offset)) * x**j for j in range(14))

    with np.errstate(divide="ignore", invalid="ignore"):
        a, cos = np.sin(tl) / tl, np.cos(tl)
        da = (cos - a) / (2 * x)
        dda = -(a / 2 + 3 * da) / (2 * x)
        B, C = (1 - cos) / x, (1 - a) / x
        dB, dC = (a - 2 * B) / (2 * x), -(da + C) / x
        closed = ((B, C), (dB, dC), ((da - 4 * dB) / (2 * x), -(dda + 2 * dC) / x))
    for r in range(3):
        for i, offset in enumerate((2, 3)):
            ref = np.where(t < 1.5, series(offset, r), closed[r][i]).astype(np.float64)
            err = np.abs(np.asarray(got[r][i]) - ref)
            with np.errstate(divide="ignore"):
                bound = 8 * EPS * np.abs(ref) + np.where(s < 1, 0.0, 4 ** (r + 1) * EPS / s ** (r + 1))
            assert np.all(err <= bound), ("BC"[i], r, t[np.argmax(err / bound)], float(np.max(err / bound)))


@pytest.mark.parametrize("map_name", list(MAPS))
def test_tangent_algebra_equals_autodiff_of_the_tangent_maps(map_name):
    # T, G = d(T v)/dx, N = d2(p^T T v)/dx dv, H = d2(p^T T v)/dx2, T^-1 and tau from T's coefficients,
    # against so3.py's matrices and jacfwd/hessian of them, at |x| in [0.3, 3], at |x| < 0.011 (where both
    # sides take series; the closed-form branches of the coefficients are checked above) and at 0.
    tau, T_ref = MAPS[map_name], LEFT_TANGENT[map_name]
    rng = np.random.default_rng(7)
    x = np.concatenate([_points(rng, 200, 0.3, 3.0), _points(rng, 200, 1e-5, 1e-2), np.zeros((1, 3))])
    v, p = rng.standard_normal((2, len(x), 3))

    @jax.jit
    @jax.vmap
    def errors(x, v, p):
        s = so3.dot(x, x)
        k, k_s, k_ss = tau.left_tangent_coefficients(s)
        ours = (so3.tangent_matrix(k, x), so3.tangent_jacobian(k, k_s, x, v), so3.tangent_mixed(k, k_s, x, p),
                so3.tangent_hessian(k, k_s, k_ss, x, v, p),
                so3.tangent_matrix(so3.tangent_inverse_coefficients(k, s), x), tau.map_from_tangent(k, x))

        def phi(y, u):
            return p @ T_ref(y) @ u

        refs = (T_ref(x), jax.jacfwd(lambda y: T_ref(y) @ v)(x), jax.jacfwd(jax.grad(phi, 0), 1)(x, v),
                jax.hessian(phi, 0)(x, v), LEFT_TANGENT_INV[map_name](x), tau(x))
        return jnp.stack([jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)) for a, b in zip(ours, refs)])

    worst = np.max(np.asarray(errors(jnp.asarray(x), jnp.asarray(v), jnp.asarray(p))), axis=0)
    assert np.all(worst <= 1e-13), dict(zip(["T", "G", "N", "H", "T^-1", "tau"], worst))


# --- lie_group.py: chart terms and chart dynamics -----------------------------------------------------


def _chart_points(rng, n):
    """Attitudes, chart points (half with |x| in [1e-4, 0.011], on every series branch, half in [0.3, 3];
    see the module docstring) and velocities of 2 rad/s per axis."""
    R = np.asarray(jax.vmap(so3.exp)(jnp.asarray(rng.standard_normal((n, 3)))))
    x = np.concatenate([_points(rng, n // 2, 1e-4, 0.011), _points(rng, n - n // 2, 0.3, 3.0)])
    return R, x, 2 * rng.standard_normal((n, 3))


@pytest.mark.parametrize("problem_name", list(PROBLEMS))
@pytest.mark.parametrize("map_name", list(MAPS))
def test_chart_terms_equal_autodiff_of_the_chart_lagrangian(map_name, problem_name):
    tau, problem = MAPS[map_name], PROBLEMS[problem_name]
    R, x, v = _chart_points(np.random.default_rng(11), 50)

    @jax.jit
    @jax.vmap
    def both(R, x, v):
        L = chart_lagrangian(tau, problem, R).lagrangian
        Lx, Lv = jax.grad(L, 0), jax.grad(L, 1)
        ref = (Lx(x, v), Lv(x, v), jax.jacfwd(Lx, 0)(x, v), jax.jacfwd(Lx, 1)(x, v), jax.jacfwd(Lv, 1)(x, v))

        def potential_at_base(e):  # V(R exp(e) tau(x)), whose e-gradient at 0 is the base term
            return 0.0 if problem.potential is None else problem.potential(R @ so3.exp(e) @ tau(x))

        base = jax.grad(potential_at_base)(jnp.zeros(3))
        base_x = jax.jacfwd(lambda y: jax.grad(lambda e: 0.0 if problem.potential is None else
                                               problem.potential(R @ so3.exp(e) @ tau(y)))(jnp.zeros(3)))(x)
        return chart_terms(tau, problem, R, x, v), (*ref, base, base_x)

    ours, refs = both(jnp.asarray(R), jnp.asarray(x), jnp.asarray(v))
    for name, a, b in zip(ours._fields, ours, refs):
        for i in range(len(x)):
            if name.startswith("base") and problem.potential is None:
                assert np.all(np.asarray(a[i]) == 0)
                continue
            assert _rel_max(a[i], b[i]) <= 1e-13, (name, x[i], a[i], b[i])


@pytest.mark.parametrize("problem_name", list(PROBLEMS))
@pytest.mark.parametrize("map_name", list(MAPS))
def test_chart_dynamics_equal_the_chart_lagrangian_problem(map_name, problem_name):
    # The closed-form chart ODE (ChartDynamics) against the autodiff Euler-Lagrange acceleration of the
    # chart Lagrangian (LagrangianProblem), and its inverse Legendre transform against the velocity whose
    # momentum it is given.
    tau, problem = MAPS[map_name], PROBLEMS[problem_name]
    R, x, v = _chart_points(np.random.default_rng(12), 50)
    x = x / 2  # |x| < 1.5, where T is well conditioned for both charts (dexp_{-x} is singular at 2 pi)

    @jax.jit
    @jax.vmap
    def both(R, x, v):
        ours, chart = ChartDynamics(tau, problem, R), chart_lagrangian(tau, problem, R)
        p = chart.momentum(x, v)
        return ours.acceleration(x, v), ours.velocity(x, p), chart.acceleration(x, v)

    acc, vel, acc_ref = both(jnp.asarray(R), jnp.asarray(x), jnp.asarray(v))
    for i in range(len(x)):
        assert _rel_max(acc[i], acc_ref[i]) <= 1e-12, (x[i], acc[i], acc_ref[i])
        np.testing.assert_allclose(vel[i], v[i], rtol=0, atol=1e-13 * np.abs(v[i]).max())


def test_chart_terms_are_finite_and_differentiable_at_zero():
    # The double wheres of so3.dexp_coefficients: the RK4 guess starts at x = 0, and symplecticity_defect
    # differentiates the step through it.
    problem = PROBLEMS["pendulum"]
    for tau in MAPS.values():
        def terms(x, tau=tau):
            return chart_terms(tau, problem, jnp.eye(3), x, jnp.array([0.5, -1.0, 2.0]))
        assert all(np.all(np.isfinite(t)) for t in terms(jnp.zeros(3)))
        assert all(np.all(np.isfinite(t)) for t in jax.jacfwd(terms)(jnp.zeros(3)))


# --- the steps: residuals, Jacobians, steps, trajectories ---------------------------------------------


def _step_states(rng, n, problem, unknowns=(1, 3), scale=1.0):
    """n attitudes, body momenta Pi = J Omega (Omega normal, 1 rad/s per axis) and unknowns of the given
    shape, normal times ``scale``."""
    R = np.asarray(jax.vmap(so3.exp)(jnp.asarray(rng.standard_normal((n, 3)))))
    Pi = rng.standard_normal((n, 3)) @ np.asarray(problem.inertia).T
    return R, Pi, scale * rng.standard_normal((n, *unknowns))


@pytest.mark.parametrize("problem_name", list(PROBLEMS))
@pytest.mark.parametrize("map_name", list(MAPS))
@pytest.mark.parametrize("family", list(FAMILIES))
def test_structured_residual_and_jacobian_equal_the_autodiff_reference(family, map_name, problem_name):
    make, h = FAMILIES[family]
    method, problem = make(MAPS[map_name]), PROBLEMS[problem_name]
    # spectral: chart coefficients c_1..c_n, of the size of a step's (|c_n| ~ h |Omega|); hp: node velocities
    shape, scale = ((method.n_points - 1, 3), 0.3) if family == "spectral" else ((method.stages, 3), 1.0)
    R, Pi, U = _step_states(np.random.default_rng(13), 50, problem, shape, scale)

    @jax.jit
    @jax.vmap
    def evaluate(R, Pi, U):
        def reference(U):
            return method.reference_residual(problem, R, Pi, U, h)

        return (method.residual(problem, R, Pi, U, h), reference(U), method.jacobian(problem, R, Pi, U, h),
                jax.jacfwd(reference)(U), jax.jacfwd(lambda U: method.residual(problem, R, Pi, U, h))(U))

    r, r_ref, jac, jac_ref, jac_own = evaluate(jnp.asarray(R), jnp.asarray(Pi), jnp.asarray(U))
    for i in range(len(R)):
        # The residuals are differences of terms of the size of Pi and of dS/dc: round-off relative to those.
        assert np.max(np.abs(r[i] - r_ref[i])) <= 1e-14 * max(np.abs(r_ref[i]).max(), np.abs(Pi[i]).max()), i
        assert _rel_max(jac[i], jac_ref[i]) <= 1e-12, (i, _rel_max(jac[i], jac_ref[i]))
        assert _rel_max(jac[i], jac_own[i]) <= 1e-12, (i, _rel_max(jac[i], jac_own[i]))


@pytest.mark.parametrize("problem_name", ["free_body", "pendulum"])
@pytest.mark.parametrize("map_name", ["cayley", pytest.param("exp", marks=pytest.mark.slow)])
@pytest.mark.parametrize("family", list(FAMILIES))
def test_structured_step_equals_the_reference_step(family, map_name, problem_name):
    # One step from 20 random states: both solve the same equations to the Newton tolerance in the
    # quadratic regime, from guesses that differ by round-off, so they end at the same root to round-off.
    # h = 0.2: random attitudes include the inverted pendulum, which swings ~3 rad in the suites' h = 0.6,
    # past what either Newton solve converges from.
    make, h = FAMILIES[family][0], 0.2
    problem = PROBLEMS[problem_name]
    R0, Pi0, _ = _step_states(np.random.default_rng(14), 20, problem)

    def step(method):
        def one(R, Pi):
            carry, info = method.step(problem, method.init(problem, (R, Pi), h), h)
            return carry.state, info.converged
        return jax.jit(jax.vmap(one))(R0, Pi0)

    (R, Pi), ok = step(make(MAPS[map_name]))
    (R_ref, Pi_ref), ok_ref = step(make(MAPS[map_name], reference=True))
    assert np.all(ok) and np.all(ok_ref)
    np.testing.assert_allclose(R, R_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(Pi, Pi_ref, rtol=0, atol=1e-14 * np.max(np.abs(Pi_ref)))
