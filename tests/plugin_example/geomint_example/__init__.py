"""A geomint plug-in: one integrator (symplectic Euler) and one suite (the harmonic oscillator).

Symplectic Euler (Hairer, Lubich & Wanner, "Geometric Numerical Integration", Theorem VI.3.3) for separable
H = T(p) + V(q):

    p_{n+1} = p_n - h dV/dq(q_n),   q_{n+1} = q_n + h dT/dp(p_{n+1});   order 1, symplectic.

The harmonic oscillator H = p^2 / 2 + omega^2 q^2 / 2 from (q, p) = (1, 0) has the exact solution
q = cos(omega t), p = -omega sin(omega t).
"""

from dataclasses import dataclass
from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from integrators import Carry, HamiltonianProblem, Integrator, StepInfo
from suites.base import BenchCase, HStudy, Param, SuiteSpec, TrajectorySuite


@dataclass(frozen=True)
class SymplecticEuler(Integrator):
    """Symplectic Euler, the kick before the drift (module docstring); explicit, order 1."""

    order: ClassVar[int] = 1
    symplectic: ClassVar[bool] = True
    requires_separable: ClassVar[bool] = True
    problem_types: ClassVar[tuple] = (HamiltonianProblem,)

    def step(self, problem, carry, h):
        q, p = carry.state
        p = p - h * problem.dH_dq(q, p)
        q = q + h * problem.dH_dp(q, p)
        return Carry((q, p)), StepInfo.explicit()


PARAMS = {"omega": Param(1.0, "angular frequency (> 0)")}


def make(omega: float = PARAMS["omega"].default, h: float = 0.1, n_steps: int = 100) -> TrajectorySuite:
    if not omega > 0:
        raise ValueError(f"`omega` must be positive, got {omega!r}.")

    def energy(q, p):
        return 0.5 * jnp.dot(p, p) + 0.5 * omega**2 * jnp.dot(q, q)

    problem = HamiltonianProblem(energy, dim=1, separable=True, invariants=(("energy", energy),), name="oscillator")

    def reference(times):
        return np.cos(omega * times)[:, None], -omega * np.sin(omega * times)[:, None]

    def metrics(times, q, p):
        q_ref, _ = reference(times)
        E = 0.5 * p[:, 0] ** 2 + 0.5 * omega**2 * q[:, 0] ** 2
        per_step = {"position_error": np.abs(q[:, 0] - q_ref[:, 0]), "energy_error": np.abs(E - E[0]) / E[0]}
        return per_step, {"final_position_error": float(per_step["position_error"][-1]),
                          "max_rel_energy_error": float(per_step["energy_error"].max())}

    return TrajectorySuite(
        name="harmonic_oscillator", params={"omega": float(omega)}, problems=(problem,),
        state0=(np.array([1.0]), np.array([0.0])), h=h, n_steps=n_steps,
        integrators=("symplectic-euler", "stormer-verlet"), reference=reference,
        reference_provenance="closed form: q = cos(omega t)", metrics=metrics,
        metric_docs={"final_position_error": "|q_N - cos(omega t_N)|",
                     "max_rel_energy_error": "max_k |H_k - H_0| / H_0"},
        error_metric="final_position_error",
    )


SPEC = SuiteSpec(name="harmonic_oscillator", doc="harmonic oscillator against its closed form (an example plug-in)",
                 make=make, params=PARAMS, integrators=("symplectic-euler", "stormer-verlet"),
                 converge_h=HStudy(t_end=10.0, h0=lambda order, **_: 0.1),
                 bench=(BenchCase("symplectic-euler", 0.05, 1000, quick=True),))
