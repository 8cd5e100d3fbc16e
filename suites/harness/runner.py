"""Run suites: integrators x settings -> results, and convergence studies.

The JSON written by :func:`run_json` and :func:`converge_json` is a stable,
documented interface (README, "JSON outputs"):

run:      {"suite", "params", "results": [{"integrator", "options", "h", "steps",
           "metrics": {name: value}, "wall_time_s", "compile_time_s", "error", "log"}]}
converge: {"suite", "params", "integrator", "vary": "h" | "nodes",
           "points": [{"h", "nodes", "error", "wall_time_s"}],
           "fit": {"kind", "value", "r2", "expected", "used_points"}, "predicted_rho"}

A run that raised (a Newton solve that did not converge) keeps its row, with
the metrics it could not compute as null and the reason in "error".
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

import integrators
from integrators import ConvergenceError
from integrators.integrate import clear_compiled
from suites import metrics as _metrics
from suites.base import Suite
from suites.log_mcap import RunLog


@dataclass
class Result:
    integrator: str
    options: dict
    h: float
    steps: int
    metrics: dict = field(default_factory=dict)
    per_step: dict = field(default_factory=dict)
    wall_time_s: float | None = None
    compile_time_s: float | None = None
    error: str | None = None
    trajectory: integrators.Trajectory | None = None
    log_path: Path | None = None

    def to_json(self) -> dict:
        return {
            "integrator": self.integrator, "options": self.options, "h": self.h, "steps": self.steps,
            "metrics": {k: _finite_or_none(v) for k, v in self.metrics.items()},
            "wall_time_s": self.wall_time_s, "compile_time_s": self.compile_time_s, "error": self.error,
            "log": None if self.log_path is None else str(self.log_path),
        }


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


# Long logged runs integrate in segments of this many steps, each logged as it finishes.
LOG_SEGMENT_STEPS = 10_000


def log_path(log_dir, suite: Suite, name: str, h: float) -> Path:
    """logs/<suite>-<integrator>-h<h>-<UTC time>.mcap, never overwriting an existing file."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
    base = Path(log_dir) / f"{suite.name}-{name}-h{h:g}-{stamp}"
    path, i = Path(f"{base}.mcap"), 1  # not with_suffix: "h0.1" has a dot
    while path.exists():
        path, i = Path(f"{base}-{i}.mcap"), i + 1
    return path


def _block_metrics(suite: Suite, times, q, p) -> dict:
    """Per-step metrics of a block of states (invariant errors relative to the initial state)."""
    q0, p0 = suite.state0
    per_step, _ = suite.metrics(np.concatenate([[0.0], times]), np.concatenate([q0[None], q]),
                                np.concatenate([p0[None], p]))
    return {k: v[1:] for k, v in per_step.items()}


def run_one(suite: Suite, name: str, h: float | None = None, n_steps: int | None = None,
            options: dict | None = None, log_dir=None, log_every: int = 1) -> Result:
    """Integrate ``suite`` with the registered integrator ``name``; never raises on non-convergence.

    With ``log_dir`` the run is logged to a new MCAP there as it goes (see suites/log_mcap.py).
    """
    if suite.run is not None:
        return suite.run(suite, name, h, n_steps, options, log_dir, log_every)
    options = suite.options_for(name, options)
    h = suite.h if h is None else h
    n_steps = suite.n_steps if n_steps is None else n_steps
    method = integrators.get(name, **options)
    result = Result(name, options, float(h), int(n_steps))
    problem = suite.problem_for(method)
    if log_dir is None:
        log = contextlib.nullcontext()
    else:
        q0, p0 = (np.asarray(x) for x in suite.state0)
        names = list(_block_metrics(suite, np.zeros(0), np.zeros((0, *q0.shape)), np.zeros((0, *p0.shape))))
        result.log_path = log_path(log_dir, suite, name, h)
        run = {"params": suite.params, "options": options, "h": repr(float(h)), "steps": str(n_steps),
               "reference": suite.reference_provenance}
        n_bodies = suite.pose(q0[None])[0].shape[1] if suite.pose else 1
        log = RunLog(result.log_path, suite=suite.name, integrator=name, run=run, q_size=q0.size, p_size=p0.size,
                     invariant_names=names, n_bodies=n_bodies, pose=suite.pose, log_every=log_every)

    def on_segment(first, times, q, p):
        log.write_steps(np.arange(first, first + len(times)), times, q, p, _block_metrics(suite, times, q, p))

    with log:
        try:
            traj = integrators.integrate(method, problem, suite.state0, h, n_steps,
                                         segment_steps=LOG_SEGMENT_STEPS if log_dir else None,
                                         on_segment=on_segment if log_dir else None)
        except ConvergenceError as exc:
            result.error = str(exc)
            if log_dir:
                log.finish(f"failed: {exc}")
            return result
        per_step, summary = suite.metrics(traj.times, traj.q, traj.p)
        summary["newton_iterations_mean"] = float(traj.iterations.mean())
        summary["newton_iterations_max"] = float(traj.iterations.max())
        if log_dir:
            log.finish("ok", {k: _finite_or_none(v) for k, v in summary.items()})
    result.metrics, result.per_step = summary, per_step
    result.wall_time_s, result.compile_time_s = traj.wall_time_s, traj.compile_time_s
    result.trajectory = traj
    return result


def run_suite(suite: Suite, names=None, h=None, n_steps=None, progress: Callable | None = None,
              log_dir=None, log_every: int = 1) -> list[Result]:
    """Every integrator in ``names`` (default: the suite's set) on ``suite``; one log per run."""
    names = list(names or suite.integrators)
    results = []
    for i, name in enumerate(names):
        if progress:
            progress(i, len(names), name)
        results.append(run_one(suite, name, h, n_steps, log_dir=log_dir, log_every=log_every))
    return results


def run_json(suite: Suite, results: list[Result]) -> dict:
    return {"suite": suite.name, "params": suite.params, "results": [r.to_json() for r in results]}


@dataclass
class Study:
    """A convergence study: error at each point and the fit."""

    suite: Suite
    integrator: str
    vary: str
    points: list  # dicts with h, nodes, error, wall_time_s
    fit: _metrics.Fit
    expected: float | None
    predicted_rho: float | None

    def to_json(self) -> dict:
        return {
            "suite": self.suite.name, "params": self.suite.params, "integrator": self.integrator,
            "vary": self.vary,
            "points": [{**p, "error": _finite_or_none(p["error"])} for p in self.points],
            "fit": self.fit.to_json(self.expected), "predicted_rho": self.predicted_rho,
        }


def _final_error(suite: Suite, name: str, h: float, n_steps: int, log_dir=None, log_every=1):
    result = run_one(suite, name, h, n_steps, log_dir=log_dir, log_every=log_every)
    if result.error:
        return float("nan"), None
    return result.metrics[suite.error_metric], result.wall_time_s


def converge_h(make_suite: Callable, params: dict, name: str, t_end: float, h0: float, halvings: int,
               progress: Callable | None = None, log_dir=None, log_every: int = 1) -> Study:
    """Fixed method, h = h0 / 2^k for k = 0..halvings, the suite's error metric at ``t_end``."""
    if halvings < 5:
        raise ValueError(f"`halvings` must be >= 5 for an order fit, got {halvings}.")
    suite = make_suite(**params)
    points = []
    for k in range(halvings + 1):
        n_steps = round(t_end / h0) * 2**k
        h = t_end / n_steps
        if progress:
            progress(k, halvings + 1, f"h = {h:.4g}")
        err, wall = _final_error(suite, name, h, n_steps, log_dir, log_every)
        points.append({"h": h, "nodes": None, "error": err, "wall_time_s": wall})
    fit = _metrics.fit_order([p["h"] for p in points], [p["error"] for p in points])
    return Study(suite, name, "h", points, fit, integrators.get(name).order, None)


def converge_nodes(make_suite: Callable, params: dict, family: str, counts, progress: Callable | None = None,
                   h: float | None = None, n_steps: int | None = None, log_dir=None, log_every: int = 1) -> Study:
    """Fixed h and steps (the suite's), every node count n in ``counts`` of a spectral family."""
    fam = integrators.FAMILIES.get(family)
    if fam is None or not fam.varies_nodes:
        spectral = sorted(f for f, v in integrators.FAMILIES.items() if v.varies_nodes)
        raise ValueError(f"`--vary nodes` needs a spectral family, one of {spectral}; got {family!r}.")
    suite = make_suite(**params) if h is None else make_suite(**params, h=h)
    points = []
    for i, n in enumerate(counts):
        if progress:
            progress(i, len(counts), f"n = {n}")
        err, wall = _final_error(suite, f"{family}-{n}", suite.h, suite.n_steps if n_steps is None else n_steps,
                                 log_dir, log_every)
        clear_compiled()  # each node count is compiled once and never reused
        points.append({"h": suite.h, "nodes": int(n), "error": err, "wall_time_s": wall})
    fit = _metrics.fit_rate([p["nodes"] for p in points], [p["error"] for p in points])
    rho = suite.info.get("rho")
    expected = 2 * np.log10(rho) if rho else None
    return Study(suite, family, "nodes", points, fit, expected, rho)


@dataclass
class Replay:
    path: Path
    steps_compared: int
    max_abs_difference: float
    identical: bool


def replay_log(path, suites_by_name: dict) -> Replay:
    """Run a logged run again from its metadata and compare with its exact-state channel, bit for bit.

    An interrupted or failed run is re-run up to its last logged step.
    """
    from suites.log_mcap import LogError, read_run

    record = read_run(path)
    meta = record.metadata
    try:
        module = suites_by_name[meta["suite"]]
        suite = module.make(**json.loads(meta["params"]))
        h, steps, options = float(meta["h"]), int(meta["steps"]), json.loads(meta["options"])
        name = meta["integrator"]
    except (KeyError, ValueError) as exc:
        raise LogError(f"{path}: geomint.run metadata incomplete or unknown ({exc})") from None
    if suite.run is not None:
        raise LogError(f"{path}: this {meta['suite']} log holds an ensemble's density frames, not one trajectory; "
                       f"run it again with `geomint run {meta['suite']}` and the logged params")
    if len(record.steps) == 0:
        raise LogError(f"{path}: the log holds no states to compare")
    last = int(record.steps.max())
    result = run_one(suite, name, h, max(last, 1) if meta.get("status") != "ok" else steps, options)
    if result.error:
        raise LogError(f"{path}: the replayed run failed: {result.error}")
    k = len(record.steps)  # the log holds flattened configurations and momenta
    q_new = result.trajectory.q[record.steps].reshape(k, -1)
    p_new = result.trajectory.p[record.steps].reshape(k, -1)
    diff = max(float(np.max(np.abs(q_new - record.q))), float(np.max(np.abs(p_new - record.p))))
    identical = np.array_equal(q_new, record.q) and np.array_equal(p_new, record.p)
    return Replay(Path(path), len(record.steps), diff, identical)
