"""Non-symplectic baselines: classical RK4 (JAX) and scipy's DOP853.

They show what symplecticity buys: both have energy errors that grow
secularly on Kepler, where every symplectic method's stays bounded.

- :class:`RK4`: the classical 4-stage, order-4 Runge-Kutta method on
  z' = (dH/dp, -dH/dq) (HLW Section II.1.1), or on (R, Pi) of a rigid body.
- :class:`DOP853`: Dormand-Prince 8(5,3) with adaptive steps (Hairer,
  Norsett & Wanner, "Solving ODEs I", Section II.10), through
  ``scipy.integrate.solve_ivp``; it is not JAX code and runs once over the
  whole span with output at the step times.  It serves as an outside
  reference and as the peer a user would pick instead.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from integrators.base import Carry, ExternalIntegrator, IntegrationError, Integrator, StepInfo, Trajectory
from integrators.problems import HamiltonianProblem, RigidBodyProblem

__all__ = ["DOP853", "RK4"]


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


@dataclass(frozen=True)
class DOP853(ExternalIntegrator):
    """scipy's adaptive DOP853 at tolerances ``rtol``, ``atol``; output at t_k = k h."""

    rtol: float = 1e-10
    atol: float = 1e-12

    order: ClassVar[int] = 8
    problem_types: ClassVar[tuple] = (HamiltonianProblem,)

    def __post_init__(self):
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be a finite positive number, got {value!r}.")

    def run(self, problem, state0, h, n_steps) -> Trajectory:
        d = problem.dim

        @jax.jit
        def field(z):
            dq, dp = problem.vector_field(z[:d], z[d:])
            return jnp.concatenate([dq, dp])

        z0 = np.concatenate(state0)
        t0 = time.perf_counter()
        field(z0).block_until_ready()
        compile_time = time.perf_counter() - t0

        times = h * np.arange(n_steps + 1)
        t0 = time.perf_counter()
        sol = solve_ivp(lambda t, z: np.asarray(field(z)), (0.0, times[-1]), z0, method="DOP853",
                        t_eval=times, rtol=self.rtol, atol=self.atol)
        wall = time.perf_counter() - t0
        if sol.status != 0:
            raise IntegrationError(f"DOP853 failed: {sol.message}")
        z = sol.y.T
        steps = np.zeros(n_steps, dtype=np.int32)
        return Trajectory(times, z[:, :d], z[:, d:], steps, np.zeros(n_steps), wall, compile_time)
