"""Galerkin variational integrators; the spectral VI is the high-degree case.

On each step [t_k, t_k + h] the curve is a polynomial of degree s,
q(t_k + tau h) = sum_{j=0}^{s} c_j phi_j(tau), tau in [0, 1], whose first and
last coefficients are the endpoint values (c_0 = q_k, c_s = q_{k+1}).  The
discrete Lagrangian is an r-point quadrature of the action, extremized over
the interior coefficients (Marsden & West, Acta Numerica 2001, Section 2.6;
Hall & Leok, "Spectral variational integrators", Numer. Math. 130, 2015,
eq. (3.1)):

    S(c) = h sum_i w_i L(q(tau_i), q'(tau_i) / h),
    L_d(q_k, q_{k+1}) = ext_{c_1..c_{s-1}} S(c).

Position-momentum form of the discrete Euler-Lagrange equations: given
(q_k, p_k), solve for c_1, ..., c_s

    p_k = -dS/dc_0,      0 = dS/dc_j  (j = 1..s-1),

then q_{k+1} = c_s and p_{k+1} = dS/dc_s (the discrete Legendre transforms
p_k = -D_1 L_d, p_{k+1} = D_2 L_d).  The map is symplectic for any basis and
quadrature; its order at the step points (``galerkin_order``) is min(2s, 2r)
with r-point Gauss quadrature (Hall & Leok 2015, Theorem 4.1).  With a rule of
r = s points of order p the method is the symplectic partitioned collocation
method at the rule's points (integrators/hp_collocation.py), whose order is
min(p, 2(p - s) + 2): the IIIB-like partner only satisfies C(p - s) (HLW,
Sections II.1.5 and VI.6.4); s-point Clenshaw-Curtis gives 2 (s even) or 4.
With s + 1 Lobatto points it is the (s + 1)-stage Lobatto IIIA-IIIB pair, 2s.  With degree n - 1 and n Gauss points the error falls
geometrically in n for analytic solutions (Hall & Leok 2015, Section 5).

Bases of the same polynomial space (so the same L_d, up to round-off):

- ``control="lobatto"`` / ``"cheb"``: the Lagrange basis through s + 1
  Gauss-Lobatto-Legendre / Chebyshev-Lobatto control points;
- ``control="modal"``: endpoint hats (1 -+ x)/2 and the integrated-Legendre
  bubbles (P_{m+1}(x) - P_{m-1}(x)) / sqrt(2 (2m + 1)), m = 1..s-1, whose
  derivatives sqrt((2m+1)/2) P_m are orthonormal on [-1, 1] (Shen, SIAM J.
  Sci. Comput. 15, 1994).  Its Jacobian is far better conditioned at high
  degree than the nodal one, whose differentiation matrix grows like s^2.

Newton starts from RK4 (``guess_substeps`` substeps) of the Euler-Lagrange
ODE to each interpolation node, which is robust at steps as long as a third
of a Kepler orbit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from integrators import nodes
from integrators.base import Carry, ConvergenceError, ImplicitIntegrator, StepInfo
from integrators.newton import newton_solve
from integrators.problems import LagrangianProblem

__all__ = ["CONTROLS", "QUADRATURES", "GalerkinVI", "euler_lagrange_rk4", "galerkin_order"]

CONTROLS = ("lobatto", "cheb", "modal")
QUADRATURES = ("gauss", "lobatto", "cheb")


class _Basis(NamedTuple):
    tau: np.ndarray  # quadrature points on [0, 1]
    weights: np.ndarray  # quadrature weights on [0, 1] (sum 1)
    values: np.ndarray  # (r, s+1): phi_j(tau_i)
    slopes: np.ndarray  # (r, s+1): d phi_j / d tau at tau_i
    guess_tau: np.ndarray  # (s+1,): where the initial guess is sampled
    guess_to_coeffs: np.ndarray  # (s+1, s+1): samples at guess_tau -> coefficients


def _modal_values(s: int, tau) -> tuple[np.ndarray, np.ndarray]:
    """Modal basis and its tau-derivative at tau (see module docstring)."""
    x = 2.0 * np.asarray(tau, dtype=np.float64) - 1.0
    P = np.stack([nodes.legendre_values(m, x)[0] for m in range(s + 1)], axis=1)
    vals = np.empty((x.size, s + 1))
    dvals = np.empty((x.size, s + 1))
    vals[:, 0], vals[:, s] = (1 - x) / 2, (1 + x) / 2
    dvals[:, 0], dvals[:, s] = -1.0, 1.0  # d/dtau = 2 d/dx
    for m in range(1, s):
        norm = np.sqrt(2.0 * (2 * m + 1))
        vals[:, m] = (P[:, m + 1] - P[:, m - 1]) / norm
        dvals[:, m] = 2.0 * (2 * m + 1) * P[:, m] / norm
    return vals, dvals


def galerkin_order(degree: int, quadrature: str, points: int) -> int | None:
    """Order at the step points of the Galerkin VI of ``degree`` with a ``points``-point rule (module
    docstring); None where no result is established (measure it: ``geomint converge --vary h``)."""
    p = nodes.quadrature_order(quadrature, points)
    if quadrature == "gauss":
        return min(2 * degree, 2 * points)
    if points == degree:
        return min(p, 2 * (p - degree) + 2)
    if quadrature == "lobatto" and points == degree + 1:
        return 2 * degree
    return None


def euler_lagrange_rk4(problem, q, v, times, substeps: int):
    """(q(t), v(t)) at each of ``times`` by RK4 of (q, v)' = (v, a(q, v)) with ``substeps`` steps each.

    The initial guess of the implicit variational methods: robust at steps as
    long as a third of a Kepler orbit.
    """
    def rhs(y):
        return jnp.stack([y[1], problem.acceleration(y[0], y[1])])

    def rk4_to(t_end):
        dt = t_end / substeps

        def substep(_, y):
            k1 = rhs(y)
            k2 = rhs(y + dt / 2 * k1)
            k3 = rhs(y + dt / 2 * k2)
            k4 = rhs(y + dt * k3)
            return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        return lax.fori_loop(0, substeps, substep, jnp.stack([q, v]))

    samples = jax.vmap(rk4_to)(times)
    return samples[:, 0], samples[:, 1]


@dataclass(frozen=True)
class GalerkinVI(ImplicitIntegrator):
    """Galerkin VI of polynomial degree ``degree`` with a ``quad_points``-point rule."""

    degree: int
    control: str = "lobatto"
    quadrature: str = "gauss"
    quad_points: int | None = None  # default degree + 1
    guess_substeps: int = 8

    symplectic: ClassVar[bool] = True
    problem_types: ClassVar[tuple] = (LagrangianProblem,)

    def __post_init__(self):
        if isinstance(self.degree, bool) or int(self.degree) != self.degree or self.degree < 1:
            raise ValueError(f"`degree` must be an integer >= 1, got {self.degree!r}.")
        if self.control not in CONTROLS:
            raise ValueError(f"`control` must be one of {CONTROLS}, got {self.control!r}.")
        if self.quadrature not in QUADRATURES:
            raise ValueError(f"`quadrature` must be one of {QUADRATURES}, got {self.quadrature!r}.")
        least = 1 if self.quadrature == "gauss" else 2
        if self.r < least:
            raise ValueError(f"`quad_points` must be >= {least} for {self.quadrature!r}, got {self.r}.")

    @property
    def r(self) -> int:
        return self.degree + 1 if self.quad_points is None else int(self.quad_points)

    @property
    def quadrature_order(self) -> int:
        """Order of the quadrature rule (exact degree + 1)."""
        return nodes.quadrature_order(self.quadrature, self.r)

    @property
    def order(self) -> int | None:
        return galerkin_order(self.degree, self.quadrature, self.r)

    @property
    def name(self) -> str:
        return f"galerkin-{self.control}-{self.degree}-{self.quadrature}-{self.r}"

    def evaluations(self, iterations):
        """Gradients of L at the r quadrature points per residual (iterations + 1 a step, and the final
        momentum's), and the guess's RK4 accelerations (4 substeps at each of degree + 1 nodes)."""
        iterations = np.asarray(iterations)
        return int(np.sum(self.r * (iterations + 2)) + len(iterations) * 4 * self.guess_substeps * (self.degree + 1))

    def basis_at(self, tau) -> tuple[np.ndarray, np.ndarray]:
        """Basis values and tau-derivatives at points tau in [0, 1]: two (len(tau), s+1) arrays."""
        tau = np.atleast_1d(np.asarray(tau, dtype=np.float64))
        if self.control == "modal":
            return _modal_values(self.degree, tau)
        x_c, _ = nodes.quadrature_rule(self.control, self.degree + 1)
        tau_c = (x_c + 1.0) / 2.0
        E = nodes.interpolation_matrix(tau_c, tau)
        return E, E @ nodes.differentiation_matrix(tau_c)

    @cached_property
    def _basis(self) -> _Basis:
        x, w = nodes.quadrature_rule(self.quadrature, self.r)
        tau, w = nodes.to_unit_interval(x, w)
        values, slopes = self.basis_at(tau)
        family = "lobatto" if self.control == "modal" else self.control
        guess_tau = (nodes.quadrature_rule(family, self.degree + 1)[0] + 1.0) / 2.0
        guess_to_coeffs = np.linalg.inv(self.basis_at(guess_tau)[0])
        return _Basis(tau, w, values, slopes, guess_tau, guess_to_coeffs)

    def action(self, problem, coeffs, h):
        """S(c) = h sum_i w_i L(q(tau_i), q'(tau_i) / h) for coefficients c of shape (s+1, dim)."""
        B = self._basis
        Q = jnp.asarray(B.values) @ coeffs
        V = jnp.asarray(B.slopes) @ coeffs / h
        return h * jnp.dot(jnp.asarray(B.weights), jax.vmap(problem.lagrangian)(Q, V))

    def _initial_guess(self, problem, q, p, h):
        """Coefficients from RK4 of the Euler-Lagrange ODE to each guess node."""
        B = self._basis
        samples, _ = euler_lagrange_rk4(problem, q, problem.velocity(q, p), h * jnp.asarray(B.guess_tau),
                                        self.guess_substeps)
        return jnp.asarray(B.guess_to_coeffs) @ samples

    def solve_step(self, problem, q, p, h):
        """Solve the discrete Euler-Lagrange equations of one step: (coeffs, p_next, NewtonResult)."""
        dS = jax.grad(self.action, argnums=1)

        def residual(interior_and_end):
            g = dS(problem, jnp.concatenate([q[None], interior_and_end]), h)
            return jnp.concatenate([(g[0] + p)[None], g[1:-1]])

        guess = self._initial_guess(problem, q, p, h)[1:]
        sol = newton_solve(residual, guess, self.newton)
        coeffs = jnp.concatenate([q[None], sol.x])
        return coeffs, dS(problem, coeffs, h)[-1], sol

    def step(self, problem, carry, h):
        q, p = carry.state
        coeffs, p_next, sol = self.solve_step(problem, q, p, h)
        return Carry((coeffs[-1], p_next)), StepInfo(sol.iterations, sol.residual, sol.converged)

    def curve(self, problem, state, h, tau) -> np.ndarray:
        """The Galerkin curve q(t_k + tau h) of the step from ``state = (q_k, p_k)``, at tau in [0, 1]."""
        return self.curve_at(problem, np.asarray(state[0])[None], np.asarray(state[1])[None], h,
                             h * np.atleast_1d(np.asarray(tau, dtype=np.float64)))

    def curve_at(self, problem, q, p, h, times) -> np.ndarray:
        """The piecewise-polynomial Galerkin curve of a trajectory at any ``times`` in [0, n h].

        ``q``, ``p`` are the states at the step points (as in a Trajectory); the
        steps that contain ``times`` are re-solved together (vmapped) and their
        polynomials evaluated there.
        """
        q, p = np.asarray(q, dtype=np.float64), np.asarray(p, dtype=np.float64)
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        n_steps = max(len(q) - 1, 1)
        if np.any(times < 0) or np.any(times > n_steps * h * (1 + 1e-14)):
            raise ValueError(f"`times` must lie in [0, {n_steps * h}] (the trajectory's span).")
        k = np.minimum(np.floor(times / h).astype(int), n_steps - 1)
        tau = times / h - k
        steps, which = np.unique(k, return_inverse=True)
        solve = jax.jit(jax.vmap(self.solve_step, in_axes=(None, 0, 0, None)), static_argnums=0)
        coeffs, _, sol = solve(problem, q[steps], p[steps], h)
        if not bool(np.all(sol.converged)):
            bad = int(np.argmin(np.asarray(sol.converged)))
            raise ConvergenceError(step=int(steps[bad]) + 1, time=(steps[bad] + 1) * h,
                                   residual=float(sol.residual[bad]), iterations=int(sol.iterations[bad]))
        values = self.basis_at(tau)[0]
        return np.einsum("ij,ijd->id", values, np.asarray(coeffs)[which])
