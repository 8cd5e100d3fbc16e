"""Non-symplectic baselines: classical RK4 (JAX, and projected onto SO(3)), scipy's DOP853, diffrax's adaptive RK.

They show what symplecticity buys: both have energy errors that grow
secularly on Kepler, where every symplectic method's stays bounded.

- :class:`RK4`: the classical 4-stage, order-4 Runge-Kutta method on
  z' = (dH/dp, -dH/dq) (HLW Section II.1.1), or on (R, Pi) of a rigid body.
- :class:`DOP853`: Dormand-Prince 8(5,3) with adaptive steps (Hairer,
  Norsett & Wanner, "Solving ODEs I", Section II.10), through
  ``scipy.integrate.solve_ivp``; it is not JAX code and runs once over the
  whole span with output at the step times (a rigid body on the quaternion
  form below).  It serves as an outside reference and as the peer a user
  would pick instead.
- :class:`ProjectedRK4`: RK4 on (R, Pi) with R polar-projected onto SO(3)
  after each step (the nearest rotation, U V^T of the SVD; HLW Section IV.4).
- :class:`Diffrax`: diffrax's adaptive Dopri8 (Dormand-Prince 8(7)) or
  Tsit5 (Tsitouras 5(4)) with a PI controller, the whole span in one
  ``jit``-compiled ``diffeqsolve`` with output at the step times
  (``SaveAt(ts=...)``); ``h`` is the initial step, ``rtol``/``atol`` the
  setting.  A rigid body runs on its quaternion form, (q, Pi) with
  q' = q (0, Omega) / 2, and R is read from q / |q|.  It needs the extra
  ``baselines`` (diffrax).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from integrators import so3
from integrators.base import Carry, ExternalIntegrator, IntegrationError, Integrator, StepInfo, Trajectory, require
from integrators.problems import HamiltonianProblem, RigidBodyProblem

__all__ = ["DOP853", "RK4", "Diffrax", "ProjectedRK4"]


@dataclass(frozen=True)
class RK4(Integrator):
    """Classical Runge-Kutta of order 4 on the problem's vector field; explicit, not symplectic.

    On a RigidBodyProblem it integrates (R, Pi) as a matrix ODE without
    projection, so R drifts off SO(3) (the baseline for the group methods).
    """

    order: ClassVar[int] = 4
    problem_types: ClassVar[tuple] = (HamiltonianProblem, RigidBodyProblem)

    def step(self, problem, carry, h):
        q, p = carry.state
        f = problem.vector_field
        k1 = f(q, p)
        k2 = f(q + h / 2 * k1[0], p + h / 2 * k1[1])
        k3 = f(q + h / 2 * k2[0], p + h / 2 * k2[1])
        k4 = f(q + h * k3[0], p + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        p = p + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return Carry((q, p)), StepInfo.explicit()

    def evaluations(self, iterations):
        """Four vector fields a step."""
        return 4 * len(iterations)


@dataclass(frozen=True)
class ProjectedRK4(RK4):
    """RK4 on (R, Pi) with R polar-projected onto SO(3) after each step; explicit, not symplectic."""

    problem_types: ClassVar[tuple] = (RigidBodyProblem,)

    def step(self, problem, carry, h):
        carry, info = super().step(problem, carry, h)
        R, Pi = carry.state
        U, _, Vt = jnp.linalg.svd(R)
        return Carry((U @ Vt, Pi)), info


@dataclass(frozen=True)
class DOP853(ExternalIntegrator):
    """scipy's adaptive DOP853 at tolerances ``rtol``, ``atol``; output at t_k = k h.

    The right-hand side is the problem's vector field jitted (a JAX call per evaluation; a rigid body on
    its quaternion form, as for :class:`Diffrax`), or ``numpy_field(t, z)`` of z = (q, p) where the suite
    has one (the plain scipy user's code).
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    numpy_field: Callable | None = None

    order: ClassVar[int] = 8
    problem_types: ClassVar[tuple] = (HamiltonianProblem, RigidBodyProblem)

    def __post_init__(self):
        _check_tolerances(self)

    def run(self, problem, state0, h, n_steps) -> Trajectory:
        z0 = np.asarray(_to_flat(problem, *state0))
        rhs, compile_time = self.numpy_field, 0.0
        if rhs is None:
            flat_field = _flat_field(problem)
            field = jax.jit(lambda z: flat_field(0.0, z, None))
            t0 = time.perf_counter()
            field(z0).block_until_ready()
            compile_time = time.perf_counter() - t0

            def rhs(t, z):
                return np.asarray(field(z))

        times = h * np.arange(n_steps + 1)
        t0 = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, times[-1]), z0, method="DOP853",
                        t_eval=times, rtol=self.rtol, atol=self.atol)
        wall = time.perf_counter() - t0
        if sol.status != 0:
            raise IntegrationError(f"DOP853 failed: {sol.message}")
        q, p = jax.vmap(lambda z: _from_flat(problem, z))(jnp.asarray(sol.y.T))
        steps = np.zeros(n_steps, dtype=np.int32)
        return Trajectory(times, np.asarray(q), np.asarray(p), steps, np.zeros(n_steps), wall, compile_time,
                          int(sol.nfev))


def _check_tolerances(method) -> None:
    for name in ("rtol", "atol"):
        value = getattr(method, name)
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"`{name}` must be a finite positive number, got {value!r}.")


# diffrax's solvers: (class name, order); every one is FSAL, so a step costs stages - 1 evaluations.
DIFFRAX_SOLVERS = {"dopri8": ("Dopri8", 8), "tsit5": ("Tsit5", 5)}


@dataclass(frozen=True)
class Diffrax(ExternalIntegrator):
    """diffrax's adaptive ``solver`` (a key of DIFFRAX_SOLVERS) at ``rtol``, ``atol`` under a PI controller
    (pcoeff 0.4, icoeff 1: diffrax's advice for smooth problems); output at t_k = k h, h the first step."""

    solver: str = "dopri8"
    rtol: float = 1e-10
    atol: float = 1e-12
    max_steps: int = 10**7

    problem_types: ClassVar[tuple] = (HamiltonianProblem, RigidBodyProblem)

    def __post_init__(self):
        if self.solver not in DIFFRAX_SOLVERS:
            raise ValueError(f"`solver` must be one of {sorted(DIFFRAX_SOLVERS)}, got {self.solver!r}.")
        _check_tolerances(self)

    @property
    def order(self) -> int:
        return DIFFRAX_SOLVERS[self.solver][1]

    def run(self, problem, state0, h, n_steps) -> Trajectory:
        require("baselines", "diffrax", what=f"the diffrax baseline {self.solver}")
        import diffrax

        times = h * np.arange(n_steps + 1)
        y0 = _to_flat(problem, *state0)
        key, compile_time = (self, problem, n_steps), 0.0
        if key not in _DIFFRAX_COMPILED:
            t0 = time.perf_counter()
            _DIFFRAX_COMPILED[key] = _diffrax_solve(self, problem, n_steps).lower(y0, h).compile()
            compile_time = time.perf_counter() - t0
        compiled = _DIFFRAX_COMPILED[key]
        t0 = time.perf_counter()
        ys, num_steps, ok = compiled(y0, h)
        ys.block_until_ready()
        wall = time.perf_counter() - t0
        if not bool(ok):
            raise IntegrationError(f"diffrax {self.solver} failed (rtol {self.rtol:g}): more than {self.max_steps} "
                                   "steps or a non-finite state")
        q, p = jax.vmap(lambda y: _from_flat(problem, y))(ys)
        # FSAL: stages - 1 a step taken (accepted or rejected) and the first; from diffrax's step count, a few
        # evaluations (< 1%, tests/test_work_precision.py) below a direct count
        stages = len(getattr(diffrax, DIFFRAX_SOLVERS[self.solver][0]).tableau.c)
        return Trajectory(times, np.asarray(q), np.asarray(p), np.zeros(n_steps, dtype=np.int32), np.zeros(n_steps),
                          wall, compile_time, int(num_steps) * stages + 1)


def _to_flat(problem, q, p):
    """The ODE state: (q, p) of a vector-space problem, (quaternion, Pi) of a rigid body."""
    if isinstance(problem, RigidBodyProblem):
        return jnp.concatenate([so3.matrix_to_quat(q), jnp.asarray(p)])
    return jnp.concatenate([jnp.asarray(q), jnp.asarray(p)])


def _from_flat(problem, y):
    if isinstance(problem, RigidBodyProblem):
        return so3.quat_to_matrix(y[:4] / jnp.linalg.norm(y[:4])), y[4:]
    return y[:problem.dim], y[problem.dim:]


def _flat_field(problem):
    """z' of the ODE state (``_to_flat``); on a rigid body the quaternion moves by q' = q (0, Omega) / 2."""
    if isinstance(problem, RigidBodyProblem):
        def field(t, y, args):
            w, v = y[0], y[1:4]
            R, Pi = _from_flat(problem, y)
            Omega = problem.angular_velocity(Pi)
            dw, dv = -jnp.dot(v, Omega) / 2, (w * Omega + jnp.cross(v, Omega)) / 2
            return jnp.concatenate([dw[None], dv, jnp.cross(Pi, Omega) + problem.moment(R)])
    else:
        def field(t, y, args):
            return jnp.concatenate(problem.vector_field(*_from_flat(problem, y)))
    return field


_DIFFRAX_COMPILED: dict = {}  # (method, problem, n_steps) -> the compiled solve (run time apart from compile time)


def clear_diffrax() -> None:
    """Drop the compiled diffrax solves (integrate.clear_compiled calls it)."""
    _DIFFRAX_COMPILED.clear()


def _diffrax_solve(method: Diffrax, problem, n_steps: int):
    """The jitted solve ``(y0, h) -> (states at k h, steps taken, success)`` (one per method, problem, n_steps)."""
    import diffrax

    solver = getattr(diffrax, DIFFRAX_SOLVERS[method.solver][0])()
    controller = diffrax.PIDController(rtol=method.rtol, atol=method.atol, pcoeff=0.4, icoeff=1.0)

    @jax.jit
    def solve(y0, h):
        t_end = h * n_steps
        ts = h * jnp.arange(n_steps + 1)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(_flat_field(problem)), solver, 0.0, t_end, h, y0,
                                  saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller,
                                  max_steps=method.max_steps, throw=False)
        return sol.ys, sol.stats["num_steps"], sol.result == diffrax.RESULTS.successful

    return solve
