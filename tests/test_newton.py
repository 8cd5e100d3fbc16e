"""The Newton solver's linear algebra and its "reuse" variant (integrators/newton.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from integrators.newton import NewtonSettings, linear_solve, newton_solve


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_linear_solve_is_the_lapack_solution(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n)) + n * np.eye(n)  # condition number O(1): the solutions agree to ~eps
    b = rng.normal(size=n)
    np.testing.assert_allclose(np.asarray(linear_solve(jnp.asarray(A), jnp.asarray(b))), np.linalg.solve(A, b),
                               rtol=1e-13, atol=0)


def _system():
    """x^3 + A x = b, componentwise cube: a smooth system whose root is well conditioned (A diagonally dominant)."""
    rng = np.random.default_rng(0)
    A = jnp.asarray(rng.normal(size=(6, 6)) + 4 * np.eye(6))
    b = jnp.asarray(rng.normal(size=6))
    return (lambda x: x**3 + A @ x - b), (lambda x: jnp.diag(3 * x**2) + A)


def _solve_counting_jacobians(mode):
    F, J = _system()
    calls = []

    def jacobian(x):
        jax.debug.callback(lambda: calls.append(1))
        return J(x)

    result = jax.jit(lambda x0: newton_solve(F, x0, NewtonSettings(jacobian=mode), jacobian))(jnp.full(6, 2.0))
    jax.effects_barrier()
    return result, len(calls)


def test_reuse_takes_newtons_iterates_with_fewer_factorizations():
    full, full_jacobians = _solve_counting_jacobians("full")
    reuse, reuse_jacobians = _solve_counting_jacobians("reuse")
    assert bool(full.converged) and bool(reuse.converged)
    assert int(reuse.iterations) == int(full.iterations) == full_jacobians
    assert reuse_jacobians < full_jacobians
    # both end within round-off of the root: the last correction (<= tol = 1e-12) is contracted by the
    # kept Jacobian's error, ~1e-4, so what remains is ~1e-16, below an ulp of 1 + |x|
    np.testing.assert_allclose(np.asarray(reuse.x), np.asarray(full.x), rtol=0, atol=1e-15)


def test_a_fixed_iteration_count_refuses_reuse():
    # a fixed count is for jax.vmap, under which reuse's second loop cannot skip factorizations
    with pytest.raises(ValueError, match="`fixed_iterations` takes jacobian='full' or 'simplified'"):
        NewtonSettings(jacobian="reuse", fixed_iterations=3)
