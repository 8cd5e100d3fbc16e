"""The ``uncertainty_kepler`` suite: an ensemble with an uncertain parameter as a state direction.

Kepler with an
uncertain GM mu and uncertain initial conditions.  mu is appended to the configuration with a conjugate
momentum p_mu that H does not contain,

    H(x, y, mu; p_x, p_y, p_mu) = (p_x^2 + p_y^2) / 2 - mu / r,

so mu' = dH/dp_mu = 0 and the augmented flow is Hamiltonian (in this form only: a Lagrangian would be
degenerate in mu', so the Lagrangian-only Galerkin and spectral VIs do not take this suite) (Leok's "augment the base space with the
parameter directions", seed 000): every symplectic method keeps mu exactly and preserves volume in
the augmented space, where Liouville's theorem then holds.  The suite's ensemble is one state of
``samples`` uncoupled copies, so every method of the registry runs on it unchanged; an implicit method
then solves all copies in one Newton system (cost ~ samples^2 per iteration), so large ensembles go
through ``suites.uncertainty.liouville.advect`` (``jax.vmap`` over samples) instead.  Reference: each sample's exact two-body motion (suites/kepler.two_body_orbit).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from integrators import HamiltonianProblem
from suites import kepler
from suites.base import HStudy, Param, SuiteSpec, TrajectorySuite

PARAMS = {
    "samples": Param(32, "ensemble size (copies integrated as one state; implicit methods solve them jointly; >= 2)",
                     int),
    "sigma_mu": Param(0.01, "standard deviation of GM about 1 (>= 0)"),
    "sigma_state": Param(0.01, "standard deviation of each initial position and velocity component (>= 0)"),
    "seed": Param(0, "random seed of the ensemble", int),
}
METRIC_DOCS = {
    "final_max_position_error": "max over samples of |q_N - q_exact(t_N)| (the worst sample)",
    "final_mean_position_error": "|ensemble mean of q_N - mean of the exact q(t_N)|",
    "final_covariance_error": "max entry of |Cov(q_N) - Cov(q_exact(t_N))|",
    "max_mu_drift": "max_k max over samples |mu_k - mu_0| (0 for every method: mu' = 0 exactly)",
    "max_rel_energy_error": "max_k max over samples |H_k - H_0| / |H_0| per sample",
    "newton_iterations_mean": "mean Newton iterations per step (0 for explicit methods)",
    "newton_iterations_max": "max Newton iterations in one step",
}
# explicit methods: an implicit one solves all copies in one Newton system (sprk-gauss-2: 24 s here)
DEFAULT_INTEGRATORS = ("stormer-verlet", "yoshida-6", "kahan-li-8", "rk4")


def default_h0(order: int, **_params) -> float:
    return kepler.default_h0(order)


def augmented_kepler(n: int):
    """The Hamiltonian of n uncoupled Kepler copies, each configuration (x, y, mu), and its per-copy energies."""
    def energies(q, p):
        qs, ps = q.reshape(n, 3), p.reshape(n, 3)
        return 0.5 * jnp.sum(ps[:, :2] ** 2, axis=1) - qs[:, 2] / jnp.linalg.norm(qs[:, :2], axis=1)

    def hamiltonian(q, p):
        return jnp.sum(energies(q, p))

    return HamiltonianProblem(hamiltonian, dim=3 * n, separable=True, invariants=(("energy", hamiltonian),),
                              name="uncertainty_kepler"), energies


def kepler_ensemble(samples: int, sigma_mu: float, sigma_state: float, seed: int):
    """(q0, v0, mu) of the ensemble: the e = 0.6 pericentre state and GM = 1, perturbed."""
    rng = np.random.default_rng(seed)
    q0, p0 = kepler.initial_state(0.6)
    q = q0 + sigma_state * rng.standard_normal((samples, 2))
    v = p0 + sigma_state * rng.standard_normal((samples, 2))
    mu = 1.0 + sigma_mu * rng.standard_normal(samples)
    return q, v, mu


def make(samples: int = PARAMS["samples"].default, sigma_mu: float = PARAMS["sigma_mu"].default,
         sigma_state: float = PARAMS["sigma_state"].default, seed: int = PARAMS["seed"].default,
         h: float = 0.05, n_steps: int = 400) -> TrajectorySuite:
    """Kepler (e = 0.6 about GM = 1) with uncertain GM and initial state, ``samples`` copies in one state."""
    if int(samples) != samples or samples < 2:
        raise ValueError(f"`samples` must be an integer >= 2, got {samples!r}.")
    for name, value in (("sigma_mu", sigma_mu), ("sigma_state", sigma_state)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"`{name}` must be a number >= 0, got {value!r}.")
    n = int(samples)
    q, v, mu = kepler_ensemble(n, sigma_mu, sigma_state, int(seed))
    problem, energies = augmented_kepler(n)
    state0 = (np.concatenate([q, mu[:, None]], axis=1).ravel(), np.concatenate([v, np.zeros((n, 1))], axis=1).ravel())

    def reference(times):
        q_exact, v_exact = kepler.two_body_orbit(q, v, mu, times)
        k = len(q_exact)
        return (np.concatenate([q_exact, np.broadcast_to(mu[None, :, None], (k, n, 1))], axis=2).reshape(k, -1),
                np.concatenate([v_exact, np.full((k, n, 1), np.nan)], axis=2).reshape(k, -1))

    def suite_metrics(times, qs, ps):
        qs, ps = np.asarray(qs), np.asarray(ps)
        x = qs.reshape(len(qs), n, 3)
        q_exact, _ = kepler.two_body_orbit(q, v, mu, times)
        err = np.linalg.norm(x[:, :, :2] - q_exact, axis=2)
        E = np.asarray(jax.vmap(energies)(jnp.asarray(qs), jnp.asarray(ps)))
        mean_err = np.linalg.norm(x[:, :, :2].mean(axis=1) - q_exact.mean(axis=1), axis=1)
        per_step = {
            "max_position_error": err.max(axis=1), "mean_position_error": mean_err,
            "mu_drift": np.max(np.abs(x[:, :, 2] - mu), axis=1),
            "energy_error": np.max(np.abs(E - E[0]) / np.abs(E[0]), axis=1),
        }
        cov = np.cov(x[-1, :, :2].T) - np.cov(q_exact[-1].T)
        summary = {
            "final_max_position_error": float(err[-1].max()), "final_mean_position_error": float(mean_err[-1]),
            "final_covariance_error": float(np.abs(cov).max()), "max_mu_drift": float(per_step["mu_drift"].max()),
            "max_rel_energy_error": float(per_step["energy_error"].max()),
        }
        return per_step, summary

    return TrajectorySuite(
        name="uncertainty_kepler",
        params={"samples": n, "sigma_mu": float(sigma_mu), "sigma_state": float(sigma_state), "seed": int(seed)},
        problems=(problem,), state0=state0, h=h, n_steps=n_steps, integrators=DEFAULT_INTEGRATORS,
        reference=reference, reference_provenance="closed form: each sample's two-body motion by Kepler's "
                                                  "equation (suites/kepler.two_body_orbit)",
        metrics=suite_metrics, metric_docs=METRIC_DOCS, error_metric="final_max_position_error",
    )


SPEC = SuiteSpec(name="uncertainty_kepler", doc="Kepler ensemble with an uncertain GM carried as a state direction",
                 make=make, params=PARAMS, integrators=DEFAULT_INTEGRATORS,
                 converge_h=HStudy(t_end=10.0, h0=default_h0))

__all__ = ["PARAMS", "SPEC", "augmented_kepler", "kepler_ensemble", "make"]
