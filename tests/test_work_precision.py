"""Work-precision sets: the baselines' answers, their evaluation counts, the command, the missing extra.

Tolerances:
- a tolerance-controlled run's global error is at most the sum of its local errors, each bounded by
  rtol |z| + atol (|z| <= 2.5 on this orbit: |p| at the pericentre is 2, |q| at the apocentre 1.6), carried
  forward by the flow; over one Kepler orbit the flow stretches errors by at most the growth of the phase
  error, linear in time (Kepler's third law: d(phase) = -3/2 dE t), a factor below 10 here, so
  error <= 10 x steps x (2.5 rtol + atol);
- the rigid body's quaternion form: the same bound with |z| = |q| + |Pi| <= 2 (the free body's flow is
  bounded on its level set: no stretching beyond a factor 10 in one period either);
- ProjectedRK4 leaves Pi alone, so on the free body (Pi' independent of R) its Pi equals RK4's bit for
  bit; its R is the polar factor, orthogonal to round-off (a few eps).
"""

import importlib.util
import json

import jax
import numpy as np
import pytest

import integrators
import suites
from integrators import HamiltonianProblem
from integrators.base import MissingExtra
from suites import kepler, rigid_body
from suites.harness import cli
from suites.harness import work_precision as wp

needs_diffrax = pytest.mark.skipif(importlib.util.find_spec("diffrax") is None,
                                   reason="diffrax is not installed (the extra 'baselines')")


def _steps(traj, solver):
    stages = {"dopri8": 13, "tsit5": 6}[solver]
    return (traj.evaluations - 1) // stages


@needs_diffrax
@pytest.mark.parametrize("solver", ["dopri8", "tsit5"])
@pytest.mark.parametrize("rtol", [1e-8, 1e-11])
def test_diffrax_on_kepler_within_its_tolerance(solver, rtol):
    suite = kepler.make(0.6)
    method = integrators.get(solver, rtol=rtol, atol=rtol * 1e-2)
    traj = integrators.integrate(method, suite.problem_for(method), suite.state0, 2 * np.pi / 50, 50)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    assert summary["max_position_error"] <= 10 * _steps(traj, solver) * (2.5 * rtol + rtol * 1e-2)
    assert traj.compile_time_s > 0 and traj.wall_time_s > 0
    again = integrators.integrate(method, suite.problem_for(method), suite.state0, 2 * np.pi / 50, 50)
    assert again.compile_time_s == 0.0 and np.array_equal(again.q, traj.q)  # compiled once


@pytest.mark.parametrize("name", [pytest.param("dopri8", marks=needs_diffrax), "dop853"])
def test_adaptive_baselines_on_the_quaternion_form_of_the_rigid_body(name):
    suite = rigid_body.make()
    rtol = 1e-10
    method = integrators.get(name, rtol=rtol, atol=rtol * 1e-2)
    traj = integrators.integrate(method, suite.problem_for(method), suite.state0, 0.5, 20)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    steps = _steps(traj, name) if name == "dopri8" else traj.evaluations / 12  # DOP853: 12 evaluations a step
    bound = 10 * steps * (2 * rtol + rtol * 1e-2)
    assert summary["max_body_momentum_error"] <= bound and summary["max_attitude_error"] <= bound
    if name == "dopri8":
        assert summary["max_orthogonality_error"] < 1e-14  # R read from the normalized quaternion


def test_projected_rk4_stays_on_so3_with_rk4s_momentum():
    suite = rigid_body.make()
    plain, projected = integrators.get("rk4-so3"), integrators.get("rk4-so3-projected")
    a = integrators.integrate(plain, suite.problem_for(plain), suite.state0, 0.1, 300)
    b = integrators.integrate(projected, suite.problem_for(projected), suite.state0, 0.1, 300)
    assert np.array_equal(a.p, b.p)
    orthogonality = np.abs(np.einsum("kji,kjl->kil", b.q, b.q) - np.eye(3)).max()
    assert orthogonality < 1e-14 < np.abs(np.einsum("kji,kjl->kil", a.q, a.q) - np.eye(3)).max()
    assert b.evaluations == 4 * 300


def _counted_kepler():
    """Kepler whose H counts its evaluations (each vector field evaluates H twice: dH/dq and dH/dp)."""
    calls = [0]

    def hamiltonian(q, p):
        jax.debug.callback(lambda _: calls.__setitem__(0, calls[0] + 1), q[0])
        return kepler.energy(q, p)

    return HamiltonianProblem(hamiltonian, dim=2, separable=True, name="kepler_counted"), calls


@needs_diffrax
@pytest.mark.parametrize(("name", "exact"), [("rk4", True), ("dop853", True), ("dopri8", False), ("tsit5", False)])
def test_evaluations_match_a_direct_count(name, exact):
    problem, calls = _counted_kepler()
    options = {} if name == "rk4" else {"rtol": 1e-8, "atol": 1e-10}
    traj = integrators.integrate(integrators.get(name, **options), problem, kepler.initial_state(0.6), 0.5, 10)
    counted = calls[0] // 2 - (name == "dop853")  # DOP853's wrapper calls its jitted field once to compile it
    if exact:
        assert traj.evaluations == counted
    else:  # from diffrax's step count (integrators/baselines.py)
        assert counted - 5 <= traj.evaluations <= counted and traj.evaluations >= 0.99 * counted


def test_compositions_count_their_kicks():
    method = integrators.get("kahan-li-8")
    suite = kepler.make(0.6)
    traj = integrators.integrate(method, suite.problem_for(method), suite.state0, 0.1, 20)
    assert traj.evaluations == 18 * 20  # 17 drifts, 18 kicks


def test_missing_extra_names_it(monkeypatch, capsys):
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "diffrax" else find_spec(name, *a))
    suite = kepler.make(0.6)
    method = integrators.get("dopri8")
    with pytest.raises(MissingExtra, match=r"needs diffrax \(not installed\): pip install 'geomint\[baselines\]'"):
        integrators.integrate(method, suite.problem_for(method), suite.state0, 0.1, 10)
    code = cli.main(["work-precision", "kepler", "--quick", "--rounds", "1", "--integrator", "dopri8"])
    message = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and any("geomint[baselines]" in line for line in message)


@needs_diffrax
def test_work_precision_small_sweep_json_and_plot(tmp_path, capsys):
    """Three settings per method on two Kepler orbits: curves, fits with standard errors, ratios."""
    study = wp.Study("kepler", 4 * np.pi, 4, (
        wp.Sweep("kahan-li-8", "h", (40, 57, 80)),
        wp.Sweep("dopri8", "rtol", (1e-8, 1e-9, 1e-10), wp.BASELINE),
        wp.Sweep("heyoka", "tol", (1e-8, 1e-10, 1e-12), wp.PEER, label="heyoka taylor"),
    ), "2 orbits", {"e": 0.6})
    doc = wp.work_precision(study, rounds=2)
    json.dumps(doc, allow_nan=False)
    assert doc["schema"] == "geomint.work_precision/1" and doc["error_metric"] == "final_position_error"
    assert {"final_position_error", "max_rel_energy_error", "max_angular_momentum_error"} <= set(doc["metrics"])
    kahan, dopri, heyoka = doc["curves"]
    assert [p["setting"] for p in kahan["points"]] == [40, 57, 80]
    assert all(p["failure"] is None and p["wall_time_s"] > 0 for c in doc["curves"] for p in c["points"])
    assert kahan["points"][0]["evaluations"] == 18 * 40 * 4 and heyoka["points"][0]["evaluations"] is None
    fit = kahan["fits"]["final_position_error"]["setting"]
    assert fit["kind"] == "order" and fit["stderr"] is not None and fit["stderr"] >= 0
    cost = dopri["fits"]["final_position_error"]["evaluations"]
    assert cost["kind"] == "cost" and cost["value"] < 0 and cost["stderr"] is not None
    for row in doc["ratios"]:
        assert row["ratio"] == pytest.approx(row["baseline_wall_s"] / row["geomint_wall_s"])

    from suites.harness.plots import work_precision_plot

    work_precision_plot(doc, tmp_path / "wp.png", ["final_position_error"])
    assert (tmp_path / "wp.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_wall_at_interpolates_on_the_pareto_front():
    curve = {"points": [{"failure": None, "wall_time_s": w, "metrics": {"e": e}}
                        for w, e in [(1.0, 1e-4), (2.0, 2e-4), (10.0, 1e-6)]]}
    assert wp.wall_at(curve, "e", 1e-5) == pytest.approx(np.sqrt(10.0))  # halfway in log between 1 s and 10 s
    assert wp.wall_at(curve, "e", 1e-7) is None and wp.wall_at(curve, "e", 1e-3) is None


def test_work_precision_command(tmp_path, capsys):
    path = tmp_path / "wp.json"
    code = cli.main(["work-precision", "rigid_body", "--quick", "--rounds", "1", "--integrator", "lgvi-cayley",
                     "--integrator", "rk4-so3-projected", "--json", str(path)])
    out = capsys.readouterr().out
    assert code == 0 and "lgvi-cayley" in out
    doc = json.loads(path.read_text())
    assert [c["method"] for c in doc["curves"]] == ["lgvi-cayley", "rk4-so3-projected"]
    assert doc["suite"] == "rigid_body" and doc["n_out"] == 10 and doc["rounds"] == 1


def test_unknown_method_of_a_study_is_a_usage_error(capsys):
    assert cli.main(["work-precision", "kepler", "--integrator", "no-such"]) != 0
    assert "has no method 'no-such'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no work-precision study"):
        wp.study("nonsqueezing")



def _synthetic_set() -> dict:
    """A work-precision document of two curves (error = cost^-p), without running anything."""
    def curve(method, kind, vary, order, scale):
        points = [{"setting": k, "h": 1.0 / k, "wall_time_s": scale * k, "compile_time_s": 0.1, "evaluations": 10 * k,
                   "steps": None, "failure": None, "metrics": {"final_error": float(k) ** -order,
                                                               "max_rel_energy_error": 1e-12}} for k in (10, 20, 40)]
        fit = {"kind": "order", "value": float(order), "stderr": 0.01, "r2": 1.0, "expected": None, "used_points": []}
        return {"method": method, "integrator": method, "kind": kind, "vary": vary, "k": None, "points": points,
                "fits": {"final_error": {"setting": fit, "evaluations": None}}}
    curves = [curve("fast", wp.GEOMINT, "h", 4, 1e-3), curve("slow", wp.BASELINE, "rtol", 4, 1e-2)]
    return {"schema": "geomint.work_precision/1", "suite": "toy", "params": {}, "t_end": 10.0, "span": "t = 10",
            "n_out": 10, "rounds": 5, "metrics": ["final_error", "max_rel_energy_error"], "metric_docs": {},
            "error_metric": "final_error", "curves": curves, "ratios": wp.equal_accuracy_ratios(curves, "final_error")}


def test_ratios_at_equal_accuracy_on_synthetic_curves():
    rows = _synthetic_set()["ratios"]
    assert rows and all(r["ratio"] == pytest.approx(10.0) for r in rows)  # same curve, ten times the time
    assert all(r["geomint"] == "fast" and r["baseline"] == "slow" and r["peer"] is None for r in rows)
    assert all(r["evaluations"]["fast"] == pytest.approx(r["evaluations"]["slow"]) for r in rows)  # same evals
    assert all(r["wall_s"]["slow"] == pytest.approx(r["baseline_wall_s"]) for r in rows)


def test_dashboard_draws_work_precision_sets(tmp_path, capsys):
    from suites.harness import dashboard

    path = tmp_path / "wp.json"
    path.write_text(json.dumps(_synthetic_set()))
    page = dashboard.build([], tmp_path / "site", (), [path])
    text = page.read_text()
    assert "Work-precision sets" in text and "toy, t = 10" in text and "work_precision_0.png" in text
    assert (tmp_path / "site" / "work_precision_0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["dashboard", "--out", str(tmp_path / "site2"), "--work-precision", str(path)]) == 0
    assert cli.main(["dashboard", "--out", str(tmp_path / "site3")]) == 2
    assert "give at least one" in capsys.readouterr().err


@pytest.mark.parametrize("suite", ["rigid_body", "pendulum3d_regular"])
def test_heyoka_on_the_quaternion_form_within_its_tolerance(suite):
    """heyoka's Taylor steps on (q, Pi): the same bound as the adaptive RK (module docstring), |z| <= 2 + |Pi|."""
    pytest.importorskip("heyoka")
    study = wp.study(suite, ["heyoka"], quick=True)
    (curve,) = wp.work_precision(study, rounds=1)["curves"]
    s = suites.spec(suite).build()
    scale = 2 + np.linalg.norm(s.state0[1])
    for p in curve["points"]:
        error = max(p["metrics"]["max_attitude_error"], p["metrics"].get("max_body_momentum_error", 0.0))
        assert error <= 10 * p["steps"] * p["setting"] * scale
        assert p["metrics"]["max_orthogonality_error"] < 1e-14
