"""The free rigid body reference: Jacobi elliptic functions and the precession quadrature, against
independent solves (tight DOP853, and the shipped extended-precision GBS solve of the default case)."""

import jax
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from integrators import so3
from suites import base, rigid_body


def _euler_dop853(J, Pi0, times):
    sol = solve_ivp(lambda t, P: np.cross(P, np.linalg.solve(J, P)), (0, times[-1]), Pi0, method="DOP853",
                    rtol=1e-13, atol=1e-15, t_eval=times)
    return sol.y.T


CASES = {
    "default": (np.diag([2.0, 1.0, 2.0 / 3.0]), np.array([np.cos(1.1), 0.0, np.sin(1.1)])),
    "about-largest-axis": (np.diag([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 1.0])),
    "about-smallest-axis": (np.diag([1.0, 2.0, 3.0]), np.array([1.0, 0.2, 0.1])),
    "reversed-order": (np.diag([3.0, 2.0, 1.0]), np.array([-0.3, 0.5, 0.8])),
    "non-diagonal": (np.array([[2.0, 0.3, -0.1], [0.3, 1.5, 0.2], [-0.1, 0.2, 1.0]]), np.array([0.4, -0.7, 0.5])),
}


@pytest.mark.parametrize(("J", "Pi0"), CASES.values(), ids=CASES.keys())
def test_elliptic_solution_matches_a_tight_independent_solve(J, Pi0):
    times = np.linspace(0.0, 200.0, 41)
    # DOP853 at rtol 1e-13 over 200 time units is itself accurate to ~1e-11 here
    np.testing.assert_allclose(rigid_body.body_momentum(times, J, Pi0), _euler_dop853(J, Pi0, times), atol=1e-10)


def _matrix_form_dop853(J, R0, Pi0, times):
    def rhs(t, y):
        R, Pi = y[:9].reshape(3, 3), y[9:]
        Omega = np.linalg.solve(J, Pi)
        return np.concatenate([(R @ np.asarray(so3.hat(Omega))).ravel(), np.cross(Pi, Omega)])

    sol = solve_ivp(rhs, (0, times[-1]), np.concatenate([R0.ravel(), Pi0]), method="DOP853", rtol=1e-13,
                    atol=1e-15, t_eval=times)
    return sol.y[:9].T.reshape(-1, 3, 3)


@pytest.mark.parametrize(("J", "Pi0"), [*CASES.values(), (np.diag([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 1.3]))],
                         ids=[*CASES.keys(), "stationary"])
def test_attitude_matches_a_tight_independent_solve(J, Pi0):
    times = np.linspace(0.0, 20.0, 11)
    R0 = np.asarray(so3.exp(np.array([0.3, -0.2, 0.5])))
    R = rigid_body.attitude(times, J, Pi0, R0)
    # DOP853 at rtol 1e-13 on the 12-dimensional matrix form over 20 time units: ~1e-12
    np.testing.assert_allclose(R, _matrix_form_dop853(J, R0, Pi0, times), atol=1e-10)


def test_attitude_matches_the_shipped_extended_precision_solve():
    ref = base.load_reference("rigid_body_default")
    J, Pi0 = CASES["default"]
    R = rigid_body.attitude(ref["times"], J, Pi0)
    # The GBS solve is accurate to ~1e-17 (MANIFEST); the float64 closed form loses eps * lambda * t in the
    # phase (2e-14 at t = 100) and eps per quadrature piece: 1e-12 leaves a factor of ten.
    assert float(np.max(jax.vmap(so3.geodesic_angle)(R, ref["R"]))) <= 1e-12
    np.testing.assert_allclose(rigid_body.body_momentum(ref["times"], J, Pi0), ref["Pi"], atol=1e-13)


def test_attitude_keeps_the_group_and_the_spatial_momentum_at_large_times():
    J, Pi0 = CASES["non-diagonal"]
    times = np.array([0.0, 1e3, 1e4 + 0.5])
    R, Pi = rigid_body.attitude(times, J, Pi0), rigid_body.body_momentum(times, J, Pi0)
    assert float(np.max(jax.vmap(so3.orthogonality_error)(R))) <= 1e-14
    m = np.einsum("kij,kj->ki", R, Pi)
    np.testing.assert_allclose(m, np.tile(Pi0, (3, 1)), atol=1e-13)
    # unsorted and repeated times give the same answer as sorted ones
    np.testing.assert_allclose(rigid_body.attitude(times[::-1], J, Pi0)[::-1], R, atol=1e-15)


def test_elliptic_solution_keeps_both_invariants_at_large_times():
    J, Pi0 = CASES["default"]
    times = np.array([0.0, 1e4, 1e6 + 0.123])  # the argument is reduced modulo 4K before ellipj
    P = rigid_body.body_momentum(times, J, Pi0)
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), 1.0, atol=1e-14)
    energy = 0.5 * np.sum(P * np.linalg.solve(J, P.T).T, axis=1)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-13)


def test_separatrix_is_refused():
    # I = (1, 2, 3), Pi = (x, 0, z): C = 2E I_2 means x^2 + z^2 = 2 (x^2 + z^2 / 3), i.e. z = sqrt(3) x
    with pytest.raises(ValueError, match="separatrix"):
        rigid_body.body_momentum(np.zeros(1), np.diag([1.0, 2.0, 3.0]), np.array([1.0, 0.0, np.sqrt(3.0)]))


@pytest.mark.parametrize(("kwargs", "message"), [({"I1": 0.0}, "`I1` must be a positive number"),
                                                  ({"I3": float("nan")}, "`I3` must be a positive number"),
                                                  ({"Pi1": 0.0, "Pi3": 0.0}, "must be finite and nonzero"),
                                                  ({"I1": 1.0, "I2": 2.0, "I3": 3.0, "Pi1": 1.0, "Pi2": 0.0,
                                                    "Pi3": 3.0 ** 0.5}, "separatrix")],
                         ids=["zero", "nan", "zero-momentum", "separatrix"])
def test_bad_suite_parameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        rigid_body.make(**kwargs)
