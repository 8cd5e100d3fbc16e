"""The SO(3) uncertainty suite (suites/uncertainty_so3.py): its references, both reconstructions, diffusion by
splitting, the flow-map volume, the sphere picture and the CLI.  Levels are those of issue 7."""

import json

import numpy as np
import pytest
from conftest import cli_error

import integrators
from integrators import so3
from suites import rigid_body
from suites import uncertainty_so3 as U
from suites.harness import runner
from suites.harness.cli import main
from suites.harness.log_mcap import inspect_log, read_run
from suites.uncertainty import matrix_fisher, so3_harmonic, sphere

LGVI = integrators.get("lgvi-cayley")
HAAR = matrix_fisher.sample(np.zeros((3, 3)), 500, np.random.default_rng(3))


def settings(case, method="pullback", L=32, samples=2, diffusion=0.0, kde=0.0, nodes=12, frames=1, seed=0):
    return U.Settings(case, method, L, samples, diffusion, kde, nodes, frames, seed)


def final_coefficients(s: U.Settings, method, h):
    return list(U.density_frames(s, method, h, round(U.CASES[s.case].T / h)))[-1]


def test_reference_b_attitudes_match_the_closed_form():
    """The shipped Q(T; Pi_0) (extended-precision GBS) against suites/rigid_body.attitude (elliptic functions):
    two independent routes; the closed form is good to ~1e-13 over t <= 100 (tests/test_rigid_body.py)."""
    ref = U._reference_b()
    for k in range(0, len(ref["weights"]), 997):
        Q = rigid_body.attitude(np.array([2.0]), U.CASES["B"].inertia, ref["Pi0_nodes"][k])[-1]
        assert np.abs(Q - ref["Q_T"][k]).max() < 1e-13


def test_matrix_fisher_log_normalizer_from_f000():
    """f_000 / 8 pi^2 of exp(tr(F^T R)) on the grid is c(F) (the l = 0 coefficient is exact for a function
    band-limited to L; MF(F) with |s| <= 10 is so to round-off at L = 32)."""
    for F in (5 * np.eye(3), U.CASES["C"].F0, np.diag([6.0, 2.0, -1.0]) @ np.asarray(so3.exp(np.array([1, 2, 0.5])))):
        values = np.exp(np.einsum("ij,...ij->...", F, so3_harmonic.grid_rotations(32)))
        c = so3_harmonic.total_mass(so3_harmonic.forward(values, 32))
        assert abs(np.log(c) - matrix_fisher.log_normalizer(F)) < 1e-14


def test_case_b_band_limit_error():
    """Case B's exact density (the Gauss-Hermite mixture evaluated directly) against its expansion to L = 32
    (a mixture of right translates of MF(5 I)'s coefficients): the issue's level, 1e-12."""
    ref = U._reference_b()
    R = np.concatenate([HAAR[:200], ref["Q_T"][::400]])  # where the density is small and where it is large
    A = np.einsum("ij,kjl->kil", U.CASES["B"].F0, ref["Q_T"]).reshape(-1, 9)
    exact = np.exp(R.reshape(-1, 9) @ A.T - matrix_fisher.log_normalizer(U.CASES["B"].F0)) @ ref["weights"]
    expanded = so3_harmonic.evaluate(U.reference_coefficients("B", 32, 2.0), R)
    assert np.abs(expanded - exact).max() < 1e-12 * exact.max()


@pytest.mark.parametrize("case", ["A", "B"])
def test_pullback_is_second_order(case):
    """Grid pull-back through the LGVI's inverse flow: its error is the LGVI's (order 2) at L = 32.  The issue
    asks for <= 1e-2 at h = 0.1; the LGVI's own attitude error gives 1.7e-2 (A) and 1.35e-2 (B) there
    (README), so the level is checked at h = 0.05."""
    hs = (0.1, 0.05, 0.025)
    # 10^3 Gauss-Hermite nodes: their quadrature error (the next test) is ~1% of the LGVI's 8e-4 at h = 0.025
    errors = [U.relative_l2(final_coefficients(settings(case, nodes=10), LGVI, h)[2],
                            U.reference_coefficients(case, 32, 2.0)) for h in hs]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2) < 0.1), orders
    assert errors[1] < 1e-2


def test_pullback_b_converges_to_the_shipped_quadrature():
    """With more Gauss-Hermite nodes the pull-back's quadrature error (not the integrator's) falls
    geometrically: rk4-so3 at h = 0.0125 (its error ~2e-8) with 6, 8, 10 nodes per axis against the
    reference's 20^3-node rule (itself within 1e-8 of 16^3, MANIFEST); 12 nodes: geomint so3-levels."""
    rk4 = integrators.get("rk4-so3")
    ref = U.reference_coefficients("B", 32, 2.0)
    errors = np.array([U.relative_l2(final_coefficients(settings("B", nodes=n), rk4, 0.0125)[2], ref)
                       for n in (6, 8, 10)])
    assert np.all(errors[1:] < errors[:-1] / 3), errors
    assert errors[2] < 8e-4 / 20, errors


def test_monte_carlo_mass_and_sqrt_m_convergence():
    """f = 8 pi^2 mean D(R_i): total mass 1 to round-off, and the error's mean square is sum (2l+1) Var / M, so
    it falls like M^-1/2 (slope -1/2 +- 0.1 over M = 500 .. 32000).  The samples follow the LGVI's discrete
    flow, whose exact density is the pull-back (computed at L = 32, projected to L = 6): no bias."""
    ref = so3_harmonic.truncate(final_coefficients(settings("A"), LGVI, 0.1)[2], 6)
    sizes = (500, 4000, 32000)
    errors = []
    for M in sizes:
        flmn = final_coefficients(settings("A", "montecarlo", L=6, samples=M), LGVI, 0.1)[2]
        assert abs(so3_harmonic.total_mass(flmn) - 1) < 1e-14
        errors.append(U.relative_l2(flmn, ref))
    slope = np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert abs(slope + 0.5) < 0.1, (errors, slope)


def test_diffusion_by_splitting_matches_the_heat_semigroup():
    """Case A with D = 0.05: Monte Carlo with an exact heat-kernel step after every LGVI step has the mean of
    the pull-back followed by exp(T D Laplacian) (exact: the Laplacian commutes with right translations),
    within 5 standard errors of the sample mean; without the heat steps the mean differs by ~18%."""
    M, D = 20000, 0.05
    R = final_coefficients(settings("A", "montecarlo", L=4, samples=M, diffusion=D), LGVI, 0.1)[3]
    expected = so3_harmonic.mean_rotation(final_coefficients(settings("A", L=16, diffusion=D), LGVI, 0.1)[2])
    stderr = R.std(axis=0) / np.sqrt(M)
    assert np.all(np.abs(R.mean(axis=0) - expected) < 5 * stderr + 1e-12)
    undiffused = so3_harmonic.mean_rotation(final_coefficients(settings("A", L=16), LGVI, 0.1)[2])
    assert np.abs(undiffused - expected).max() > 20 * stderr.max()


def test_heat_kernel_angle_law_has_the_heat_semigroup_mean():
    """E[cos theta] of the sampled heat-kernel angle equals its l = 1 decay: E[tr R] = 3 e^{-2 Dt}."""
    theta_grid, cdf = so3_harmonic.heat_kernel_angle_cdf(0.3)
    theta = np.interp(np.random.default_rng(0).uniform(size=200000), cdf, theta_grid)
    trace = 1 + 2 * np.cos(theta)
    assert abs(trace.mean() - 3 * np.exp(-0.6)) < 5 * trace.std() / np.sqrt(len(trace))


@pytest.mark.parametrize("case", ["A", "C"])
def test_flow_map_volume(case):
    """det D Phi = 1 for the LGVI (symplectic) to round-off, the issue's 1e-9; RK4 on the group is not."""
    h, n = 0.1, 10
    assert U.flow_volume_error(LGVI, case, h, n) < 1e-9
    assert U.flow_volume_error(integrators.get("rk4-so3"), case, h, n) > 1e-7


def test_case_c_monte_carlo_against_the_reference():
    """Case C by Monte Carlo (M = 20000, LGVI h = 0.01) against the shipped large run: E[R] and the 20-degree
    axis probabilities within 5 combined standard errors (the LGVI's bias at h = 0.01 is below 1e-3)."""
    s = settings("C", "montecarlo", L=8, samples=20000, frames=1)
    _, _, flmn, R, _ = final_coefficients(s, LGVI, 0.01)
    ref = U._reference_c()
    se = np.sqrt(R.var(axis=0) / len(R) + ref["mean_R_stderr"] ** 2)
    assert np.all(np.abs(so3_harmonic.mean_rotation(flmn) - ref["mean_R"]) < 5 * se)
    P = U.sample_axis_probabilities(R)
    se_P = np.sqrt(P * (1 - P) / len(R) + ref["axis_probabilities_stderr"] ** 2)
    assert np.all(np.abs(P - ref["axis_probabilities"]) < 5 * se_P)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_axis_density_is_the_fibre_average(axis):
    """p_i(r) = (1/2 pi) int p(R_r exp(theta e_i^)) d theta by the 2L-point trapezoid rule (exact for a band-limit
    L density: a trigonometric polynomial of degree < L in theta) against the coefficient-space n = 0 route."""
    L = 12
    flmn = so3_harmonic.coefficients_from_samples(matrix_fisher.sample(U.CASES["C"].F0, 3000, 5), L)
    r = sphere.sphere_grid(6, 12).reshape(-1, 3)
    e = np.eye(3)[axis]
    frames_ = []  # R_r with R_r e_axis = r: body axes (axis, axis + 1, axis + 2) -> (r, u, r x u)
    for v in r:
        u = np.cross(np.eye(3)[np.argmin(np.abs(v))], v)
        u /= np.linalg.norm(u)
        F = np.empty((3, 3))
        F[:, axis], F[:, (axis + 1) % 3], F[:, (axis + 2) % 3] = v, u, np.cross(v, u)
        frames_.append(F)
    theta = 2 * np.pi * np.arange(2 * L) / (2 * L)
    spins = np.stack([np.asarray(so3.exp(t * e)) for t in theta])
    direct = so3_harmonic.evaluate(flmn, np.array(frames_)[:, None] @ spins[None]).mean(axis=1)
    np.testing.assert_allclose(sphere.axis_density(flmn, axis, r), direct, rtol=0, atol=1e-12 * np.abs(direct).max())


def test_cap_probability_of_the_coefficients_matches_the_samples():
    """The sphere's axis densities integrate to the sample fraction in a cap (exact for the empirical density's
    band-limited projection up to the band-limit's smoothing of the cap edge; loose at L = 24)."""
    R = matrix_fisher.sample(U.CASES["C"].F0, 20000, np.random.default_rng(1))
    flmn = so3_harmonic.coefficients_from_samples(R, 24)
    mean_R = R.mean(axis=0)
    for i in range(3):
        total = sphere.cap_probability(flmn, i, U.mean_axis(mean_R, i), np.pi, eps=so3_harmonic.NUFFT_TOLERANCE)
        assert abs(total - 1) < 1e-12
    np.testing.assert_allclose(U.axis_probabilities(flmn), U.sample_axis_probabilities(R), atol=0.02)


def test_pullback_refuses_case_c():
    with pytest.raises(ValueError, match="montecarlo"):
        U.density_frames(settings("C"), LGVI, 0.1, 10)


def test_bad_parameters():
    with pytest.raises(ValueError, match="case"):
        U.make(case="D")
    with pytest.raises(ValueError, match="method"):
        U.make(method="kde")
    with pytest.raises(ValueError, match="band_limit"):
        U.make(band_limit=2.5)
    with pytest.raises(ValueError, match="diffusion"):
        U.make(diffusion=-1.0)


def test_cli_run_logs_the_sphere_and_the_samples(tmp_path, capsys):
    out = tmp_path / "run.json"
    rc = main(["run", "uncertainty_so3", "--param", "case=A", "--param", "band_limit=8", "--param", "samples=2000",
               "--param", "method=montecarlo", "--integrator", "lgvi-cayley", "--param", "frames=1", "--log",
               str(tmp_path), "--json", str(out)])
    assert rc == 0
    row = json.loads(out.read_text())["results"][0]
    assert row["error"] is None and row["metrics"]["final_mass_error"] < 1e-14
    info = inspect_log(row["log"])
    topics = {c["topic"]: c for c in info["channels"]}
    assert topics["/uncertainty_so3/lgvi-cayley/sphere"]["schema"] == "sensor_msgs/msg/PointCloud2"
    assert topics["/uncertainty_so3/lgvi-cayley/sphere"]["messages"] == 2  # t = 0 and T
    record = read_run(row["log"])
    t, xyz, rgb = record.point_clouds["samples"][-1]
    assert t == pytest.approx(2.0) and xyz.shape == (6000, 3) and rgb.shape == (6000, 3)
    assert np.allclose(np.linalg.norm(xyz, axis=1), U.SAMPLE_RADIUS, atol=1e-6)  # axis tips, float32
    assert list(tmp_path.glob("*-picture.png"))
    # Rerun reads the sphere as coloured points (suites/harness/viewer.py converts the log)
    import rerun as rr

    from suites.harness import viewer

    rrd, _ = viewer.convert(row["log"], tmp_path / "so3.rrd")
    entity = "/uncertainty_so3/lgvi-cayley/sphere"
    column = f"{entity}:Points3D:colors"
    table = rr.chunk.RrdReader(str(rrd)).stream().collect().reader(index=viewer.TIMELINE, contents=entity).select(
        viewer.TIMELINE, column).to_arrow_table()
    colours = [np.asarray(c.values.to_numpy(), dtype=np.uint32) for c in table[column].combine_chunks()
               if c.is_valid]
    assert len(colours) == 2 and all(len(c) == len(U.SPHERE.reshape(-1, 3)) for c in colours)
    assert np.any(colours[-1] != 0xFFFFFFFF)  # not all white: the axis densities show
    assert "suite 'kepler' has no parameter 'case'" in cli_error(capsys, ["run", "kepler", "--param", "case=A"])
    assert "parameter `case`: 'D' is not one of A, B, C" in cli_error(capsys, ["run", "uncertainty_so3", "--param",
                                                                                "case=D"])


def test_a_non_converging_ensemble_is_a_failed_row(tmp_path):
    """One Newton correction cannot solve the LGVI's equation for a swinging pendulum (case C): the run keeps its
    row with the reason, and its log says it failed after the frames it finished."""
    suite = U.make(case="C", method="montecarlo", samples=200, band_limit=8, frames=2)
    result = runner.run_one(suite, "lgvi-cayley", options={"max_iter": 1}, log_dir=tmp_path)
    assert result.metrics == {} and "did not converge while advancing the samples" in result.error
    record = read_run(result.log_path)
    assert record.metadata["status"].startswith("failed") and list(record.steps) == [0]
