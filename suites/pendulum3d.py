"""3D pendulum: a rigid body on a fixed frictionless pivot in uniform gravity (Lee, Leok & McClamroch 2005).

J = diag(0.13, 0.28, 0.17) about the pivot, m = 1, rho = (0, 0, 0.3) from the
pivot to the centre of mass (body frame), g = 9.81, the spatial e3 along
gravity, so V(R) = -m g e3^T R rho and R = I hangs down.  Invariants: the
energy E = Pi^T J^-1 Pi / 2 + V(R) and the vertical angular momentum
e3^T R Pi (gravity is symmetric about the vertical).

Two suites:

- ``pendulum3d``: R0 = I, Omega0 = 4.14 (1, 1, 1), E0 = 2.027484, h = 0.05, to
  t = 20.  **This orbit is chaotic**: errors grow like e^(0.8 t), and a float64
  method leaves the true orbit by 1e-6 near t = 25, so the attitude and
  body-momentum errors are meaningful only up to t of about 20 (the stored
  reference ends there; later times get NaN).  Past it, compare invariants.
- ``pendulum3d_regular``: R0 = exp(0.3 (1, 1, 0)/sqrt 2), Omega0 = (0.5, -1, 2),
  bounded swinging, to t = 50: for pointwise accuracy and convergence studies.

References: ``reference_data/pendulum3d_*.npz``, an extended-precision
Gragg-Bulirsch-Stoer solve of the quaternion form (generator, accuracy and
sha256 in reference_data/MANIFEST.json), sampled every 1/320: any h that is
a multiple of 1/320 can be compared.  The file's sha256 is checked on load.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from integrators import RigidBodyProblem, so3
from suites import metrics
from suites.base import Suite, load_reference
from suites.rigid_body import attitude_pose

J = jnp.diag(jnp.array([0.13, 0.28, 0.17]))
RHO, E3, MG = jnp.array([0.0, 0.0, 0.3]), jnp.array([0.0, 0.0, 1.0]), 9.81

METRIC_DOCS = {
    "final_attitude_error": "geodesic angle between R_N and the reference attitude (rad)",
    "max_attitude_error": "max_k geodesic angle to the reference (rad; chaotic orbit: meaningful to t ~ 20)",
    "final_body_momentum_error": "|Pi_N - Pi_ref(t_N)|",
    "max_rel_energy_error": "max_k |E_k - E_0| / |E_0|",
    "max_vertical_momentum_error": "max_k |e3 . R_k Pi_k - e3 . R_0 Pi_0|",
    "max_orthogonality_error": "max_k max|R_k^T R_k - I|",
    "newton_iterations_mean": "mean Newton iterations per step (0 for explicit methods)",
    "newton_iterations_max": "max Newton iterations in one step",
}
DEFAULT_INTEGRATORS = ("lgvi-exp", "lgvi-cayley", "rk4-so3")
PARAMS: dict = {}
CONVERGE_H = {"t_end": 4.0}
# `--vary nodes`: t = 12, before chaos dominates the default orbit.  The seed's h = 0.6 turns the
# default body by up to ~4 rad per step, beyond the Cayley chart's reach (angles < pi), so the
# default orbit uses h = 0.3; the regular one keeps h = 0.6.
CONVERGE_NODES = {"h": 0.3, "n_steps": 40, "nodes": "3:16"}
CONVERGE_NODES_REGULAR = {"h": 0.6, "n_steps": 20, "nodes": "3:16"}


def default_h0(order: int, **_params) -> float:
    """Coarsest h of an order study: 0.2, so that six halvings end on the reference grid (1/320);
    the regular orbit turns by about 0.5 rad per step there."""
    return 0.2


def potential(R):
    return -MG * E3 @ R @ RHO


def energy(R, Pi):
    return 0.5 * Pi @ jnp.linalg.solve(J, Pi) + potential(R)


def vertical_momentum(R, Pi):
    return E3 @ R @ Pi


PROBLEM = RigidBodyProblem(J, potential, (("energy", energy), ("vertical_momentum", vertical_momentum)),
                           name="pendulum3d")


def _sample(ref: dict, times) -> tuple[np.ndarray, np.ndarray]:
    """Reference (R, Pi) at ``times`` on its sample grid; NaN past its span."""
    times = np.asarray(times, dtype=np.float64)
    step = ref["manifest"]["sample_step"]
    index = np.rint(times / step).astype(int)
    if np.any(np.abs(index * step - times) > 1e-9 * np.maximum(1.0, times)):
        raise ValueError(f"the reference is sampled every {step:g}: `h` must be a multiple of it")
    inside = index < len(ref["times"])
    R = np.full((len(times), 3, 3), np.nan)
    Pi = np.full((len(times), 3), np.nan)
    R[inside], Pi[inside] = ref["R"][index[inside]], ref["Pi"][index[inside]]
    return R, Pi


def _make(name: str, reference_name: str, R0, Omega0, h: float, n_steps: int) -> Suite:
    ref = load_reference(reference_name)
    Pi0 = np.asarray(J @ jnp.asarray(Omega0))

    def reference(times):
        return _sample(ref, times)

    def suite_metrics(times, R, Pi):
        R_ref, Pi_ref = reference(times)
        angle = np.array(jax.vmap(so3.geodesic_angle)(jnp.asarray(R), jnp.nan_to_num(jnp.asarray(R_ref))))
        angle[np.isnan(R_ref[:, 0, 0])] = np.nan
        per_step = {
            "attitude_error": angle,
            "body_momentum_error": np.linalg.norm(Pi - Pi_ref, axis=1),
            **metrics.invariant_errors(PROBLEM.invariants, R, Pi, relative={"energy"}),
            "orthogonality_error": np.asarray(jax.vmap(so3.orthogonality_error)(R)),
        }
        summary = {
            "final_attitude_error": float(angle[-1]),
            "max_attitude_error": float(np.nanmax(angle)) if np.isfinite(angle).any() else float("nan"),
            "final_body_momentum_error": float(per_step["body_momentum_error"][-1]),
            "max_rel_energy_error": float(per_step["energy_error"].max()),
            "max_vertical_momentum_error": float(per_step["vertical_momentum_error"].max()),
            "max_orthogonality_error": float(per_step["orthogonality_error"].max()),
        }
        return per_step, summary

    return Suite(
        name=name, params={}, problems=(PROBLEM,), state0=(np.asarray(R0, dtype=np.float64), Pi0), h=h,
        n_steps=n_steps, integrators=DEFAULT_INTEGRATORS, reference=reference,
        reference_provenance=f"reference_data/{reference_name}.npz: {ref['manifest']['method']}; "
                             f"{ref['manifest']['accuracy']}",
        metrics=suite_metrics, metric_docs=METRIC_DOCS, pose=attitude_pose, error_metric="final_attitude_error",
    )


def make(h: float = 0.05, n_steps: int = 400) -> Suite:
    """The chaotic default orbit (pointwise errors meaningful to t ~ 20)."""
    return _make("pendulum3d", "pendulum3d_chaotic", np.eye(3), 4.14 * np.ones(3), h, n_steps)


def make_regular(h: float = 0.05, n_steps: int = 1000) -> Suite:
    """The regular variant: bounded swinging, for pointwise accuracy and convergence."""
    R0 = np.asarray(so3.exp(0.3 * jnp.array([1.0, 1.0, 0.0]) / jnp.sqrt(2.0)))
    return _make("pendulum3d_regular", "pendulum3d_regular", R0, np.array([0.5, -1.0, 2.0]), h, n_steps)


# The registry entry of the regular variant (the same interface as a suite module).
REGULAR = SimpleNamespace(PARAMS=PARAMS, make=make_regular, DEFAULT_INTEGRATORS=DEFAULT_INTEGRATORS,
                          CONVERGE_H=CONVERGE_H, CONVERGE_NODES=CONVERGE_NODES_REGULAR, default_h0=default_h0)
