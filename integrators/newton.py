"""The one nonlinear solver: Newton's method with an autodiff Jacobian.

Solves F(x) = 0 for x of any shape (flattened internally):
x_{k+1} = x_k - J(x_k)^{-1} F(x_k), J = dF/dx by forward-mode autodiff.
It stops when the Newton correction is below ``tol * (1 + ||x||_inf)``
(max norm): in the quadratic regime the error after that step is of order
the square of the correction, so the iterate is at round-off.  It also stops
at ``max_iter`` or on a non-finite correction; ``converged`` is False then.

The whole loop is a ``lax.while_loop``, so it runs under ``jit`` and
``vmap`` and every implicit method reports its cost the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["NewtonResult", "NewtonSettings", "newton_solve"]


@dataclass(frozen=True)
class NewtonSettings:
    """Newton's stopping rule: correction below ``tol * (1 + ||x||_inf)``, at most ``max_iter`` corrections."""

    tol: float = 1e-12
    max_iter: int = 30

    def __post_init__(self):
        if isinstance(self.tol, bool) or not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol)
                                              and self.tol > 0):
            raise ValueError(f"`tol` must be a finite positive number, got {self.tol!r}.")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"`max_iter` must be an integer >= 1, got {self.max_iter!r}.")


class NewtonResult(NamedTuple):
    x: jax.Array
    iterations: jax.Array  # int32: Newton corrections taken
    residual: jax.Array  # ||F(x)||_inf at the returned x
    converged: jax.Array  # bool


def _solve(A, b):
    """A^-1 b; 3x3 systems by Cramer's rule (vmapped over an ensemble, batched LAPACK calls on 3x3
    matrices cost more than the rest of an LGVI step)."""
    if A.shape != (3, 3):
        return jnp.linalg.solve(A, b)
    c0, c1, c2 = A[:, 0], A[:, 1], A[:, 2]
    c12 = jnp.cross(c1, c2)
    return jnp.stack([b @ c12, c0 @ jnp.cross(b, c2), c0 @ jnp.cross(c1, b)]) / (c0 @ c12)


def newton_solve(F, x0, settings: NewtonSettings = NewtonSettings()) -> NewtonResult:
    tol, max_iter = settings.tol, settings.max_iter
    shape = jnp.shape(x0)
    x0 = jnp.ravel(jnp.asarray(x0))

    def flat_F(x):
        return jnp.ravel(F(jnp.reshape(x, shape)))

    def cond(carry):
        _, it, done, finite = carry
        return (it < max_iter) & ~done & finite

    def body(carry):
        x, it, _, _ = carry
        dx = _solve(jax.jacfwd(flat_F)(x), flat_F(x))
        x_new = x - dx
        size = jnp.max(jnp.abs(dx))
        done = size <= tol * (1.0 + jnp.max(jnp.abs(x_new)))
        return x_new, it + 1, done, jnp.isfinite(size)

    init = (x0, jnp.int32(0), jnp.bool_(False), jnp.bool_(True))
    x, it, done, finite = lax.while_loop(cond, body, init)
    residual = jnp.max(jnp.abs(flat_F(x))) if x.size else jnp.float64(0.0)
    return NewtonResult(jnp.reshape(x, shape), it, residual, done & finite & jnp.isfinite(residual))
