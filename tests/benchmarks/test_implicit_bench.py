"""The implicit vector-space families (pytest-benchmark): structured Newton matrices against the autodiff
path they replace, the spectral VI against heyoka's Taylor integrator on Kepler, compile times against
Stormer-Verlet.

    pytest tests/benchmarks/test_implicit_bench.py --benchmark-enable            # quick per-step cases
    pytest tests/benchmarks/test_implicit_bench.py --benchmark-enable -m slow    # every case

Contenders run interleaved in one test (the reference in pedantic's untimed setup, the method in the
timed round); each one's minimum over the rounds, compile excluded unless compile is what is timed, goes
to extra_info with their ratio.  Each case then checks what it timed.
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import integrators
from integrators import HamiltonianProblem, LagrangianProblem, integrate
from integrators.galerkin import point_hessians
from integrators.integrate import clear_compiled
from integrators.newton import _factor, _solve
from suites import kepler  # the exact orbit (Kepler's equation)

E = 0.6
STATE0 = (np.array([1.0 - E, 0.0]), np.array([0.0, np.sqrt((1.0 + E) / (1.0 - E))]))  # pericentre, a = 1
LAGRANGIAN = LagrangianProblem(lambda q, v: 0.5 * v @ v + 1.0 / jnp.sqrt(q @ q), 2, name="kepler")
HAMILTONIAN = HamiltonianProblem(lambda q, p: 0.5 * p @ p - 1.0 / jnp.sqrt(q @ q), 2, separable=True, name="kepler")


def _problem(method):
    return LAGRANGIAN if isinstance(LAGRANGIAN, method.problem_types) else HAMILTONIAN


def _autodiff(method):
    """The path the structured matrices replace: full Newton on the jacfwd Jacobian of the residual."""
    return dataclasses.replace(method, newton=dataclasses.replace(method.newton, jacobian="full", autodiff=True))


def _position_error(traj, h):
    exact, _ = kepler.kepler_orbit(np.array([h * (len(traj.q) - 1)]), E)
    return float(np.linalg.norm(traj.q[-1] - exact[0]))


def _interleaved(benchmark, method, run_reference, h, steps, rounds):
    """Times ``method`` in pedantic's rounds and ``run_reference()`` before each; (trajectory, its walls,
    the reference's walls)."""
    walls, reference_walls = [], []

    def run():
        traj = integrate(method, _problem(method), STATE0, h, steps)
        walls.append(traj.wall_time_s)
        return traj

    traj = benchmark.pedantic(run, setup=lambda: reference_walls.append(run_reference()), rounds=rounds)
    return traj, min(walls), min(reference_walls)


PER_STEP = [("galerkin-lobatto-4-gauss-5", 0.3), ("spectral-legendre-25", 2.0), ("hp-gauss-2", 0.1),
            ("sprk-gauss-2", 0.1)]
PER_STEP_SLOW = [("spectral-cheb-25", 2.0), ("spectral-legendre-40", 2.0), ("hp-gauss-3", 0.15), ("hp-cheb-10", 0.3),
                 ("hp-cheb-20", 1.0), ("hp-positive-cheb-20", 2.0), ("sprk-gauss-4", 0.2), ("sprk-gauss-6", 0.3),
                 ("sprk-lobatto-3", 0.15)]
STEPS = 300


@pytest.mark.parametrize(("name", "h"), [*PER_STEP, *[pytest.param(n, h, marks=pytest.mark.slow)
                                                      for n, h in PER_STEP_SLOW]], ids=lambda x: str(x))
def test_per_step_structured_vs_autodiff(benchmark, name, h):
    method = integrators.get(name)
    reference = _autodiff(method)
    problem = _problem(method)
    ref = integrate(reference, problem, STATE0, h, STEPS)  # compiles both
    integrate(method, problem, STATE0, h, STEPS)
    traj, wall, ref_wall = _interleaved(benchmark, method,
                                        lambda: integrate(reference, problem, STATE0, h, STEPS).wall_time_s,
                                        h, STEPS, rounds=5)
    benchmark.extra_info.update({
        "integrator": name, "h": h, "steps": STEPS, "newton": method.newton.jacobian,
        "per_step_us": wall / STEPS * 1e6, "autodiff_per_step_us": ref_wall / STEPS * 1e6,
        "ratio_to_autodiff": wall / ref_wall, "newton_iterations_mean": float(traj.iterations.mean()),
        "autodiff_newton_iterations_mean": float(ref.iterations.mean()),
    })
    # The same discrete map: from one state the two paths differ by round-off, <= 1e-13 (a few ulps times
    # the Newton system's condition; 1e-14..7e-14 measured from 200 states on the orbit at h = 2), and a
    # difference injected at each step grows at most as the map grows a perturbation of the initial state
    # (measured here, up to 1e7 over these 300 steps), so the trajectories differ by <= steps 1e-13 growth.
    delta = 1e-15
    perturbed = integrate(reference, problem, (STATE0[0], STATE0[1] + [0.0, delta]), h, STEPS)
    def deviation(a, b):
        return max(np.max(np.abs(a.q - b.q)), np.max(np.abs(a.p - b.p)))

    assert deviation(traj, ref) <= STEPS * 1e-13 * max(1.0, deviation(perturbed, ref) / delta)
    # and each of these symplectic methods keeps the quadratic invariant q x p: per step to round-off (a
    # few ulps of |q||p| <= 4) and the Newton tolerance's remainder (<= 1e-4 tol with "reuse"), <= 1e-14
    # a step, so <= 3e-12 over 300 steps
    momentum = traj.q[:, 0] * traj.p[:, 1] - traj.q[:, 1] * traj.p[:, 0]
    assert np.max(np.abs(momentum - momentum[0])) <= 1e-11


def _heyoka_kepler(tol):
    """heyoka's adaptive Taylor integrator on q'' = -q / |q|^3 (Biscani & Izzo, MNRAS 497, 2020): a run
    ``t_end -> final position``, compiled (JIT) on construction."""
    hy = pytest.importorskip("heyoka")
    x, y, vx, vy = hy.make_vars("x", "y", "vx", "vy")
    r3 = (x * x + y * y) ** 1.5
    state0 = [*STATE0[0], *STATE0[1]]
    ta = hy.taylor_adaptive([(x, vx), (y, vy), (vx, -x / r3), (vy, -y / r3)], state0, tol=tol)

    def run(t_end):
        ta.time, ta.state[:] = 0.0, state0
        t0 = time.perf_counter()
        ta.propagate_until(t_end)
        return time.perf_counter() - t0, ta.state[:2].copy()

    return run


def _step_costs(method, problem, h, calls=200):
    """Warm cost (us) of each piece of one step from the pericentre, each compiled in a scan of ``calls``
    evaluations: the initial guess, the point Hessians of L, the Newton matrix (Hessians and assembly),
    its factorization, the residual, and one correction's solve."""
    q0, p0 = (jnp.asarray(x) for x in STATE0)
    x0 = method._initial_guess(problem, q0, p0, h)[1:]
    residual, jacobian = method.newton_system(problem, q0, p0, h)
    J = jacobian(x0)
    factored = _factor(J)
    pieces = {
        "guess": lambda e: method._initial_guess(problem, q0 + e, p0, h),
        "hessians": lambda e: point_hessians(problem.lagrangian, *method._points(
            jnp.concatenate([q0[None] + e, x0]), h)),
        "jacobian": lambda e: jacobian(x0 + e),
        "factorization": lambda e: _factor(J + e)[0],
        "residual": lambda e: residual(x0 + e),
        "solve": lambda e: _solve(factored, jnp.ravel(x0) + e),
    }
    costs = {}
    for name, piece in pieces.items():
        def repeated(e, piece=piece):  # each evaluation depends on the last, so none is hoisted
            return jax.lax.scan(lambda c, _: (c + 1e-300 * jnp.ravel(piece(c))[0], None), e, None, length=calls)[0]

        run = jax.jit(repeated)
        jax.block_until_ready(run(0.0))
        walls = []
        for _ in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(run(0.0))
            walls.append(time.perf_counter() - t0)
        costs[name] = min(walls) / calls * 1e6
    return costs


# n and h chosen on a sweep (n = 12..28, 3 to 8 steps per orbit): the cheapest setting with a final
# error below 1e-7 after 1000 orbits, with a 16-step initial guess (0.94x the step time of the default 8
# here; the default stays 8, as 16 costs the spectral Lie VIs 1.3x); heyoka's tolerance likewise the
# loosest that reaches 1e-7.
SPECTRAL_KEPLER = ("spectral-legendre-28", 2 * np.pi / 3, 3000, {"guess_substeps": 16})
HEYOKA_TOL = 1e-13


@pytest.mark.slow
def test_spectral_vi_against_heyoka_over_1000_orbits(benchmark):
    name, h, steps, options = SPECTRAL_KEPLER
    method = integrators.get(name, **options)
    heyoka = _heyoka_kepler(HEYOKA_TOL)
    first = integrate(method, LAGRANGIAN, STATE0, h, steps)
    heyoka_positions = []

    def run_heyoka():
        seconds, position = heyoka(h * steps)
        heyoka_positions.append(position)
        return seconds

    traj, wall, heyoka_wall = _interleaved(benchmark, method, run_heyoka, h, steps, rounds=5)
    exact, _ = kepler.kepler_orbit(np.array([h * steps]), E)
    heyoka_error = float(np.linalg.norm(heyoka_positions[-1] - exact[0]))
    benchmark.extra_info.update({
        "integrator": name, "h": h, "steps": steps, "newton": method.newton.jacobian, **options,
        "wall_time_s": wall, "per_step_us": wall / steps * 1e6, "compile_time_s": first.compile_time_s,
        "final_position_error": _position_error(traj, h), "newton_iterations_mean": float(traj.iterations.mean()),
        "heyoka_tol": HEYOKA_TOL, "heyoka_wall_time_s": heyoka_wall, "heyoka_final_position_error": heyoka_error,
        "ratio_to_heyoka": wall / heyoka_wall, "step_costs_us": _step_costs(method, LAGRANGIAN, h),
    })
    assert _position_error(traj, h) <= 1e-7 and heyoka_error <= 1e-7


@pytest.mark.slow
@pytest.mark.parametrize("name", ["spectral-legendre-25", "spectral-legendre-40", "spectral-cheb-25",
                                  "spectral-cheb-40"])
def test_compile_time_against_stormer_verlet(benchmark, name):
    method, verlet = integrators.get(name), integrators.get("stormer-verlet")
    compiles, verlet_compiles = [], []

    def compile_verlet():
        clear_compiled()
        verlet_compiles.append(integrate(verlet, HAMILTONIAN, STATE0, 0.05, 10).compile_time_s)

    def compile_method():
        clear_compiled()
        traj = integrate(method, LAGRANGIAN, STATE0, 2.0, 10)
        compiles.append(traj.compile_time_s)
        return traj

    traj = benchmark.pedantic(compile_method, setup=compile_verlet, rounds=3)
    benchmark.extra_info.update({"integrator": name, "compile_time_s": min(compiles),
                                 "stormer_verlet_compile_time_s": min(verlet_compiles),
                                 "ratio_to_stormer_verlet": min(compiles) / min(verlet_compiles)})
    energy = 0.5 * np.sum(traj.p**2, axis=1) - 1.0 / np.linalg.norm(traj.q, axis=1)
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 5e-2  # resolves the orbit at h = 2 (test_kepler_bench)
