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
