"""The nonlinear solves: Newton's method, full or simplified, adaptive or with a fixed iteration count.

Solves F(x) = 0 for x of any shape (flattened internally) by

    x_{k+1} = x_k - J_k^{-1} F(x_k),

with J_k = dF/dx(x_k) (``jacobian="full"``), J_0 at the starting point for every correction
(``"simplified"``: one Jacobian and one factorization per solve, linear convergence; HLW Section
VIII.5), or J_k until a correction falls below ``REUSE_BELOW`` and that J_k from there on (``"reuse"``:
Newton's iterates and round-off accuracy for one or two fewer factorizations per solve; for systems of
a few unknowns the second loop costs more than the factorizations it saves).  The Jacobian is
the method's structured one where it passes ``jacobian``, else forward-mode autodiff of F (the
reference that structured Jacobians are tested against; ``autodiff=True`` uses it even where the
method passes one, to check or time a method against it).

Stopping rule: the correction is below ``tol * (1 + ||x||_inf)`` (max norm); in the quadratic regime the
error after that step is of order the square of the correction, so the iterate is at round-off.  The
adaptive solve (a ``lax.while_loop``) also stops at ``max_iter`` or on a non-finite correction.  With
``fixed_iterations = k`` it takes exactly k corrections in a ``lax.fori_loop`` (under ``jax.vmap`` every
member of an ensemble then does the same work, with no convergence test per iteration), and
``converged`` still says whether the last correction met the rule: a member that needed more is
reported, never silently wrong.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg
from jax import lax

__all__ = ["NewtonResult", "NewtonSettings", "linear_solve", "newton_solve"]

JACOBIANS = ("full", "simplified", "reuse")
# "reuse" keeps the Jacobian of the first iterate whose correction is below REUSE_BELOW (1 + ||x||): that
# iterate is within ~1e-4 of the root, so the kept matrix contracts every later correction by ~1e-4 and
# the error after the stopping correction (<= tol) is ~1e-4 tol, below round-off at the default tol.
# The two phases run as two loops: a conditional refresh inside one loop cost ~9 us an iteration (n = 54).
REUSE_BELOW = 1e-4


def _positive_int(value, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"`{name}` must be an integer >= 1, got {value!r}.")


@dataclass(frozen=True)
class NewtonSettings:
    """Stopping rule and variant of the Newton solve (module docstring)."""

    tol: float = 1e-12
    max_iter: int = 30
    jacobian: str = "full"  # "full", "simplified" or "reuse" (module docstring)
    fixed_iterations: int | None = None  # exactly this many corrections (fori_loop), e.g. for ensembles
    autodiff: bool = False  # jacfwd of F even where the method passes a structured Jacobian (the reference)

    def __post_init__(self):
        if isinstance(self.tol, bool) or not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol)
                                              and self.tol > 0):
            raise ValueError(f"`tol` must be a finite positive number, got {self.tol!r}.")
        _positive_int(self.max_iter, "max_iter")
        if self.jacobian not in JACOBIANS:
            raise ValueError(f"`jacobian` must be one of {', '.join(JACOBIANS)}, got {self.jacobian!r}.")
        if self.fixed_iterations is not None:
            _positive_int(self.fixed_iterations, "fixed_iterations")
            if self.jacobian == "reuse":
                raise ValueError("`fixed_iterations` takes jacobian='full' or 'simplified': under jax.vmap, "
                                 "where a fixed count is for, 'reuse' cannot skip a factorization.")


class NewtonResult(NamedTuple):
    x: jax.Array
    iterations: jax.Array  # int32: Newton corrections taken
    residual: jax.Array  # ||F(x)||_inf at the returned x
    converged: jax.Array  # bool


def _factor(A):
    """A factorization of A for :func:`_solve`: 2x2 and 3x3 systems by Cramer's rule (vmapped over an
    ensemble, batched LAPACK calls on 3x3 matrices cost more than the rest of an LGVI step; a 2x2 LAPACK
    solve costs 15 times the rest of a Kepler acceleration), others by LU with the row permutation formed
    once (``lu_solve`` rebuilds it from the pivots at every solve: 6x the cost of the two triangular
    solves at n = 165, the outer solar system's spectral VI)."""
    if A.shape in ((2, 2), (3, 3)):
        return A
    lu, _, permutation = lax.linalg.lu(A)
    return lu, permutation


def _solve(factored, b):
    if not isinstance(factored, tuple):
        if factored.shape == (2, 2):
            (a, c), (d, e) = factored
            return jnp.stack([e * b[0] - c * b[1], a * b[1] - d * b[0]]) / (a * e - c * d)
        c0, c1, c2 = factored[:, 0], factored[:, 1], factored[:, 2]
        c12 = jnp.cross(c1, c2)
        return jnp.stack([b @ c12, c0 @ jnp.cross(b, c2), c0 @ jnp.cross(c1, b)]) / (c0 @ c12)
    lu, permutation = factored
    y = jax.scipy.linalg.solve_triangular(lu, b[permutation], lower=True, unit_diagonal=True)
    return jax.scipy.linalg.solve_triangular(lu, y, lower=False)


def linear_solve(A, b):
    """A^-1 b for a small dense A, as the Newton corrections solve it (Cramer's rule for 2x2 and 3x3)."""
    return _solve(_factor(A), b)


def newton_solve(F, x0, settings: NewtonSettings = NewtonSettings(), jacobian=None) -> NewtonResult:
    """Solve F(x) = 0 from x0; ``jacobian(x)`` is dF/dx as an (n, n) matrix of the flattened x and F."""
    tol = settings.tol
    shape = jnp.shape(x0)
    x0 = jnp.ravel(jnp.asarray(x0))

    def flat_F(x):
        return jnp.ravel(F(jnp.reshape(x, shape)))

    def flat_J(x):
        if jacobian is None or settings.autodiff:
            return jax.jacfwd(flat_F)(x)
        return jnp.reshape(jacobian(jnp.reshape(x, shape)), (x.size, x.size))

    mode = settings.jacobian

    def correct(x, factored):
        """One correction with ``factored``: the new iterate, whether it met the stopping rule, whether it
        is finite, and whether it fell below REUSE_BELOW."""
        dx = _solve(factored, flat_F(x))
        x_new = x - dx
        size, scale = jnp.max(jnp.abs(dx)), 1.0 + jnp.max(jnp.abs(x_new))
        return x_new, size <= tol * scale, jnp.isfinite(size), size <= REUSE_BELOW * scale

    fixed = _factor(flat_J(x0)) if mode == "simplified" else None
    if settings.fixed_iterations is not None:  # "full" or "simplified" (NewtonSettings checks)
        def fixed_body(_, carry):
            x = carry[0]
            return correct(x, fixed if mode == "simplified" else _factor(flat_J(x)))[:3]

        x, done, finite = lax.fori_loop(0, settings.fixed_iterations, fixed_body, (x0, jnp.bool_(False), jnp.bool_(True)))
        it = jnp.int32(settings.fixed_iterations)
    else:
        it, x, done, finite = jnp.int32(0), x0, jnp.bool_(False), jnp.bool_(True)
        if mode != "simplified":  # Newton: a factorization at every iterate ("reuse": until one is small)
            def newton_cond(carry):
                it, _, _, done, finite, small = carry
                return (it < settings.max_iter) & ~done & finite & ~small

            def newton_body(carry):
                it, x = carry[:2]
                factored = _factor(flat_J(x))
                x, done, finite, small = correct(x, factored)
                return it + 1, x, factored if mode == "reuse" else None, done, finite, small & (mode == "reuse")

            unset = jax.tree_util.tree_map(jnp.zeros_like, jax.eval_shape(_factor, jnp.zeros((x0.size,) * 2, x0.dtype)))
            it, x, fixed, done, finite, _ = lax.while_loop(
                newton_cond, newton_body, (it, x, unset if mode == "reuse" else None, done, finite, jnp.bool_(False)))
        if mode != "full":  # corrections with one factorization: x0's ("simplified") or the last one ("reuse")
            def chord_cond(carry):
                it, _, done, finite = carry
                return (it < settings.max_iter) & ~done & finite

            def chord_body(carry):
                it, x = carry[:2]
                return it + 1, *correct(x, fixed)[:3]

            it, x, done, finite = lax.while_loop(chord_cond, chord_body, (it, x, done, finite))
    residual = jnp.max(jnp.abs(flat_F(x))) if x.size else jnp.float64(0.0)
    return NewtonResult(jnp.reshape(x, shape), it, residual, done & finite & jnp.isfinite(residual))
