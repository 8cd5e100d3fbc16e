"""Fitted orders at the step points on Kepler e = 0.6 (nonlinear regime), tolerance 0.35.

Each study halves h six times from kepler.default_h0(order) (capped at the
pericentre time scale, so that every point resolves the passage) and fits the
final position error at t = 10 with the rule of suites.metrics.fit_order
(round-off plateau and pre-asymptotic points masked).  The expected value is
the method's declared ``order`` trait, so a method that silently runs at a
lower order than it claims fails here.
"""

import pytest

import integrators
from suites import kepler
from suites.harness import runner

CASES = {
    "stormer-verlet": 2,
    "yoshida-4": 4,
    "yoshida-6": 6,
    "kahan-li-8": 8,
    **{f"sprk-gauss-{s}": 2 * s for s in range(1, 5)},
    **{f"sprk-lobatto-{s}": 2 * s - 2 for s in range(2, 6)},
    # Galerkin of degree s with Gauss quadrature of s or more points: order 2s.
    "galerkin-lobatto-1-gauss-1": 2,
    "galerkin-lobatto-2-gauss-2": 4,
    "galerkin-lobatto-2-gauss-3": 4,
    "galerkin-cheb-3-gauss-3": 6,
    "galerkin-modal-3-gauss-4": 6,
    "galerkin-lobatto-4-gauss-5": 8,
    "rk4": 4,
    # HP collocation (integrators/hp_collocation.py): matching nodes give min(p, 2(p - s) + 2)
    "hp-gauss-2": 4,
    "hp-gauss-3": 6,
    "hp-lobatto-3": 4,
    "hp-cheb-4": 2,  # 4-point Clenshaw-Curtis, p = 4: the partner method only satisfies C(0)
    "hp-cheb-5": 4,  # p = 6, C(1)
}


# The default run keeps one case per kind of method (CI time); every case runs with -m slow.
DEFAULT = {"stormer-verlet", "yoshida-4", "kahan-li-8", "sprk-gauss-2", "sprk-gauss-4", "sprk-lobatto-3",
           "galerkin-lobatto-2-gauss-3", "galerkin-modal-3-gauss-4", "rk4", "hp-gauss-3", "hp-cheb-4", "hp-cheb-5"}


@pytest.mark.parametrize(("name", "order"), [pytest.param(n, o, marks=() if n in DEFAULT else pytest.mark.slow)
                                             for n, o in CASES.items()], ids=list(CASES))
def test_fitted_order(name, order):
    assert integrators.get(name).order == order
    study = runner.converge_h(kepler.SPEC, {}, name, kepler.default_h0(order), 6)
    assert len(study.fit.used_points) >= 3, study.points
    assert abs(study.fit.value - order) < 0.35, (study.fit, study.points)
