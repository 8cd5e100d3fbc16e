"""Reverse-mode derivatives through implicit methods against central finite differences.

Each implicit step's Newton solve is differentiated implicitly (integrators/newton.py: F(x*(theta), theta)
= 0 gives dx*/dtheta = -F_x^{-1} F_theta), so ``jax.jacrev`` through ``integrators.solve`` is the derivative
of the discrete map.  It is checked, for ``sprk-gauss-2`` (Kepler, Hamiltonian form), a spectral VI
(Kepler, Lagrangian form) and ``lgvi-cayley`` (the 3D pendulum on SO(3)), against the central difference
D(d) = (f(theta + d e) - f(theta - d e)) / 2d of the final state, with respect to every component of the
initial state and to one parameter of the problem (the gravitational parameter, the weight).

The tolerance comes from the difference itself.  D(d) = f' + d^2 f'''/6 + O(d^4): the truncation error of
D(d) is (D(d) - D(2d)) / 3 up to O(d^4), so ``3 |D(d) - D(2d)| / 3 + ...`` bounds it with margin.  The
Newton solves stop within ``tol (1 + |x|)`` of the root, which perturbs the final state by at most about
``steps * tol * (1 + |x|) * growth``; divided by 2d, that bounds the difference's solve error.  Both are
far below the derivatives (O(1)); a wrong derivative (an unrolled or stopped gradient, a missing
parameter term) is off by O(1).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import HamiltonianProblem, LagrangianProblem, RigidBodyProblem, so3

TOL = 1e-14  # Newton's stopping rule for these runs: the solve error stays below the differences' own
STEPS = 8
D = 1e-4


def _kepler_hamiltonian(mu):
    return HamiltonianProblem(lambda q, p: 0.5 * p @ p - mu / jnp.linalg.norm(q), dim=2, separable=True)


def _kepler_lagrangian(mu):
    return LagrangianProblem(lambda q, v: 0.5 * v @ v + mu / jnp.linalg.norm(q), dim=2)


E3, RHO = jnp.array([0.0, 0.0, 1.0]), jnp.array([0.0, 0.0, 0.3])


def _pendulum(mg):
    return RigidBodyProblem(np.diag([0.13, 0.28, 0.17]), lambda R: -mg * E3 @ R @ RHO)


R0 = np.asarray(so3.exp(jnp.array([0.3, -0.5, 0.2])))

# (method, problem of the parameter, h, initial state, parameter, the state as a vector: theta -> (q0, p0))
CASES = {
    "sprk-gauss-2": (_kepler_hamiltonian, 0.1, np.array([0.6, 0.0, 0.0, 1.6]), 1.0,
                     lambda x: (x[:2], x[2:])),
    "spectral-legendre-8": (_kepler_lagrangian, 0.5, np.array([0.6, 0.0, 0.0, 1.6]), 1.0,
                            lambda x: (x[:2], x[2:])),
    # on the group: the initial attitude R0 exp(hat(xi)), xi near 0, and the body momentum
    "lgvi-cayley": (_pendulum, 0.05, np.array([0.0, 0.0, 0.0, 0.02, -0.03, 0.01]), 0.3 * 9.81,
                    lambda x: (R0 @ so3.exp(x[:3]), x[3:])),
}


def _final(name):
    make, h, x0, param, state = CASES[name]
    method = integrators.get(name, tol=TOL)

    def final(x, param):
        (q, p), infos = integrators.solve(method, make(param), state(x), h, STEPS)
        return jnp.concatenate([jnp.ravel(q[-1]), jnp.ravel(p[-1])]), infos.converged.all()

    return final, x0, param


@pytest.mark.parametrize("name", list(CASES))
def test_reverse_mode_derivatives_match_central_differences(name):
    final, x0, param = _final(name)
    x0 = jnp.asarray(x0)
    (d_state, d_param), converged = jax.jacrev(final, argnums=(0, 1), has_aux=True)(x0, jnp.float64(param))
    assert bool(converged)
    value = jax.jit(lambda x, a: final(x, a)[0])
    theta = np.concatenate([np.asarray(x0), [param]])

    def f(t):
        return np.asarray(value(jnp.asarray(t[:-1]), jnp.float64(t[-1])))

    def central(d):
        cols = []
        for i in range(len(theta)):
            e = np.zeros_like(theta)
            e[i] = d
            cols.append((f(theta + e) - f(theta - e)) / (2 * d))
        return np.stack(cols, axis=1)

    fd, fd2 = central(D), central(2 * D)
    truncation = np.abs(fd - fd2)  # 3x D(d)'s truncation error, to O(d^4)
    solve_noise = STEPS * TOL * (1 + np.max(np.abs(f(theta)))) * 10 / (2 * D)  # growth 10 over 8 short steps
    exact = np.concatenate([np.asarray(d_state), np.asarray(d_param)[:, None]], axis=1)
    assert np.max(np.abs(exact)) > 0.1  # the derivatives are not trivially small
    np.testing.assert_array_less(np.abs(exact - fd), truncation + solve_noise + 1e-12)


def test_forward_and_reverse_mode_agree():
    """The implicit derivative is one linear map: jacfwd and jacrev give it to round-off."""
    final, x0, param = _final("spectral-legendre-8")
    rev = jax.jacrev(lambda x: final(x, param)[0])(jnp.asarray(x0))
    fwd = jax.jacfwd(lambda x: final(x, param)[0])(jnp.asarray(x0))
    np.testing.assert_allclose(rev, fwd, rtol=1e-10, atol=1e-12)
