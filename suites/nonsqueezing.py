"""Gromov's nonsqueezing, checked on a linear Hamiltonian system: two coupled oscillators.

    H(q, p) = |p|^2 / 2 + q^T K q / 2,   K = [[1.5, -0.5], [-0.5, 1.5]]   (frequencies 1 and sqrt 2).

Every method's step on a linear system is a linear map M (4 x 4 on x = (q1, q2, p1, p2)), so n steps map
the ball |x| <= r onto the ellipsoid M^n B_r, whose projection onto the plane (q_i, p_i) is an ellipse of
area pi r^2 sqrt(det C_i), C_i the (q_i, p_i) block of M^n (M^n)^T.  For a symplectic M that area is
never below pi r^2 (the linear nonsqueezing theorem: McDuff & Salamon, "Introduction to Symplectic
Topology", Section 2.4; Gromov 1985 for the nonlinear one), for any h and any number of steps; RK4's map
on an oscillator is contractive (|R(i h w)| < 1), so its ellipsoids shrink below it.

The suite integrates four uncoupled copies of the system started at the unit vectors e_1..e_4, so the
state holds the columns of M^n (q = the copies' q blocks, p = their p blocks; any method of the
registry runs on it unchanged).  Reference: the exact flow matrix exp(t A), A = [[0, I], [-K, 0]].
Metrics: the projected areas over pi r^2 per step (>= 1 for symplectic maps), their minima over the
run, and the distance of M^n to the exact flow.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.linalg import expm

from integrators import HamiltonianProblem, LagrangianProblem
from suites import metrics
from suites.base import HStudy, SuiteSpec, TrajectorySuite

K = np.array([[1.5, -0.5], [-0.5, 1.5]])
COPIES = 4
METRIC_DOCS = {
    "min_area_ratio_q1p1": "min_k area of the (q1, p1) projection of M^k B_r over pi r^2 (>= 1: nonsqueezing)",
    "min_area_ratio_q2p2": "min_k area of the (q2, p2) projection over pi r^2",
    "final_area_ratio_q1p1": "the (q1, p1) area ratio after the last step",
    "final_flow_error": "max |M^N - exp(t_N A)| (entries)",
    "max_rel_energy_error": "max_k |H_k - H_0| / |H_0| (the four copies together)",
    "newton_iterations_mean": "mean Newton iterations per step (0 for explicit methods)",
    "newton_iterations_max": "max Newton iterations in one step",
}
DEFAULT_INTEGRATORS = ("stormer-verlet", "yoshida-4", "sprk-gauss-2", "hp-gauss-2", "rk4")


def _blocks(x):
    return x.reshape(COPIES, 2)


def hamiltonian(q, p):
    qs, ps = _blocks(q), _blocks(p)
    return 0.5 * jnp.sum(ps * ps) + 0.5 * jnp.sum(qs * (qs @ jnp.asarray(K)))


def lagrangian(q, v):
    qs, vs = _blocks(q), _blocks(v)
    return 0.5 * jnp.sum(vs * vs) - 0.5 * jnp.sum(qs * (qs @ jnp.asarray(K)))


INVARIANTS = (("energy", hamiltonian),)
HAMILTONIAN = HamiltonianProblem(hamiltonian, dim=2 * COPIES, separable=True, invariants=INVARIANTS,
                                 name="nonsqueezing")
LAGRANGIAN = LagrangianProblem(lagrangian, dim=2 * COPIES, invariants=INVARIANTS, name="nonsqueezing")


def flow_matrices(q, p) -> np.ndarray:
    """M^k (k, 4, 4) from the copies' states: column j is copy j's (q1, q2, p1, p2)."""
    q, p = np.asarray(q).reshape(len(q), COPIES, 2), np.asarray(p).reshape(len(p), COPIES, 2)
    return np.concatenate([q, p], axis=2).transpose(0, 2, 1)


def area_ratios(M) -> np.ndarray:
    """(k, 2): sqrt(det C_i) for the planes (q1, p1) and (q2, p2), C = M M^T."""
    G = M @ np.swapaxes(M, 1, 2)
    out = []
    for i in (0, 1):
        idx = [i, 2 + i]
        C = G[:, idx][:, :, idx]
        out.append(np.sqrt(np.linalg.det(C)))
    return np.stack(out, axis=1)


def exact_flow(times) -> np.ndarray:
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K, np.zeros((2, 2))]])
    return np.array([expm(t * A) for t in np.atleast_1d(times)])


def make(h: float = 0.5, n_steps: int = 2000) -> TrajectorySuite:
    """Four copies of the coupled oscillators from the unit vectors (their states are M^k's columns)."""
    eye = np.eye(4)
    q0, p0 = eye[:2].T.ravel(), eye[2:].T.ravel()  # copy j: (q, p) = e_j

    def reference(times):
        M = exact_flow(times)
        return M[:, :2].transpose(0, 2, 1).reshape(len(M), -1), M[:, 2:].transpose(0, 2, 1).reshape(len(M), -1)

    def suite_metrics(times, q, p):
        M = flow_matrices(q, p)
        ratios = area_ratios(M)
        per_step = {
            "area_ratio_q1p1": ratios[:, 0], "area_ratio_q2p2": ratios[:, 1],
            "flow_error": np.max(np.abs(M - exact_flow(times)), axis=(1, 2)),
            **metrics.invariant_errors(INVARIANTS, jnp.asarray(q), jnp.asarray(p), relative={"energy"}),
        }
        summary = {
            "min_area_ratio_q1p1": float(ratios[:, 0].min()), "min_area_ratio_q2p2": float(ratios[:, 1].min()),
            "final_area_ratio_q1p1": float(ratios[-1, 0]), "final_flow_error": float(per_step["flow_error"][-1]),
            "max_rel_energy_error": float(per_step["energy_error"].max()),
        }
        return per_step, summary

    return TrajectorySuite(
        name="nonsqueezing", params={}, problems=(LAGRANGIAN, HAMILTONIAN), state0=(q0, p0), h=h, n_steps=n_steps,
        integrators=DEFAULT_INTEGRATORS, reference=reference,
        reference_provenance="closed form: the flow matrix exp(t A) (scipy.linalg.expm)",
        metrics=suite_metrics, metric_docs=METRIC_DOCS, error_metric="final_flow_error",
    )


def default_h0(order: int, **_params) -> float:
    return 0.2


SPEC = SuiteSpec(name="nonsqueezing", doc="projected areas of the step map's image of a ball (Gromov's nonsqueezing)",
                 make=make, params={}, integrators=DEFAULT_INTEGRATORS, converge_h=HStudy(t_end=10.0, h0=default_h0))

__all__ = ["SPEC", "area_ratios", "exact_flow", "flow_matrices", "make"]
