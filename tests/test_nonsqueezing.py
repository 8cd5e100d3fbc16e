"""Nonsqueezing on coupled oscillators (suites/nonsqueezing.py): symplectic maps never shrink the projected
area of a ball below pi r^2, for any h and any number of steps; RK4's contractive map does.

Tolerance: the areas come from 2 x 2 determinants of M M^T, exact up to a few ulps of entries of size
<= |M|^2; 1e-12 leaves room for |M| up to ~10 (the unstable h below grows it, the others keep it O(1)).
"""

import numpy as np
import pytest

import integrators
from integrators import integrate
from suites import nonsqueezing

SYMPLECTIC = ["stormer-verlet", "yoshida-4", "kahan-li-8", "sprk-gauss-2", "sprk-lobatto-3", "hp-gauss-2",
              "galerkin-lobatto-2-gauss-2"]


def _ratios(name, h, steps):
    suite = nonsqueezing.make(h=h, n_steps=steps)
    method = integrators.get(name)
    traj = integrate(method, suite.problem_for(method), suite.state0, h, steps)
    per_step, _ = suite.metrics(traj.times, traj.q, traj.p)
    return np.stack([per_step["area_ratio_q1p1"], per_step["area_ratio_q2p2"]], axis=1)


# h = 1.3 is near Verlet's stability limit 2 / sqrt(2) and past the compositions' (whose |M^n| then grows
# exponentially until it overflows); the Gauss-type methods are stable at every h.
CASES = [(n, h) for n in SYMPLECTIC for h in (0.1, 0.5)] + [
    (n, 1.3) for n in ("stormer-verlet", "sprk-gauss-2", "hp-gauss-2", "galerkin-lobatto-2-gauss-2")]


@pytest.mark.parametrize(("name", "h"), CASES)
def test_symplectic_maps_never_squeeze(name, h):
    ratios = _ratios(name, h, 500)
    assert ratios[1:].min() >= 1 - 1e-12, ratios.min()


def test_rk4_squeezes():
    ratios = _ratios("rk4", 0.5, 2000)
    assert ratios[-1].max() < 0.5  # measured 0.35 after 1000 time units
    assert np.all(np.diff(ratios[::100], axis=0) < 0)  # and keeps shrinking


def test_the_exact_flow_never_squeezes_and_the_state_holds_its_columns():
    times = np.linspace(0, 50, 101)
    M = nonsqueezing.exact_flow(times)
    assert nonsqueezing.area_ratios(M)[1:].min() >= 1 - 1e-12
    q, p = nonsqueezing.make().reference(times)
    np.testing.assert_array_equal(nonsqueezing.flow_matrices(q, p), M)
