"""Work-precision over many Kepler orbits: geomint's fastest methods against scipy's DOP853.

``geomint work-precision [--orbits 1000] [--json PATH]`` runs every case
below on Kepler e = 0.6 for ``orbits`` periods (T = 2 pi orbits), warm
(compilation excluded, the best of ``repeats`` runs), and reports the final
position error against the exact orbit and the wall time.  DOP853 runs twice
per tolerance: through the package's wrapper (a jitted JAX right-hand side,
~20 us per call from scipy) and with a hand-written numpy right-hand side,
the fastest way a scipy user would write it.

The ratio "at equal accuracy" for a DOP853 run is its wall time divided by
that of the fastest geomint run whose final error is no larger.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

import integrators
from suites import kepler

E = 0.6

# (integrator, steps per orbit): from the resolving step sizes of each method.
GEOMINT_CASES = (
    ("kahan-li-8", 160),
    ("kahan-li-8", 220),
    ("kahan-li-8", 320),
    ("yoshida-6", 1250),
    ("sprk-gauss-6", 63),
    ("spectral-legendre-44", 3),
)
# 3e-14 is just above scipy's floor of 100 eps for rtol.
DOP853_RTOLS = (1e-10, 1e-13, 3e-14)


@dataclass
class Row:
    method: str
    setting: str
    final_error: float
    wall_time_s: float
    ratio: float | None = None  # for DOP853 rows: wall / wall of the fastest geomint run at least as accurate


def _numpy_rhs(t, z):
    q = z[:2]
    r3 = (q[0] * q[0] + q[1] * q[1]) ** 1.5
    return np.array([z[2], z[3], -q[0] / r3, -q[1] / r3])


def _exact_final(t_end):
    q, _ = kepler.kepler_orbit(np.array([t_end]), E)
    return q[0]


def run_geomint(name: str, steps_per_orbit: int, orbits: int, repeats: int = 3) -> Row:
    t_end = 2 * np.pi * orbits
    n = steps_per_orbit * orbits
    method = integrators.get(name)
    suite = kepler.make(E)
    problem = suite.problem_for(method)
    best, traj = np.inf, None
    for _ in range(repeats + 1):  # the first call compiles
        traj = integrators.integrate(method, problem, suite.state0, t_end / n, n)
        best = min(best, traj.wall_time_s) if traj.compile_time_s == 0.0 else best
    err = float(np.linalg.norm(traj.q[-1] - _exact_final(t_end)))
    return Row(name, f"h = 2pi/{steps_per_orbit}", err, best)


def run_dop853(rtol: float, orbits: int, numpy_rhs: bool) -> Row:
    t_end = 2 * np.pi * orbits
    atol = rtol * 1e-2
    if numpy_rhs:
        z0 = np.concatenate(kepler.initial_state(E))
        t0 = time.perf_counter()
        sol = solve_ivp(_numpy_rhs, (0.0, t_end), z0, method="DOP853", rtol=rtol, atol=atol, t_eval=[t_end])
        wall = time.perf_counter() - t0
        q = sol.y[:2, -1]
        label = "dop853 (numpy rhs)"
    else:
        suite = kepler.make(E)
        traj = integrators.integrate(integrators.get("dop853", rtol=rtol, atol=atol), suite.problems[1],
                                     suite.state0, t_end, 1)
        wall, q = traj.wall_time_s, traj.q[-1]
        label = "dop853 (jax rhs)"
    return Row(label, f"rtol = {rtol:g}", float(np.linalg.norm(q - _exact_final(t_end))), wall)


def work_precision(orbits: int = 1000, progress=None) -> list[Row]:
    if orbits < 1:
        raise ValueError(f"`orbits` must be >= 1, got {orbits}.")
    jobs = [(f"{n}, 2pi/{s}", lambda n=n, s=s: run_geomint(n, s, orbits)) for n, s in GEOMINT_CASES]
    jobs += [(f"dop853 rtol {r:g}" + (" numpy rhs" if np_ else ""), lambda r=r, np_=np_: run_dop853(r, orbits, np_))
             for r in DOP853_RTOLS for np_ in (False, True)]
    rows = []
    for i, (label, job) in enumerate(jobs):
        if progress:
            progress(i, len(jobs), label)
        rows.append(job())
    ours = [r for r in rows if not r.method.startswith("dop853")]
    for row in rows:
        if row.method.startswith("dop853"):
            good_enough = [r.wall_time_s for r in ours if r.final_error <= row.final_error]
            row.ratio = row.wall_time_s / min(good_enough) if good_enough else None
    return rows
