"""Uncertainty propagation on vector spaces (suites/uncertainty_kepler.py, suites/uncertainty/liouville.py): the augmented-parameter ensemble and
the density by Liouville against Monte Carlo."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import cli_error

import integrators
from integrators import integrate, solve
from suites import uncertainty_kepler
from suites.harness import runner
from suites.uncertainty import liouville

EDGES_Q, EDGES_P = np.linspace(-2.5, 2.5, 81), np.linspace(-2.0, 2.0, 81)
H, STEPS = 0.02, 200  # T = 4 on the pendulum
DENSITY0 = liouville.gaussian_density((1.0, 0.0), 0.25)


def _centres():
    cq, cp = (EDGES_Q[:-1] + EDGES_Q[1:]) / 2, (EDGES_P[:-1] + EDGES_P[1:]) / 2
    return np.meshgrid(cq, cp, indexing="ij")


@pytest.mark.parametrize("name", ["stormer-verlet", "kahan-li-8", "rk4"])
def test_parameter_directions_stay_fixed_and_the_ensemble_matches_the_exact_one(name):
    suite = uncertainty_kepler.make()
    result = runner.run_one(suite, name)
    assert result.error is None
    assert result.metrics["max_mu_drift"] == 0.0  # mu' = dH/dp_mu = 0 exactly, in every method's arithmetic
    if name == "kahan-li-8":  # order 8 at h = 0.05 over three pericentre passages
        assert result.metrics["final_max_position_error"] < 1e-6
        assert result.metrics["final_covariance_error"] < 1e-7


def test_the_stacked_ensemble_is_the_vmapped_one():
    suite = uncertainty_kepler.make(samples=8)
    method = integrators.get("kahan-li-8")
    traj = integrate(method, suite.problems[0], suite.state0, 0.05, 100)
    q0, p0 = (np.asarray(x).reshape(8, 3) for x in suite.state0)
    single, _ = uncertainty_kepler.augmented_kepler(1)

    def one(q, p):
        return solve(method, single, (q, p), 0.05, 100)[0][0][-1]

    final = np.asarray(jax.jit(jax.vmap(one))(jnp.asarray(q0), jnp.asarray(p0)))
    np.testing.assert_allclose(traj.q[-1].reshape(8, 3), final, rtol=0, atol=1e-13)


def test_liouville_density_is_constant_along_the_discrete_flow():
    # symmetric method: R Psi^n R is the exact inverse of Psi^n, so p_T(Psi^n x) = p_0(x) to round-off
    method = integrators.get("stormer-verlet")
    rng = np.random.default_rng(1)
    q, p = 1.0 + 0.25 * rng.standard_normal(200), 0.25 * rng.standard_normal(200)
    qf, pf = liouville.advect(method, q, p, H, STEPS)
    np.testing.assert_allclose(liouville.liouville_density(method, DENSITY0, qf, pf, H, STEPS), DENSITY0(q, p),
                               rtol=1e-9)


def test_monte_carlo_histogram_converges_to_the_liouville_density_like_one_over_root_m():
    # Per bin the histogram's error is a binomial fluctuation ~ sqrt(p / (M dA)), so the L1 distance falls
    # like M^-1/2 while the bins' averaging bias (~dA p'' / 24) is below it: a slope of -1/2 within 0.1.
    method = integrators.get("stormer-verlet")
    Q, P = _centres()
    area = np.diff(EDGES_Q)[0] * np.diff(EDGES_P)[0]
    L = liouville.liouville_density(method, DENSITY0, Q.ravel(), P.ravel(), H, STEPS).reshape(Q.shape)
    assert abs(L.sum() * area - 1) < 1e-6  # the box holds the mass (Gaussian tails beyond it < 1e-7)
    rng = np.random.default_rng(0)
    sizes, l1 = [1_000, 10_000, 100_000], []
    for M in sizes:
        qf, pf = liouville.advect(method, 1.0 + 0.25 * rng.standard_normal(M), 0.25 * rng.standard_normal(M), H,
                                    STEPS)
        l1.append(np.abs(liouville.histogram_density(qf, pf, EDGES_Q, EDGES_P) - L).sum() * area)
    slope = np.polyfit(np.log10(sizes), np.log10(l1), 1)[0]
    assert abs(slope + 0.5) < 0.1, (slope, l1)


@pytest.mark.parametrize(("kwargs", "message"), [({"samples": 1}, "`samples` must be an integer >= 2"),
                                                  ({"sigma_mu": -1.0}, "`sigma_mu` must be a number >= 0")])
def test_bad_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        uncertainty_kepler.make(**kwargs)



def test_liouville_cli(tmp_path, capsys):
    from suites.harness import cli

    assert cli.main(["liouville", "--samples", "1e3,1e4", "--plot", str(tmp_path / "d.png"),
                     "--json", str(tmp_path / "d.json")]) == 0
    assert "L1 slope" in capsys.readouterr().out and (tmp_path / "d.png").stat().st_size > 10_000
    assert "--samples takes two or more sizes" in cli_error(capsys, ["liouville", "--samples", "1e3"])
