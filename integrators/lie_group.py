"""Lie group variational integrators on SO(3); the group map is a strategy object.

**LGVI** (Lee, Leok & McClamroch, "Lie group variational integrators for the
full body problem", CMAME 196, 2007, eqs. (19)-(21); the 3D pendulum form in
Lee, Leok & McClamroch, CDC 2005).  With R_{k+1} = R_k F_k and the discrete
Lagrangian

    L_d(R_k, F_k) = (1/h) tr[(I - F_k) J_d] - (h/2) V(R_k) - (h/2) V(R_{k+1}),
    J_d = tr(J)/2 I - J,

the discrete Euler-Lagrange equations in position-momentum form are

    (h Pi_k + (h^2/2) M_k)^  = F_k J_d - J_d F_k^T,                     (1)
    R_{k+1} = R_k F_k,                                                  (2)
    Pi_{k+1} = F_k^T Pi_k + (h/2) F_k^T M_k + (h/2) M_{k+1},            (3)

with M_k the moment of V at R_k (see RigidBodyProblem.moment).  Derivation
of the forced form: the left-trivialized discrete Legendre transforms of L_d
(variations delta R = R eta^, so that the potential terms give the moments)
are

    Pi_k     = (1/h) (F_k J_d - J_d F_k^T)^v - (h/2) M_k,
    Pi_{k+1} = (1/h) (J_d F_k - F_k^T J_d)^v + (h/2) M_{k+1}.

The first is (1).  Since J_d F - F^T J_d = F^T (F J_d - J_d F^T) F and
(F^T S F)^v = F^T S^v for skew S, the second becomes (3).  A sign error or a
missing F_k^T in (3) breaks the energy behaviour on the 3D pendulum, which
tests/test_lie_group.py checks.

Equation (1) is solved for F_k by Newton in the coordinates f of the chosen
map, F_k = tau(f): ``ExpMap`` (Rodrigues) or ``CayleyMap`` (rational: no
trigonometric functions).  Both parametrize the same F_k, so both give the
same trajectory; they differ in cost.  The map is exactly symplectic and
keeps R in SO(3) to round-off since F_k is a product of rotations, order 2.

**Equation (1) in the coordinates f** (the structured step).  Both maps are
F = I + a W + b W^2 with W = hat(f), t = |f|, a and b functions of t.  For
symmetric A, vee(W A + A W) = (tr(A) I - A) f, and W^2 = f f^T - t^2 I gives
W^2 J_d - J_d W^2 = f (J_d f)^T - (J_d f) f^T = hat((J_d f) x f); with
tr(J_d) I - J_d = J and (J_d f) x f = f x J f,

    vee(F J_d - J_d F^T) = a J f + b f x J f,   so (1) is
    r(f) = a J f + b f x J f - mu = 0,   mu = h Pi_k + (h^2/2) M_k.         (4)

- exp: a = sin t / t, b = (1 - cos t)/t^2 (Rodrigues).  With the slopes
  a' = (1/t) da/dt, b' = (1/t) db/dt (d a(|f|)/df = a' f^T; so3.exp_coefficients)
  and d(f x J f)/df = f^ J - (J f)^,

      dr/df = a J + b (f^ J - (J f)^) + (a' J f + b' f x J f) f^T.

- Cayley: a = 4/(4 + t^2), b = a/2.  Newton solves (4) divided by a,

      r(f) = J f + 1/2 f x J f - (1 + t^2/4) mu,
      dr/df = J + 1/2 (f^ J - (J f)^) - 1/2 mu f^T,

  a quadratic in f (the same root, since a > 0).  The residual reported is
  this one, at most (1 + t^2/4) times that of (4).

Both are written in the component form of integrators/so3.py (scalar
expressions), so that an ensemble under ``jax.vmap`` compiles to a few fused
elementwise loops; ``LGVI(..., reference=True)`` is the step as first written,
with so3.py matrices and ``jacfwd`` of vee(F J_d - J_d F^T) - mu, the oracle
the structured step is tested against (tests/test_lgvi_structured.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from jax.tree_util import register_static

from integrators import so3
from integrators.base import Carry, ConvergenceError, ImplicitIntegrator, StepInfo
from integrators.galerkin import GalerkinVI
from integrators.newton import newton_solve
from integrators.problems import LagrangianProblem, RigidBodyProblem

__all__ = ["LGVI", "CayleyMap", "ExpMap", "SpectralLieVI", "chart_lagrangian"]


@register_static
@dataclass(frozen=True)
class ExpMap:
    """tau = exp (Rodrigues' formula)."""

    name: ClassVar[str] = "exp"

    def __call__(self, f):
        return so3.exp(f)

    def left_tangent(self, f):
        """T with tau(f)^T d/dt tau(f) = hat(T f'): the left-trivialized dexp, dexp_{-f}."""
        return so3.dexp_matrix(-f)

    def right_tangent(self, f):
        """d/dt tau(f) tau(f)^T = hat(dexp_f f')."""
        return so3.dexp_matrix(f)

    def matrix3(self, f):
        """exp(f) in components (so3.rotation3)."""
        a, b, _, _ = so3.exp_coefficients(so3.dot3(f, f))
        return so3.rotation3(a, b, f)

    def lgvi_residual(self, f, J, mu):
        """r(f) = a J f + b f x J f - mu, equation (4) of the module docstring; components."""
        a, b, _, _ = so3.exp_coefficients(so3.dot3(f, f))
        Jf = so3.matvec3(J, f)
        fJf = so3.cross3(f, Jf)
        return tuple(a * Jf[i] + b * fJf[i] - mu[i] for i in range(3))

    def lgvi_jacobian(self, f, J, mu):
        """dr/df = a J + b (f^ J - (J f)^) + (a' J f + b' f x J f) f^T (module docstring); components."""
        a, b, da, db = so3.exp_coefficients(so3.dot3(f, f))
        Jf = so3.matvec3(J, f)
        fJf = so3.cross3(f, Jf)
        fJ, Jf_hat = so3.matmul3(so3.hat3(f), J), so3.hat3(Jf)
        return tuple(tuple(a * J[i][j] + b * (fJ[i][j] - Jf_hat[i][j]) + (da * Jf[i] + db * fJf[i]) * f[j]
                           for j in range(3)) for i in range(3))


@register_static
@dataclass(frozen=True)
class CayleyMap:
    """tau = cay, the Cayley transform (I - f^/2)^-1 (I + f^/2)."""

    name: ClassVar[str] = "cayley"

    def __call__(self, f):
        return so3.cay(f)

    def left_tangent(self, f):
        """T with tau(f)^T d/dt tau(f) = hat(T f'): the left-trivialized dcay, dcay_{-f}."""
        return so3.dcay_matrix(-f)

    def right_tangent(self, f):
        """d/dt tau(f) tau(f)^T = hat(dcay_f f')."""
        return so3.dcay_matrix(f)

    def matrix3(self, f):
        """cay(f) in components (so3.rotation3)."""
        a = 4 / (4 + so3.dot3(f, f))
        return so3.rotation3(a, a / 2, f)

    def lgvi_residual(self, f, J, mu):
        """r(f) = J f + 1/2 f x J f - (1 + |f|^2/4) mu: equation (4) of the module docstring times
        (4 + |f|^2)/4; components."""
        Jf = so3.matvec3(J, f)
        fJf = so3.cross3(f, Jf)
        scale = 1 + so3.dot3(f, f) / 4
        return tuple(Jf[i] + fJf[i] / 2 - scale * mu[i] for i in range(3))

    def lgvi_jacobian(self, f, J, mu):
        """dr/df = J + 1/2 (f^ J - (J f)^) - 1/2 mu f^T (module docstring); components."""
        Jf = so3.matvec3(J, f)
        fJ, Jf_hat = so3.matmul3(so3.hat3(f), J), so3.hat3(Jf)
        return tuple(tuple(J[i][j] + (fJ[i][j] - Jf_hat[i][j]) / 2 - mu[i] * f[j] / 2 for j in range(3))
                     for i in range(3))


def chart_lagrangian(group_map, problem, R) -> LagrangianProblem:
    """L_k(x, x') = l(R tau(x), T(x) x') in the chart x -> R tau(x) at R: the rigid-body Lagrangian
    l(R, Omega) = Omega^T J Omega / 2 - V(R) with Omega = T(x) x', T the left-trivialized tangent of tau."""
    J = problem.J

    def lagrangian(x, x_dot):
        Omega = group_map.left_tangent(x) @ x_dot
        V = 0.0 if problem.potential is None else problem.potential(R @ group_map(x))
        return 0.5 * Omega @ J @ Omega - V

    return LagrangianProblem(lagrangian, dim=3)


@dataclass(frozen=True)
class LGVI(ImplicitIntegrator):
    """Lie group variational integrator of Lee, Leok & McClamroch; order 2.

    ``reference=True`` takes the step as first written (so3.py matrices, ``jacfwd`` Jacobian of
    :meth:`reference_residual`), the oracle of the structured step (module docstring).
    """

    group_map: ExpMap | CayleyMap = ExpMap()
    reference: bool = field(default=False, kw_only=True)

    order: ClassVar[int] = 2
    symplectic: ClassVar[bool] = True
    on_group: ClassVar[bool] = True
    problem_types: ClassVar[tuple] = (RigidBodyProblem,)

    def reference_residual(self, problem, mu, f):
        """vee(F J_d - J_d F^T) - mu with F = tau(f): equation (1) with so3.py matrices."""
        F = self.group_map(f)
        return so3.vee(F @ problem.J_d - problem.J_d @ F.T) - mu

    def step(self, problem, carry, h):
        if self.reference:
            return self._reference_step(problem, carry, h)
        R, Pi = (so3.components(x) for x in carry.state)
        J, tau = problem.inertia, self.group_map
        M = so3.components(problem.moment(carry.state[0]))
        mu = tuple(h * Pi[i] + h * h / 2 * M[i] for i in range(3))

        # F ~ exp(h Omega) to first order, in either map's coordinates.
        guess = tuple(h * x for x in so3.matvec3(problem.inverse_inertia, Pi))
        sol = newton_solve(lambda f: tau.lgvi_residual(f, J, mu), guess, self.newton,
                           lambda f: tau.lgvi_jacobian(f, J, mu))
        F = tau.matrix3(sol.x)
        R_next = so3.from_components(so3.matmul3(R, F))
        Pi_half = tuple(Pi[i] + h / 2 * M[i] for i in range(3))
        M_next = so3.components(problem.moment(R_next))
        Pi_next = tuple(x + h / 2 * m for x, m in zip(so3.matvec3(so3.transpose3(F), Pi_half), M_next))
        return Carry((R_next, so3.from_components(Pi_next))), StepInfo(sol.iterations, sol.residual, sol.converged)

    def _reference_step(self, problem, carry, h):
        R, Pi = carry.state
        M = problem.moment(R)
        mu = h * Pi + h * h / 2 * M
        sol = newton_solve(lambda f: self.reference_residual(problem, mu, f), h * problem.angular_velocity(Pi),
                           self.newton)
        F = self.group_map(sol.x)
        R_next = R @ F
        Pi_next = F.T @ (Pi + h / 2 * M) + h / 2 * problem.moment(R_next)
        return Carry((R_next, Pi_next)), StepInfo(sol.iterations, sol.residual, sol.converged)


@dataclass(frozen=True)
class SpectralLieVI(ImplicitIntegrator):
    """Spectral Lie group variational integrator (Hall & Leok, Found. Comput. Math. 17, 2017).

    On a step from R_k the attitude is R(t_k + s h) = R_k tau(xi(s)), xi a
    polynomial of degree n - 1 in s in [0, 1] with xi(0) = 0 (modal basis of
    integrators/galerkin.py: xi = sum_j c_j phi_j, c_0 = 0, c_n = xi(1)), and

        S(R_k, c) = h sum_i w_i [ 1/2 Omega_i^T J Omega_i - V(R_k tau(xi(s_i))) ],
        Omega_i = T(xi(s_i)) xi'(s_i) / h,   T = left-trivialized tangent of tau,

    by n-point Gauss quadrature; L_d(R_k, R_{k+1}) = ext S over c_1..c_{n-1}
    with tau(c_n) = R_k^T R_{k+1}.  The chart moves with R_k, so the discrete
    Legendre transforms vary the base point too.  By the envelope theorem
    (interior coefficients held fixed), with eta in R^3,

        D_1 L_d . eta = d/de S(R_k exp(e eta), [c_1..c_{n-1}, tau^-1(exp(-e eta) tau(c_n))]),
        D_2 L_d . eta = d/de S(R_k, [c_1..c_{n-1}, tau^-1(tau(c_n) exp(e eta))]),

    both at e = 0 (autodiff for the base, the tangent maps of tau for c_n).
    The position-momentum step solves

        Pi_k = -D_1 L_d,   dS/dc_j = 0 (j = 1..n-1)

    for c_1..c_n by Newton, then R_{k+1} = R_k tau(c_n), Pi_{k+1} = D_2 L_d.
    The map is symplectic on T*SO(3), R stays on SO(3) to round-off, and
    the spatial momentum map is kept when V is invariant.  exp and Cayley
    charts span different curves, hence are different methods.  The error
    falls geometrically in n for analytic solutions.
    """

    group_map: ExpMap | CayleyMap
    n_points: int  # n: degree n - 1, n Gauss points

    symplectic: ClassVar[bool] = True
    on_group: ClassVar[bool] = True
    problem_types: ClassVar[tuple] = (RigidBodyProblem,)

    def __post_init__(self):
        if isinstance(self.n_points, bool) or int(self.n_points) != self.n_points or self.n_points < 2:
            raise ValueError(f"`n_points` must be an integer >= 2, got {self.n_points!r}.")

    @property
    def order(self) -> int:
        return 2 * (self.n_points - 1)

    @property
    def galerkin(self) -> GalerkinVI:
        """The polynomial space and quadrature (its basis, and its RK4 initial guess in the chart)."""
        return GalerkinVI(self.n_points - 1, "modal", "gauss", self.n_points, newton=self.newton)

    def action(self, problem, R, coeffs, h):
        """S(R_k, c) for coefficients c of shape (n, 3) (c_0 = 0 is prepended)."""
        basis = self.galerkin._basis
        c = jnp.concatenate([jnp.zeros((1, 3)), coeffs])
        xi, xi_dot = jnp.asarray(basis.values) @ c, jnp.asarray(basis.slopes) @ c / h
        lagrangian = chart_lagrangian(self.group_map, problem, R).lagrangian
        return h * jnp.dot(jnp.asarray(basis.weights), jax.vmap(lagrangian)(xi, xi_dot))

    def _legendre_transforms(self, problem, R, coeffs, h):
        """(D_1 L_d, D_2 L_d), left-trivialized, at the coefficients ``coeffs`` (see the docstring).

        The endpoint coefficient's variations are linear: tau(c_n') = exp(-e eta) tau(c_n) moves c_n by
        -dtau_R(c_n)^-1 eta (right-trivialized tangent), tau(c_n) exp(e eta) by T(c_n)^-1 eta, so no
        inverse map is needed and |c_n| may exceed pi.
        """
        end = coeffs[-1]
        dS_end = jax.grad(self.action, argnums=2)(problem, R, coeffs, h)[-1]
        dS_base = jax.grad(lambda e: self.action(problem, R @ so3.exp(e), coeffs, h))(jnp.zeros(3))
        D1 = dS_base - jnp.linalg.solve(self.group_map.right_tangent(end).T, dS_end)
        D2 = jnp.linalg.solve(self.group_map.left_tangent(end).T, dS_end)
        return D1, D2

    def solve_step(self, problem, R, Pi, h):
        """Chart coefficients c_1..c_n of the step from (R, Pi), the next state, and the Newton result."""
        dS = jax.grad(self.action, argnums=2)

        def residual(coeffs):
            D1, _ = self._legendre_transforms(problem, R, coeffs, h)
            return jnp.concatenate([(Pi + D1)[None], dS(problem, R, coeffs, h)[:-1]])

        chart = chart_lagrangian(self.group_map, problem, R)
        guess = self.galerkin._initial_guess(chart, jnp.zeros(3), Pi, h)[1:]
        sol = newton_solve(residual, guess, self.newton)
        _, D2 = self._legendre_transforms(problem, R, sol.x, h)
        return sol.x, (R @ self.group_map(sol.x[-1]), D2), sol

    def step(self, problem, carry, h):
        R, Pi = carry.state
        _, state, sol = self.solve_step(problem, R, Pi, h)
        return Carry(state), StepInfo(sol.iterations, sol.residual, sol.converged)

    def curve(self, problem, state, h, tau) -> np.ndarray:
        """The Galerkin curve R(t_k + tau h) inside the step from ``state``, at tau in [0, 1]."""
        R, Pi = (jnp.asarray(x, dtype=jnp.float64) for x in state)
        coeffs, _, sol = jax.jit(self.solve_step, static_argnums=0)(problem, R, Pi, h)
        if not bool(sol.converged):
            raise ConvergenceError(step=1, time=h, residual=float(sol.residual), iterations=int(sol.iterations))
        c = np.concatenate([np.zeros((1, 3)), np.asarray(coeffs)])
        xi = self.galerkin.basis_at(tau)[0] @ c
        return np.asarray(jax.vmap(lambda x: R @ self.group_map(x))(jnp.asarray(xi)))
