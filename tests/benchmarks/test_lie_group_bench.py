"""Speed of the Lie group methods (pytest-benchmark): exp vs Cayley per step, and ensembles by vmap.

    pytest tests/benchmarks/test_lie_group_bench.py --benchmark-enable

Per-step cost is measured warm on the free rigid body and on the regular 3D pendulum, 10^4 steps for the
LGVIs and RK4; the spectral Lie group VIs take the seed's setting (h = 0.6, 20 steps, t = 12, regular
pendulum) for N = 5, 10, 20 nodes in each chart; the HP Lie group collocation methods the free body at
h = 0.1, 1000 steps, s = 2 and 4.  Both families' structured steps are timed interleaved with their
autodiff reference paths (and with full Newton), and the spectral step's pieces (map, tangent, its
derivatives, potential, assembly, solve, guess) at N = 20 apart (-m slow).  The ensemble case integrates
N initial conditions of the 3D pendulum at once with integrators.solve_ensemble (N = 10^4 by default;
10^5 with -m slow), fixed and adaptive Newton, interleaved with a hand-written kernel of the same map
(the yardstick), and records sample-steps per second of each and the ratios.
"""

import time
from dataclasses import replace

import jax
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np
import pytest
from jax import lax

import integrators
from integrators import NewtonSettings, RigidBodyProblem, integrate, so3
from integrators.lie_group import LGVI, CayleyMap, ChartDynamics, chart_lagrangian, chart_terms, quadrature_hessian
from suites import pendulum3d, rigid_body

SUITES = {"rigid_body": (rigid_body.make, 0.1), "pendulum3d_regular": (pendulum3d.make_regular, 0.05)}


def _timed_run(benchmark, suite_name, suite, name, h, steps, rounds):
    """Compile, time ``rounds`` warm runs, record cost and accuracy; the summary metrics for the checks."""
    method = integrators.get(name)
    integrate(method, suite.problems[0], suite.state0, h, steps)  # compiles
    traj = benchmark.pedantic(integrate, args=(method, suite.problems[0], suite.state0, h, steps), rounds=rounds,
                              iterations=1)
    _, summary = suite.metrics(traj.times, traj.q, traj.p)
    benchmark.extra_info.update({"suite": suite_name, "integrator": name, "h": h, "steps": steps,
                                 "per_step_us": traj.wall_time_s / steps * 1e6,
                                 "newton_iterations_mean": float(traj.iterations.mean()), **summary})
    return method, summary


@pytest.mark.parametrize("suite_name", list(SUITES))
@pytest.mark.parametrize("name", ["lgvi-exp", "lgvi-cayley", "rk4-so3"])
def test_per_step_cost(benchmark, name, suite_name):
    make, h = SUITES[suite_name]
    method, summary = _timed_run(benchmark, suite_name, make(), name, h, 10_000, rounds=3)
    if method.on_group:
        assert summary["max_orthogonality_error"] < 1e-13


def _structured_against_reference(benchmark, suite_name, suite, name, h, steps):
    """The structured step (closed-form Jacobian, simplified Newton: the default), the same with full Newton,
    and the autodiff path as first written (reference=True, jacfwd Jacobian, full Newton), as jitted scans
    timed interleaved (5 rounds, minima, compile apart).  Records per-step cost, compile time and Newton
    iterations of each and the ratios; checks that all three end where the reference does (a few ulps per
    step of equations solved to round-off, accumulated with the linear error growth of a regular orbit over
    <= 1000 steps: 1e-12) and stay on SO(3)."""
    structured = integrators.get(name)
    contenders = {"structured": structured, "structured_full_newton": replace(structured, newton=NewtonSettings()),
                  "reference": replace(structured, reference=True, newton=NewtonSettings())}
    problem = suite.problems[0]
    scans = {key: jax.jit(lambda R, Pi, m=m: integrators.solve(m, problem, (R, Pi), h, steps))
             for key, m in contenders.items()}
    state0 = tuple(jnp.asarray(x) for x in suite.state0)
    outputs, wall, compile_s = benchmark.pedantic(_interleaved, args=(scans, state0, 5), rounds=1, iterations=1)
    per_step_us = {key: w / steps * 1e6 for key, w in wall.items()}
    benchmark.extra_info.update({
        "suite": suite_name, "integrator": name, "h": h, "steps": steps,
        **{f"per_step_us_{key}": t for key, t in per_step_us.items()},
        **{f"compile_s_{key}": c for key, c in compile_s.items()},
        **{f"newton_iterations_mean_{key}": float(np.mean(out[1].iterations)) for key, out in outputs.items()},
        "per_step_us": per_step_us["structured"],
        "reference_over_structured": per_step_us["reference"] / per_step_us["structured"],
        "full_newton_over_simplified": per_step_us["structured_full_newton"] / per_step_us["structured"],
    })
    (R_ref, Pi_ref), _ = outputs["reference"]
    for (R, Pi), info in outputs.values():
        assert bool(np.all(info.converged))
        np.testing.assert_allclose(R, R_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Pi, Pi_ref, rtol=0, atol=1e-12 * float(np.max(np.abs(Pi_ref))))
        assert float(np.max(jax.vmap(so3.orthogonality_error)(R))) < 1e-13
    return outputs["structured"][0]


@pytest.mark.parametrize("nodes", [5, 10, pytest.param(20, marks=pytest.mark.slow)])
@pytest.mark.parametrize("chart", ["exp", "cayley"])
def test_spectral_lie_per_step_cost(benchmark, chart, nodes):
    _structured_against_reference(benchmark, "pendulum3d_regular", pendulum3d.make_regular(),
                                  f"spectral-lie-{chart}-{nodes}", 0.6, 20)


@pytest.mark.parametrize("stages", [2, pytest.param(4, marks=pytest.mark.slow)])
@pytest.mark.parametrize("chart", ["exp", "cayley"])
def test_hp_lie_per_step_cost(benchmark, chart, stages):
    suite = rigid_body.make()
    R, Pi = _structured_against_reference(benchmark, "rigid_body", suite, f"hp-lie-{chart}-{stages}", 0.1, 1000)
    _, summary = suite.metrics(0.1 * np.arange(1001), np.asarray(R), np.asarray(Pi))
    assert summary["max_rel_casimir_error"] < 1e-13


def _structured_pieces(method, problem, R, Pi, h):
    """The structured step's pieces at the N Gauss points of its converged step from (R, Pi), as jitted
    functions with their arguments: the map tau, the tangent T and G = d(T v)/dx, those and the second
    derivatives N and H, the potential's moment and its derivative, all chart terms, the Hessian assembly,
    the residual, residual and Jacobian, LU factor and solve of the Jacobian, the RK4 guess, the step."""
    tau, quad = method.group_map, method.quadrature
    c, _, _ = jax.jit(method.solve_step, static_argnums=0)(problem, R, Pi, h)
    x, v = jnp.asarray(quad.X) @ c, jnp.asarray(quad.Y) @ c / h

    def coefficients(x):
        return tau.left_tangent_coefficients(so3.dot(x, x))

    def tangent(x, v):
        k, k_s, _ = coefficients(x)
        return so3.tangent_matrix(k, x), so3.tangent_jacobian(k, k_s, x, v)

    def tangent_and_derivatives(x, v):
        k, k_s, k_ss = coefficients(x)
        return (*tangent(x, v), so3.tangent_mixed(k, k_s, x, v), so3.tangent_hessian(k, k_s, k_ss, x, v, v))

    def potential(R, x):
        Q = so3.dot(R, tau.map_from_tangent(coefficients(x)[0], x))
        return problem.moment(Q), jax.jacfwd(lambda e: problem.moment(Q + so3.dot(Q, so3.hat(e))))(jnp.zeros(3))

    def terms(R, x, v):
        return jax.vmap(lambda x, v: chart_terms(tau, problem, R, x, v))(x, v)

    jacobian = method.jacobian(problem, R, Pi, c, h).reshape(c.size, c.size)
    lu = jax.scipy.linalg.lu_factor(jacobian)
    pieces = {
        "map": (jax.vmap(lambda x: tau.map_from_tangent(coefficients(x)[0], x)), (x,)),
        "tangent": (jax.vmap(tangent), (x, v)),
        "tangent_and_derivatives": (jax.vmap(tangent_and_derivatives), (x, v)),
        "potential": (jax.vmap(potential, in_axes=(None, 0)), (R, x)),
        "chart_terms": (terms, (R, x, v)),
        "assembly": (lambda t: quadrature_hessian(quad, t, 1.0, 1 / h), (jax.jit(terms)(R, x, v),)),
        "residual": (lambda c: method.residual(problem, R, Pi, c, h), (c,)),
        "residual_and_jacobian": (lambda c: method._structured(problem, R, Pi, c, h)[:2], (c,)),
        "lu_factor": (jax.scipy.linalg.lu_factor, (jacobian,)),
        "lu_solve": (jax.scipy.linalg.lu_solve, (lu, jnp.ones(c.size))),
        "guess": (lambda R, Pi: method.galerkin._initial_guess(ChartDynamics(tau, problem, R), jnp.zeros(3), Pi, h),
                  (R, Pi)),
        "step": (lambda R, Pi: method.solve_step(problem, R, Pi, h)[1], (R, Pi)),
    }
    return pieces, c


@pytest.mark.slow
def test_spectral_lie_cost_breakdown(benchmark):
    # N = 20, h = 0.6, the regular pendulum's initial state; each piece of both charts timed in isolation
    # (jitted, 20 calls a round, all interleaved, 5 rounds, minima), the reference's residual, jacfwd Jacobian,
    # guess and step beside: extra_info has "<chart>_<piece>_us".
    suite, h = pendulum3d.make_regular(), 0.6
    problem, (R, Pi) = suite.problems[0], (jnp.asarray(x) for x in suite.state0)
    functions, args, converged = {}, {}, {}
    for chart in ("exp", "cayley"):
        method = integrators.get(f"spectral-lie-{chart}-20")
        reference = replace(method, reference=True, newton=NewtonSettings())
        pieces, c = _structured_pieces(method, problem, R, Pi, h)
        pieces |= {
            "reference_residual": (lambda c, m=reference: m.reference_residual(problem, R, Pi, c, h), (c,)),
            "reference_jacobian": (jax.jacfwd(lambda c, m=reference: m.reference_residual(problem, R, Pi, c, h)),
                                   (c,)),
            "reference_guess": (lambda R, Pi, m=reference: m.galerkin._initial_guess(
                chart_lagrangian(m.group_map, problem, R), jnp.zeros(3), Pi, h), (R, Pi)),
            "reference_step": (lambda R, Pi, m=reference: m.solve_step(problem, R, Pi, h)[1], (R, Pi)),
        }
        functions |= {f"{chart}_{key}": jax.jit(fn) for key, (fn, _) in pieces.items()}
        args |= {f"{chart}_{key}": a for key, (_, a) in pieces.items()}
        converged[chart] = c
    outputs, wall = benchmark.pedantic(_interleaved_calls, args=(functions, args, 5, 20), rounds=1, iterations=1)
    benchmark.extra_info.update({"nodes": 20, "h": h, **{f"{key}_us": w * 1e6 for key, w in wall.items()},
                                 "exp_over_cayley_step": wall["exp_step"] / wall["cayley_step"],
                                 "exp_over_cayley_reference_step": wall["exp_reference_step"]
                                 / wall["cayley_reference_step"]})
    # What was timed is what the step uses: at the converged coefficients the residual is at round-off and
    # equals the reference's, the Jacobian is the reference's jacfwd (tests/test_lie_chart_structured.py), and
    # the steps end at the same state.
    for chart in ("exp", "cayley"):
        residual, jacobian = outputs[f"{chart}_residual_and_jacobian"]
        np.testing.assert_allclose(residual, outputs[f"{chart}_reference_residual"], rtol=0, atol=1e-13)
        assert float(np.max(np.abs(residual))) <= 1e-12
        reference_jacobian = outputs[f"{chart}_reference_jacobian"]
        assert float(np.max(np.abs(jacobian - reference_jacobian))) <= 1e-12 * float(np.max(np.abs(jacobian)))
        for a, b in zip(outputs[f"{chart}_step"], outputs[f"{chart}_reference_step"]):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)


# --- Ensemble throughput: integrators.solve_ensemble against a hand-written kernel of the same map ---------
#
# The 3D pendulum of suites/pendulum3d.py, built here with its closed-form moment M = m g rho x (R^T e3)
# (integrators/problems.py), LGVI-Cayley at h = 0.05 for 20 steps, members from the pendulum3d_ensemble
# fixture.  NEWTON_ITERATIONS = 4 is the most the adaptive solve takes on this ensemble (checked below),
# so the fixed-iteration solve converges for every member and both kernels do the same work.
J_DIAG, RHO, MG, ENSEMBLE_H, ENSEMBLE_STEPS, NEWTON_ITERATIONS = (0.13, 0.28, 0.17), (0.0, 0.0, 0.3), 9.81, 0.05, 20, 4
PENDULUM_ANALYTIC = RigidBodyProblem(np.diag(J_DIAG), lambda R: -MG * R[2] @ jnp.asarray(RHO),  # -m g e3^T R rho
                                     analytic_moment=lambda R: MG * jnp.cross(jnp.asarray(RHO), R[2]))


def _yardstick(R, Pi, h, n_steps, iterations):
    """The LGVI-Cayley map of integrators/lie_group.py for the pendulum above, by hand: every member's
    12 state components as arrays over the ensemble, scalar expressions only, J diagonal, Newton on
    r(f) = J f + f x J f / 2 - (1 + |f|^2/4) mu with J_r = J + (f^ J - (J f)^)/2 - mu f^T / 2, a fixed
    number of corrections, Cramer's rule; no convergence test, residual or iteration count."""
    J0, J1, J2 = J_DIAG
    q0, q1, q2 = RHO

    def moment(u0, u1, u2):  # m g rho x u, u = R^T e3 (the third row of R)
        return MG * (q1 * u2 - q2 * u1), MG * (q2 * u0 - q0 * u2), MG * (q0 * u1 - q1 * u0)

    def newton(_, f):
        f0, f1, f2, u0, u1, u2 = f
        g0, g1, g2 = J0 * f0, J1 * f1, J2 * f2
        s = 1 + (f0 * f0 + f1 * f1 + f2 * f2) / 4
        r0 = g0 + (f1 * g2 - f2 * g1) / 2 - s * u0
        r1 = g1 + (f2 * g0 - f0 * g2) / 2 - s * u1
        r2 = g2 + (f0 * g1 - f1 * g0) / 2 - s * u2
        a00, a01, a02 = J0 - u0 * f0 / 2, (g2 - f2 * J1 - u0 * f1) / 2, (f1 * J2 - g1 - u0 * f2) / 2
        a10, a11, a12 = (f2 * J0 - g2 - u1 * f0) / 2, J1 - u1 * f1 / 2, (g0 - f0 * J2 - u1 * f2) / 2
        a20, a21, a22 = (g1 - f1 * J0 - u2 * f0) / 2, (f0 * J1 - g0 - u2 * f1) / 2, J2 - u2 * f2 / 2
        c00, c01, c02 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
        det = a00 * c00 + a01 * c01 + a02 * c02
        d0 = (r0 * c00 + r1 * (a02 * a21 - a01 * a22) + r2 * (a01 * a12 - a02 * a11)) / det
        d1 = (r0 * c01 + r1 * (a00 * a22 - a02 * a20) + r2 * (a02 * a10 - a00 * a12)) / det
        d2 = (r0 * c02 + r1 * (a01 * a20 - a00 * a21) + r2 * (a00 * a11 - a01 * a10)) / det
        return f0 - d0, f1 - d1, f2 - d2, u0, u1, u2

    def step(_, state):
        R, (p0, p1, p2) = state[:9], state[9:]
        m0, m1, m2 = moment(*R[6:])
        mu = (h * p0 + h * h / 2 * m0, h * p1 + h * h / 2 * m1, h * p2 + h * h / 2 * m2)
        f0, f1, f2, *_ = lax.fori_loop(0, iterations, newton, (h * p0 / J0, h * p1 / J1, h * p2 / J2, *mu))
        a = 4 / (4 + f0 * f0 + f1 * f1 + f2 * f2)
        b = a / 2
        F = ((1 - b * (f1 * f1 + f2 * f2), b * f0 * f1 - a * f2, b * f0 * f2 + a * f1),
             (b * f0 * f1 + a * f2, 1 - b * (f0 * f0 + f2 * f2), b * f1 * f2 - a * f0),
             (b * f0 * f2 - a * f1, b * f1 * f2 + a * f0, 1 - b * (f0 * f0 + f1 * f1)))
        R_next = tuple(R[3 * i] * F[0][j] + R[3 * i + 1] * F[1][j] + R[3 * i + 2] * F[2][j]
                       for i in range(3) for j in range(3))
        w = (p0 + h / 2 * m0, p1 + h / 2 * m1, p2 + h / 2 * m2)
        M_next = moment(*R_next[6:])
        Pi_next = tuple(F[0][j] * w[0] + F[1][j] * w[1] + F[2][j] * w[2] + h / 2 * M_next[j] for j in range(3))
        return (*R_next, *Pi_next)

    state = lax.fori_loop(0, n_steps, step, (*(R[:, i, j] for i in range(3) for j in range(3)),
                                             *(Pi[:, i] for i in range(3))))
    return jnp.stack(state[:9], axis=-1).reshape(-1, 3, 3), jnp.stack(state[9:], axis=-1)


def _interleaved_calls(functions, args, rounds, calls):
    """Compile each function apart, then ``rounds`` rounds of ``calls`` warm calls each, in turn: (outputs,
    minimum wall time of one call per function)."""
    outputs = {key: jax.block_until_ready(fn(*args[key])) for key, fn in functions.items()}
    best = dict.fromkeys(functions, np.inf)
    for _ in range(rounds):
        for key, fn in functions.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                out = fn(*args[key])
            jax.block_until_ready(out)
            best[key] = min(best[key], (time.perf_counter() - t0) / calls)
    return outputs, best


def _interleaved(contenders, args, rounds):
    """Compile each contender apart, then ``rounds`` rounds of one warm run each, in turn: (outputs,
    minimum wall time per contender, compile time per contender)."""
    outputs, compile_s = {}, {}
    for name, fn in contenders.items():
        t0 = time.perf_counter()
        outputs[name] = jax.block_until_ready(fn(*args))
        compile_s[name] = time.perf_counter() - t0
    walls = {name: [] for name in contenders}
    for _ in range(rounds):
        for name, fn in contenders.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            walls[name].append(time.perf_counter() - t0)
    return outputs, {name: min(w) for name, w in walls.items()}, compile_s


@pytest.mark.parametrize("n_samples", [10_000, pytest.param(100_000, marks=pytest.mark.slow)], ids=["1e4", "1e5"])
def test_ensemble_throughput(benchmark, n_samples, pendulum3d_ensemble):
    R0, Pi0 = pendulum3d_ensemble(n_samples)
    h, steps = ENSEMBLE_H, ENSEMBLE_STEPS
    fixed = LGVI(CayleyMap(), newton=NewtonSettings(fixed_iterations=NEWTON_ITERATIONS))
    contenders = {
        "solve_ensemble_fixed": jax.jit(lambda R, Pi: integrators.solve_ensemble(fixed, PENDULUM_ANALYTIC, (R, Pi),
                                                                                 h, steps)),
        "solve_ensemble_adaptive": jax.jit(lambda R, Pi: integrators.solve_ensemble(LGVI(CayleyMap()),
                                                                                    PENDULUM_ANALYTIC, (R, Pi), h,
                                                                                    steps)),
        "yardstick": jax.jit(lambda R, Pi: _yardstick(R, Pi, h, steps, NEWTON_ITERATIONS)),
    }
    outputs, wall, compile_s = benchmark.pedantic(_interleaved, args=(contenders, (R0, Pi0), 5), rounds=1,
                                                  iterations=1)
    rate = {name: n_samples * steps / w for name, w in wall.items()}
    benchmark.extra_info.update({
        "samples": n_samples, "steps": steps, "newton_iterations": NEWTON_ITERATIONS,
        **{f"sample_steps_per_s_{name}": r for name, r in rate.items()},
        **{f"compile_s_{name}": c for name, c in compile_s.items()},
        "sample_steps_per_s": rate["solve_ensemble_fixed"],
        "ratio_to_yardstick": rate["solve_ensemble_fixed"] / rate["yardstick"],
        "adaptive_ratio_to_yardstick": rate["solve_ensemble_adaptive"] / rate["yardstick"],
    })
    (R, Pi), info = outputs["solve_ensemble_fixed"]
    (R_a, Pi_a), info_a = outputs["solve_ensemble_adaptive"]
    R_y, Pi_y = outputs["yardstick"]
    assert bool(np.all(info.converged)) and bool(np.all(info_a.converged))
    assert int(np.max(info_a.iterations)) <= NEWTON_ITERATIONS  # so the fixed count is enough for everyone
    # The same map, the same iterates up to the order of floating-point operations: 20 steps of a few ulps.
    for other_R, other_Pi in ((R_y, Pi_y), (R_a, Pi_a)):
        np.testing.assert_allclose(R, other_R, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Pi, other_Pi, rtol=0, atol=1e-13)
    assert float(np.max(jax.vmap(so3.orthogonality_error)(R))) < 1e-13
    assert float(np.max(jax.vmap(so3.orthogonality_error)(R_y))) < 1e-13
