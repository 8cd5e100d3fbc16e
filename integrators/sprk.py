"""Symplectic partitioned Runge-Kutta methods: one kernel per kind.

:class:`SPRK` takes any pair of tableaus (HLW Section II.2.2, eq. (2.2)):

    Q_i = q + h sum_j a_ij    K_j,   K_i = dH/dp(Q_i, P_i)
    P_i = p + h sum_j abar_ij L_j,   L_i = -dH/dq(Q_i, P_i)
    q'  = q + h sum_i b_i K_i,       p'  = p + h sum_i bbar_i L_i

solved for the stage slopes (K, L) by Newton.  The first step starts from
K_i = dH/dp(q, p), L_i = -dH/dq(q, p); every later one from the previous
step's slopes extrapolated by their interpolating polynomial in c (HLW
Section VIII.6.1, starting approximations): for a collocation method the
slopes are u'(t_n + c_i h), so evaluating the degree s-1 interpolant of the
old slopes at 1 + c_i errs by O(h^s) where the constant guess errs by O(h).
The slopes travel in the carry's warm start.  It is symplectic when the pair satisfies
b_i abar_ij + bbar_j a_ji = b_i bbar_j and b = bbar (HLW Theorem VI.4.6),
which :class:`~integrators.tableaus.PartitionedTableau` checks on
construction.

:class:`VerletComposition` is the explicit kernel for separable H = T(p) + V(q):
the symmetric composition Phi_{gamma_m h} o ... o Phi_{gamma_1 h} of the
Stormer-Verlet step (HLW Section V.3.2), written as the kick-drift sequence

    p <- p - kappa_i h dV/dq(q),  q <- q + gamma_i h dT/dp(p),  i = 1..m,
    p <- p - kappa_{m+1} h dV/dq(q),

with kappa_1 = gamma_1 / 2, kappa_i = (gamma_{i-1} + gamma_i) / 2,
kappa_{m+1} = gamma_m / 2 (consecutive half kicks merged).  (The method is
:class:`VerletComposition`; its coefficients are a ``tableaus.Composition``.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from integrators import tableaus
from integrators.base import Carry, ImplicitIntegrator, Integrator, StepInfo
from integrators.newton import NewtonSettings, newton_solve
from integrators.problems import HamiltonianProblem

__all__ = ["SPRK", "VerletComposition"]


@dataclass(frozen=True)
class SPRK(ImplicitIntegrator):
    """Partitioned Runge-Kutta method of a tableau pair; implicit (Newton) in general."""

    tableau: tableaus.PartitionedTableau
    # Newton's iterates with one or two fewer factorizations per step (integrators/newton.py), measured
    # 0.90-0.95x the step time of full Newton on Kepler (s = 1..6), 0.60x for sprk-gauss-4 on the outer
    # solar system ("simplified", 0.40x there, ends at tol, not at round-off)
    newton: NewtonSettings = field(default=NewtonSettings(jacobian="reuse"), kw_only=True)

    symplectic: ClassVar[bool] = True
    problem_types: ClassVar[tuple] = (HamiltonianProblem,)

    @property
    def order(self) -> int:
        return self.tableau.order

    def evaluations(self, iterations):
        """s stages per residual evaluation (iterations + 1 a step), and the first step's start f(q0, p0)
        (later steps start from the last one's slopes)."""
        return int(np.sum(self.tableau.B.shape[0] * (np.asarray(iterations) + 1)) + 1)

    def newton_system(self, problem, q, p, h):
        """The stage equations in the slopes Y = (K, L), shape (2, s, d), and their Jacobian.

        With Z_i = (Q_i, P_i) = (q, p) + h sum_j (a_ij K_j, abar_ij L_j) and the vector field
        f = (dH/dp, -dH/dq), the residual is r_i = Y_i - f(Z_i), so

            dr_(u,i) / dY_(w,j) = delta_uw delta_ij I - h abar^w_ij df_uw(Z_i),

        abar^q = A, abar^p = A_bar, df = [[H_pq, H_pp], [-H_qq, -H_qp]] at the stage: I - h (A (x) df)
        in partitioned form, from one Hessian of H per stage instead of autodiff of the whole residual.
        """
        A, A_bar = jnp.asarray(self.tableau.A), jnp.asarray(self.tableau.A_bar)
        coupling = jnp.stack([A, A_bar])  # (w, i, j)

        def stages(slopes):
            K, L = slopes
            return q + h * A @ K, p + h * A_bar @ L

        def residual(slopes):
            Q, P = stages(slopes)
            dq = jax.vmap(problem.dH_dp)(Q, P)
            dp = -jax.vmap(problem.dH_dq)(Q, P)
            return jnp.stack([slopes[0] - dq, slopes[1] - dp])

        def jacobian(slopes):
            Q, P = stages(slopes)
            hess = jax.vmap(jax.hessian(lambda z: problem.hamiltonian(z[0], z[1])))(jnp.stack([Q, P], axis=1))
            df = jnp.stack([hess[:, 1], -hess[:, 0]], axis=1)  # (i, u, a, w, b)
            n = slopes.size
            return jnp.eye(n) - h * jnp.einsum("iuawb,wij->uiawjb", df, coupling).reshape(n, n)

        return residual, jacobian

    def init(self, problem, state0, h):
        """The first step's slopes: f(q0, p0) at every stage (constant slopes extrapolate to themselves)."""
        carry = super().init(problem, state0, h)
        q, p = carry.state
        f_q, f_p = problem.vector_field(q, p)
        s = len(self.tableau.b)
        return carry._replace(warm=jnp.stack([jnp.broadcast_to(f_q, (s, q.shape[0])),
                                              jnp.broadcast_to(f_p, (s, q.shape[0]))]))

    @property
    def extrapolation(self) -> np.ndarray:
        """E_ij = l_j(1 + c_i), l_j the Lagrange basis on the nodes c: the last step's slopes at the nodes
        of this one (module docstring)."""
        c = np.asarray(self.tableau.c, np.float64)
        if len(c) == 1:
            return np.ones((1, 1))
        x = 1.0 + c
        return np.stack([np.prod([(x - c[m]) / (c[j] - c[m]) for m in range(len(c)) if m != j], axis=0)
                         for j in range(len(c))], axis=1)

    def step(self, problem, carry, h):
        q, p = carry.state
        b, b_bar = jnp.asarray(self.tableau.B), jnp.asarray(self.tableau.B_bar)
        residual, jacobian = self.newton_system(problem, q, p, h)
        guess = jnp.einsum("ij,ujd->uid", jnp.asarray(self.extrapolation), carry.warm)
        sol = newton_solve(residual, guess, self.newton, jacobian)
        K, L = sol.x
        state = (q + h * b @ K, p + h * b_bar @ L)
        return Carry(state, sol.x), StepInfo(sol.iterations, sol.residual, sol.converged)


@dataclass(frozen=True)
class VerletComposition(Integrator):
    """Explicit symmetric composition of Stormer-Verlet for separable H, with coefficients ``coefficients``."""

    coefficients: tableaus.Composition

    symplectic: ClassVar[bool] = True
    requires_separable: ClassVar[bool] = True
    problem_types: ClassVar[tuple] = (HamiltonianProblem,)

    @property
    def order(self) -> int:
        return self.coefficients.order

    def evaluations(self, iterations):
        """One dH/dq a kick: len(gamma) + 1 a step (the last kick is not merged with the next step's first)."""
        return (len(self.coefficients.gamma) + 1) * len(iterations)

    def step(self, problem, carry, h):
        q, p = carry.state
        gamma = np.asarray(self.coefficients.gamma)
        kappa = np.concatenate([[gamma[0] / 2], (gamma[:-1] + gamma[1:]) / 2])

        # For separable H, dH/dq depends on q alone and dH/dp on p alone.  The
        # stages run as a scan over the coefficients: unrolled, XLA on CPU stops
        # fusing the step past a few stages and it gets 5x slower (17 stages).
        def kick_drift(state, coefficients):
            q, p = state
            g, k = coefficients
            p = p - k * h * problem.dH_dq(q, p)
            return (q + g * h * problem.dH_dp(q, p), p), None

        (q, p), _ = lax.scan(kick_drift, (q, p), (jnp.asarray(gamma), jnp.asarray(kappa)))
        p = p - gamma[-1] / 2 * h * problem.dH_dq(q, p)
        return Carry((q, p)), StepInfo.explicit()
