"""3D pendulum suites: the shipped extended-precision reference, and the group methods against it."""

import shutil

import jax
import numpy as np
import pytest

import integrators
from integrators import integrate, so3
from suites import base, metrics, pendulum3d
from suites.harness import runner


@pytest.mark.parametrize("name", ["pendulum3d_chaotic", "pendulum3d_regular"])
def test_reference_is_consistent(name):
    ref = base.load_reference(name)
    R, Pi = ref["R"], ref["Pi"]
    assert np.max(np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3))) < 1e-14
    invariants = dict(pendulum3d.PROBLEM.invariants)
    energy = np.asarray(jax.vmap(invariants["energy"])(R, Pi))
    vertical = np.asarray(jax.vmap(invariants["vertical_momentum"])(R, Pi))
    np.testing.assert_allclose(energy, energy[0], atol=1e-13)  # extended precision, rounded to float64
    np.testing.assert_allclose(vertical, vertical[0], atol=1e-13)
    if name == "pendulum3d_chaotic":
        assert energy[0] == pytest.approx(2.027484, abs=5e-7)  # E0 of the published setting


def test_reference_checksum_mismatch_fails_clearly(tmp_path, monkeypatch):
    for f in base.REFERENCE_DIR.iterdir():
        shutil.copy(f, tmp_path / f.name)
    data = bytearray((tmp_path / "pendulum3d_regular.npz").read_bytes())
    data[-10] ^= 0xFF
    (tmp_path / "pendulum3d_regular.npz").write_bytes(bytes(data))
    monkeypatch.setattr(base, "REFERENCE_DIR", tmp_path)
    base.load_reference.cache_clear()
    try:
        with pytest.raises(RuntimeError, match="sha256 .* does not match the MANIFEST"):
            base.load_reference("pendulum3d_regular")
    finally:
        base.load_reference.cache_clear()


def test_reference_refuses_times_off_its_grid():
    suite = pendulum3d.make_regular()
    with pytest.raises(ValueError, match="sampled every"):
        suite.reference(np.array([0.001]))


@pytest.mark.parametrize("name", ["lgvi-exp", "lgvi-cayley"])
def test_regular_orbit_order_two_against_the_reference(name):
    study = runner.converge_h(pendulum3d.REGULAR, {}, name, pendulum3d.default_h0(2), 6)
    assert abs(study.fit.value - 2) < 0.35, (study.fit, study.points)


@pytest.mark.parametrize("name", ["lgvi-exp", "lgvi-cayley"])
def test_chaotic_orbit_invariants(name):
    suite = pendulum3d.make()
    traj = integrate(integrators.get(name), suite.problems[0], suite.state0, suite.h, 4000)  # to t = 200
    per_step, summary = suite.metrics(traj.times, traj.q, traj.p)
    assert summary["max_vertical_momentum_error"] < 1e-12  # a momentum map: kept by the variational integrator
    assert summary["max_orthogonality_error"] < 1e-13
    assert metrics.drift_class(per_step["energy_error"]) == "bounded", metrics.drift_ratio(per_step["energy_error"])
    assert np.isnan(per_step["attitude_error"][-1])  # no pointwise reference past t = 20


def test_rk4_breaks_the_invariants_that_lgvi_keeps():
    suite = pendulum3d.make()
    traj = integrate(integrators.get("rk4-so3"), suite.problems[0], suite.state0, suite.h, 4000)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    assert summary["max_orthogonality_error"] > 1e-8 and summary["max_vertical_momentum_error"] > 1e-8


def test_default_attitude_error_is_measured_up_to_t20():
    suite = pendulum3d.make()
    traj = integrate(integrators.get("lgvi-cayley"), suite.problems[0], suite.state0, suite.h, suite.n_steps)
    per_step, _ = suite.metrics(traj.times, traj.q, traj.p)
    assert np.all(np.isfinite(per_step["attitude_error"]))
    angle0 = float(so3.geodesic_angle(traj.q[0], suite.reference(np.zeros(1))[0][0]))
    assert angle0 == 0.0


def test_other_parameters_get_an_independent_run_time_reference():
    """Away from the shipped data the reference is scipy's DOP853 on the quaternion form; at the regular orbit's
    own data it must agree with the shipped extended-precision solve to DOP853's tolerance (1e-13) times the
    regular orbit's mild error growth over t <= 50."""
    shipped = pendulum3d.make_regular()
    runtime = pendulum3d._DOP853Reference((0.13, 0.28, 0.17), 9.81 * np.array([0.0, 0.0, 0.3]),
                                          np.array([0.3, 0.3, 0.0]) / np.sqrt(2.0), shipped.state0[1])
    times = np.arange(0, 16001, 400) / 320  # t = 0, 1.25, ..., 50 on the shipped grid
    (R_a, Pi_a), (R_b, Pi_b) = shipped.reference(times), runtime(times)
    assert np.abs(R_a - R_b).max() < 1e-10 and np.abs(Pi_a - Pi_b).max() < 1e-10
    other = pendulum3d.REGULAR.build({"rho3": "0.25", "Omega1": "0.4"})
    assert other.reference_provenance.startswith("scipy DOP853") and other.params["rho3"] == 0.25
    assert shipped.reference_provenance.startswith("reference_data/pendulum3d_regular.npz")
    errors = []
    for h in (0.01, 0.005):  # to t = 2: the LGVI's second order shows against the run-time reference
        traj = integrate(integrators.get("lgvi-cayley"), other.problems[0], other.state0, h, round(2 / h))
        errors.append(other.metrics(traj.times, traj.q, traj.p)[1]["final_attitude_error"])
    assert abs(np.log2(errors[0] / errors[1]) - 2) < 0.1, errors
