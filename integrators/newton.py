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

Derivatives: the solve is ``lax.custom_root``, so JAX differentiates its root implicitly, F(x*(theta),
theta) = 0 giving dx*/dtheta = -(dF/dx)^-1 dF/dtheta with dF/dx formed by forward-mode autodiff at the
root, in forward and reverse mode (``jax.grad`` through a trajectory); the Newton iterations themselves
are never differentiated.  The iterates, and so the trajectories, are those of the loops alone.

3x3 systems are solved by Cramer's rule.  In the component form (x a tuple of 3 scalar arrays, see
:func:`newton_solve`) that is all scalar expressions, for kernels vmapped over large ensembles.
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


def _cramer(A, b):
    """:func:`_solve`'s Cramer's rule in the component form: A given as rows of scalars and b as 3
    scalars, x_i = det(A with column i replaced by b) / det A, each determinant the triple product
    c_0 . (c_1 x c_2) of its columns.  (The array form keeps its vector products, so that the
    iterates of the methods that use it stay bit-identical.)"""
    c0, c1, c2 = ((A[0][j], A[1][j], A[2][j]) for j in range(3))
    det = _triple(c0, c1, c2)
    return _triple(b, c1, c2) / det, _triple(c0, b, c2) / det, _triple(c0, c1, b) / det


def _triple(u, v, w):
    """u . (v x w)."""
    return (u[0] * (v[1] * w[2] - v[2] * w[1]) + u[1] * (v[2] * w[0] - v[0] * w[2])
            + u[2] * (v[0] * w[1] - v[1] * w[0]))


def _max_abs(v):
    out = jnp.abs(v[0])
    for x in v[1:]:
        out = jnp.maximum(out, jnp.abs(x))
    return out


def newton_solve(F, x0, settings: NewtonSettings = NewtonSettings(), jacobian=None) -> NewtonResult:
    """Solve F(x) = 0 from x0; ``jacobian(x)`` is dF/dx as an (n, n) matrix of the flattened x and F.

    Component form: where x0 is a tuple of 3 scalar arrays (as in integrators/so3.py), F(x) is a tuple
    of 3, ``jacobian(x)`` (then required) a tuple of 3 rows of 3, and each correction is Cramer's rule in
    scalar expressions: under ``jax.vmap`` the whole iteration is elementwise on per-member arrays, with
    no stacking, slicing or batched products.  The iterates are those of the array form, to round-off.
    """
    if isinstance(x0, tuple):
        if len(x0) != 3 or jacobian is None:
            raise ValueError("the component form takes 3 components and a `jacobian`.")
        correct, residual_norm = _component_form(F, x0, settings, jacobian)

        def solve_components(_, x0):
            x, it, done, finite = _iterate(correct, x0, settings)
            return x, _diagnostics(it, residual_norm(x), done & finite)

        x, aux = lax.custom_root(F, x0, solve_components, _component_tangent_solve, has_aux=True)
        return NewtonResult(x, *_from_diagnostics(aux))

    shape = jnp.shape(x0)
    x0 = jnp.ravel(jnp.asarray(x0))

    def flat_F(x):
        return jnp.ravel(F(jnp.reshape(x, shape)))

    def flat_J(x):
        if jacobian is None or settings.autodiff:
            return jax.jacfwd(flat_F)(x)
        return jnp.reshape(jacobian(jnp.reshape(x, shape)), (x.size, x.size))

    def solve(_, x0):
        x, it, done, finite = _array_form(flat_F, flat_J, x0, settings)
        residual = jnp.max(jnp.abs(flat_F(x))) if x.size else jnp.zeros((), x.dtype)
        return x, _diagnostics(it, residual, done & finite)

    x, aux = lax.custom_root(flat_F, x0, solve, _tangent_solve, has_aux=True) if x0.size else solve(flat_F, x0)
    return NewtonResult(jnp.reshape(x, shape), *_from_diagnostics(aux))


# custom_root's derivative rule gives its aux outputs tangents of their own dtype, which JAX refuses for
# integer and boolean outputs: the diagnostics cross it as floats (exact: counts below 2^24).
def _diagnostics(iterations, residual, converged):
    return jnp.stack([iterations.astype(residual.dtype), residual,
                      (converged & jnp.isfinite(residual)).astype(residual.dtype)])


def _from_diagnostics(aux):
    """(iterations, residual, converged) of NewtonResult."""
    return aux[0].astype(jnp.int32), aux[1], aux[2] > 0


def _tangent_solve(g, y):
    """dF/dx^-1 y for the implicit derivative, with g the linear map dF/dx at the root."""
    return linear_solve(jax.jacfwd(g)(y), y)


def _component_tangent_solve(g, y):
    """:func:`_tangent_solve` in the component form: the columns of dF/dx are g of the unit vectors."""
    one, zero = jnp.ones_like(y[0]), jnp.zeros_like(y[0])
    columns = [g(e) for e in ((one, zero, zero), (zero, one, zero), (zero, zero, one))]
    return _cramer(tuple(tuple(columns[j][i] for j in range(3)) for i in range(3)), y)


def _array_form(flat_F, flat_J, x0, settings):
    """The corrections of the array form from x0: (x, iterations, done, finite) as :func:`_iterate`."""
    mode = settings.jacobian

    def correct_with(factored):
        def correct(x):
            dx = _solve(factored, flat_F(x))
            return _accept(x - dx, jnp.max(jnp.abs(dx)), jnp.max(jnp.abs(x - dx)), settings.tol)
        return correct

    if mode == "simplified":
        return _iterate(correct_with(_factor(flat_J(x0))), x0, settings)
    if mode == "full":
        return _iterate(lambda x: correct_with(_factor(flat_J(x)))(x), x0, settings)
    # "reuse": Newton until a correction is small, then chord steps with its factorization
    def newton_cond(carry):
        _, it, done, finite, _, small = carry
        return (it < settings.max_iter) & ~done & finite & ~small

    def newton_body(carry):
        x, it = carry[:2]
        factored = _factor(flat_J(x))
        dx = _solve(factored, flat_F(x))
        x_new, done, finite = _accept(x - dx, jnp.max(jnp.abs(dx)), jnp.max(jnp.abs(x - dx)), settings.tol)
        small = jnp.max(jnp.abs(dx)) <= REUSE_BELOW * (1.0 + jnp.max(jnp.abs(x_new)))
        return x_new, it + 1, done, finite, factored, small

    unset = jax.tree_util.tree_map(jnp.zeros_like, jax.eval_shape(_factor, jnp.zeros((x0.size,) * 2, x0.dtype)))
    x, it, done, finite, fixed, _ = lax.while_loop(
        newton_cond, newton_body, (x0, jnp.int32(0), jnp.bool_(False), jnp.bool_(True), unset, jnp.bool_(False)))
    return _iterate(correct_with(fixed), x, settings, start=(it, done, finite))


def _component_form(F, x0, settings, jacobian):
    """``correct`` and the residual norm of the component form (see :func:`newton_solve`)."""
    fixed = jacobian(x0) if settings.jacobian == "simplified" else None

    def correct(x):
        dx = _cramer(jacobian(x) if fixed is None else fixed, F(x))
        x_new = tuple(a - d for a, d in zip(x, dx))
        # The size of the step taken, x_new - x (dx to within an ulp of x): dx itself then is not
        # needed past x_new, so under vmap it is not stored apart from x_new.
        return _accept(x_new, _max_abs(tuple(a - b for a, b in zip(x_new, x))), _max_abs(x_new), settings.tol)

    return correct, lambda x: _max_abs(F(x))


def _accept(x_new, size, x_size, tol):
    """One correction's outcome: the new iterate, whether it met the stopping rule, whether it is finite."""
    return x_new, size <= tol * (1.0 + x_size), jnp.isfinite(size)


def _iterate(correct, x0, settings, start=None):
    """Corrections from x0: (x, iterations, last one met the stopping rule, last one finite); ``start``
    continues a solve that has taken ``(iterations, done, finite)`` already.

    With ``fixed_iterations = k`` the first k - 1 corrections run in a ``fori_loop`` that carries x
    alone (their tests are dead code), and the k-th is tested: the result is that of k tested ones."""
    if settings.fixed_iterations is not None:
        x = lax.fori_loop(0, settings.fixed_iterations - 1, lambda _, x: correct(x)[0], x0)
        x, done, finite = correct(x)
        return x, jnp.int32(settings.fixed_iterations), done, finite

    def cond(carry):
        _, it, done, finite = carry
        return (it < settings.max_iter) & ~done & finite

    def body(carry):
        x, it, _, _ = carry
        x, done, finite = correct(x)
        return x, it + 1, done, finite

    it, done, finite = start or (jnp.int32(0), jnp.bool_(False), jnp.bool_(True))
    return lax.while_loop(cond, body, (x0, it, done, finite))
