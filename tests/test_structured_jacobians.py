"""Structured Newton matrices against forward-mode autodiff of the same residual, at 50 random states.

Every implicit vector-space family assembles its Newton matrix from per-point (or per-stage) Hessians of
L or H and constant matrices (integrators/galerkin.py, hp_collocation.py, sprk.py); ``jax.jacfwd`` of
the residual is the reference.  The two are the same sums of the same products taken in another order,
so they agree to round-off: each entry sums at most 4 r d <= 400 products of a few factors, each
rounded to eps = 1.1e-16 relative, which bounds the difference by ~1e-13 of the largest entry; 1e-12
leaves a factor 10 for cancellation among the terms.  A wrong term (a missing h, a transposed block, a
dropped coupling) is an O(1) relative error.

Problems: Kepler (d = 2), a double pendulum (mass matrix depending on q, so L_qv and H_qp do not
vanish), and three bodies in space (d = 9, a dense potential Hessian).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import HamiltonianProblem, LagrangianProblem
from integrators.galerkin import GalerkinVI
from integrators.hp_collocation import HPCollocation, HPPositive

SAMPLES = 50
RELATIVE = 1e-12


def _kepler():
    def lagrangian(q, v):
        return 0.5 * v @ v + 1.0 / jnp.sqrt(q @ q)

    def hamiltonian(q, p):
        return 0.5 * p @ p - 1.0 / jnp.sqrt(q @ q)

    return LagrangianProblem(lagrangian, 2), HamiltonianProblem(hamiltonian, 2)


def _double_pendulum():
    """Unit masses and lengths, g = 1: M(q) = [[2, c], [c, 1]], c = cos(q1 - q2)."""
    def mass(q):
        c = jnp.cos(q[0] - q[1])
        return jnp.array([[2.0, c], [c, 1.0]])

    def potential(q):
        return -2.0 * jnp.cos(q[0]) - jnp.cos(q[1])

    def lagrangian(q, v):
        return 0.5 * v @ mass(q) @ v - potential(q)

    def hamiltonian(q, p):
        return 0.5 * p @ jnp.linalg.solve(mass(q), p) + potential(q)

    return LagrangianProblem(lagrangian, 2), HamiltonianProblem(hamiltonian, 2)


def _three_bodies():
    m = jnp.array([1.0, 0.1, 0.01])
    i, j = np.triu_indices(3, 1)

    def potential(q):
        x = q.reshape(3, 3)
        return -jnp.sum(m[i] * m[j] / jnp.linalg.norm(x[i] - x[j], axis=1))

    def lagrangian(q, v):
        return 0.5 * jnp.sum(m[:, None] * v.reshape(3, 3) ** 2) - potential(q)

    def hamiltonian(q, p):
        return 0.5 * jnp.sum(p.reshape(3, 3) ** 2 / m[:, None]) + potential(q)

    return LagrangianProblem(lagrangian, 9), HamiltonianProblem(hamiltonian, 9)


PROBLEMS = {"kepler": _kepler, "double-pendulum": _double_pendulum, "three-bodies": _three_bodies}
STEP = {"kepler": 0.5, "double-pendulum": 0.3, "three-bodies": 0.2}


def _states(name, rng):
    """(q, p) samples away from the singularities: Kepler |q| in [0.5, 1.5], bodies on separated shells."""
    if name == "kepler":
        angle, radius = rng.uniform(0, 2 * np.pi, SAMPLES), rng.uniform(0.5, 1.5, SAMPLES)
        q = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
        return q, rng.normal(0, 1, (SAMPLES, 2))
    if name == "double-pendulum":
        return rng.uniform(-2, 2, (SAMPLES, 2)), rng.normal(0, 1, (SAMPLES, 2))
    directions = rng.normal(0, 1, (SAMPLES, 3, 3))
    directions /= np.linalg.norm(directions, axis=2, keepdims=True)
    q = (directions * np.array([0.0, 1.0, 3.0])[None, :, None]).reshape(SAMPLES, 9)
    return q, rng.normal(0, 0.3, (SAMPLES, 9))


def _max_relative_error(method, problem, unknowns, q, p, h):
    def errors(q, p, x):
        residual, jacobian = method.newton_system(problem, q, p, h)
        reference = jax.jacfwd(lambda y: jnp.ravel(residual(y)))(x).reshape(x.size, x.size)
        return jnp.max(jnp.abs(jacobian(x) - reference)) / jnp.max(jnp.abs(reference))

    return float(jnp.max(jax.jit(jax.vmap(errors))(jnp.asarray(q), jnp.asarray(p), jnp.asarray(unknowns))))


VARIATIONAL = {
    "spectral-legendre-12": integrators.get("spectral-legendre-12"),  # modal basis
    "spectral-cheb-12": integrators.get("spectral-cheb-12"),  # nodal basis
    "galerkin-lobatto-4-gauss-5": integrators.get("galerkin-lobatto-4-gauss-5"),
    "galerkin-lobatto-3-lobatto-5": GalerkinVI(3, "lobatto", "lobatto", 5),
}
REVERSE = {"hp-gauss-3": HPCollocation(3), "hp-cheb-12": HPCollocation(12, "cheb"),
           "hp-gauss-5-gauss-8": HPCollocation(5, "gauss", "gauss", 8)}
POSITIVE = {"hp-positive-cheb-10": HPPositive(10), "hp-positive-lobatto-6-lobatto-8": HPPositive(6, "lobatto", "lobatto", 8)}
SPRKS = ["sprk-gauss-1", "sprk-gauss-3", "sprk-lobatto-3"]


def _cases(methods):
    return [pytest.param(m, p, id=f"{m}-{p}") for m in methods for p in PROBLEMS]


@pytest.mark.parametrize(("method", "problem"), _cases(VARIATIONAL))
def test_galerkin_jacobian_is_the_autodiff_one(method, problem):
    vi, (lagrangian, _), rng = VARIATIONAL[method], PROBLEMS[problem](), np.random.default_rng(1)
    q, p = _states(problem, rng)
    # coefficients of curves through q + O(0.1) at the nodes (nodal and modal bases alike)
    samples = q[:, None, :] + 0.1 * rng.normal(0, 1, (SAMPLES, vi.degree + 1, q.shape[1]))
    unknowns = np.einsum("jk,nkd->njd", vi._basis.guess_to_coeffs, samples)[:, 1:]
    assert _max_relative_error(vi, lagrangian, unknowns, q, p, STEP[problem]) <= RELATIVE


@pytest.mark.parametrize(("method", "problem"), _cases(["spectral-legendre-12", "galerkin-lobatto-3-lobatto-5"]))
def test_galerkin_gradient_is_the_autodiff_gradient_of_the_action(method, problem):
    vi, (lagrangian, _), rng = VARIATIONAL[method], PROBLEMS[problem](), np.random.default_rng(2)
    q, _ = _states(problem, rng)
    samples = q[:, None, :] + 0.1 * rng.normal(0, 1, (SAMPLES, vi.degree + 1, q.shape[1]))
    coeffs = jnp.asarray(np.einsum("jk,nkd->njd", vi._basis.guess_to_coeffs, samples))
    h = STEP[problem]

    def error(c):
        reference = jax.grad(vi.action, argnums=1)(lagrangian, c, h)
        return jnp.max(jnp.abs(vi.gradient(lagrangian, c, h) - reference)) / jnp.max(jnp.abs(reference))

    assert float(jnp.max(jax.jit(jax.vmap(error))(coeffs))) <= RELATIVE


@pytest.mark.parametrize(("method", "problem"), _cases(REVERSE))
def test_hp_reverse_order_jacobian_is_the_autodiff_one(method, problem):
    hp, (lagrangian, _), rng = REVERSE[method], PROBLEMS[problem](), np.random.default_rng(3)
    q, p = _states(problem, rng)
    velocities = p[:, None, :] + 0.3 * rng.normal(0, 1, (SAMPLES, hp.stages, q.shape[1]))
    assert _max_relative_error(hp, lagrangian, velocities, q, p, STEP[problem]) <= RELATIVE


@pytest.mark.parametrize(("method", "problem"), _cases(POSITIVE))
def test_hp_positive_order_jacobian_is_the_autodiff_one(method, problem):
    hp, (lagrangian, _), rng = POSITIVE[method], PROBLEMS[problem](), np.random.default_rng(4)
    q, p = _states(problem, rng)
    controls = q[:, None, :] + 0.1 * rng.normal(0, 1, (SAMPLES, hp.stages, q.shape[1]))
    assert _max_relative_error(hp, lagrangian, controls, q, p, STEP[problem]) <= RELATIVE


@pytest.mark.parametrize(("method", "problem"), _cases(SPRKS))
def test_sprk_jacobian_is_the_autodiff_one(method, problem):
    sprk, (_, hamiltonian), rng = integrators.get(method), PROBLEMS[problem](), np.random.default_rng(5)
    q, p = _states(problem, rng)
    slopes = rng.normal(0, 1, (SAMPLES, 2, sprk.tableau.A.shape[0], q.shape[1]))
    assert _max_relative_error(sprk, hamiltonian, slopes, q, p, STEP[problem]) <= RELATIVE
