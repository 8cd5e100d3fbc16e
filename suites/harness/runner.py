"""Run suites: integrators x settings -> results and logs, convergence studies, replay.

The only place that makes results and logs.  :func:`prepare` resolves a suite, an integrator name and a
setting into a :class:`Run` (the method, its problem, its options); :func:`run_one` integrates it (a
trajectory suite) or iterates its frames (an ensemble suite), computes the metrics and writes the MCAP
log as it goes.  The benchmark matrix times ``Run.integrate`` and evaluates with ``Run.evaluate``, the
same pipeline.

The JSON written by :func:`run_json` and :func:`Study.to_json` is a stable, documented interface (README,
"JSON outputs"):

run:      {"suite", "params", "results": [{"integrator", "options", "h", "steps",
           "metrics": {name: value}, "wall_time_s", "compile_time_s", "error", "log"}]}
converge: {"suite", "params", "integrator", "vary": "h" | "nodes",
           "points": [{"h", "nodes", "error", "wall_time_s"}],
           "fit": {"kind", "value", "r2", "expected", "used_points"}, "predicted_rho"}

A run whose nonlinear solve did not converge keeps its row, with no metrics and the reason in "error".
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

import integrators
import suites
from integrators import ConvergenceError
from integrators.integrate import clear_compiled
from suites import metrics as _metrics
from suites.base import EnsembleSuite, Suite, SuiteSpec
from suites.harness.log_mcap import LogError, RunLog, read_run
from suites.harness.tables import Tabular


@dataclass
class Result(Tabular):
    """One run: its summary metrics, its per-step series (per frame for an ensemble suite) at ``times``, the
    trajectory (trajectory suites), the log; as a table (``to_pandas()``), the per-step series."""

    integrator: str
    options: dict
    h: float
    steps: int
    metrics: dict = field(default_factory=dict)
    per_step: dict = field(default_factory=dict)
    times: np.ndarray | None = None
    wall_time_s: float | None = None
    compile_time_s: float | None = None
    error: str | None = None
    trajectory: integrators.Trajectory | None = None
    log_path: Path | None = None

    def rows(self) -> list[dict]:
        if self.times is None:
            return []
        return [{"t": float(t), **{k: float(v[i]) for k, v in self.per_step.items()}}
                for i, t in enumerate(self.times)]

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


@dataclass(frozen=True)
class Run:
    """One (suite, integrator, setting), resolved: what :func:`run_one` executes."""

    suite: Suite
    name: str
    method: object
    problem: object
    options: dict
    h: float
    n_steps: int

    def integrate(self, **segments) -> integrators.Trajectory:
        """The trajectory of a trajectory suite (``segments``: integrate's segment_steps, on_segment)."""
        return integrators.integrate(self.method, self.problem, self.suite.state0, self.h, self.n_steps, **segments)

    def evaluate(self, traj: integrators.Trajectory) -> tuple[dict, dict]:
        """(per_step, summary) of a trajectory, with the Newton cost."""
        per_step, summary = self.suite.metrics(traj.times, traj.q, traj.p)
        summary["newton_iterations_mean"] = float(traj.iterations.mean())
        summary["newton_iterations_max"] = float(traj.iterations.max())
        return per_step, summary

    def block_metrics(self, times, q, p) -> dict:
        """Per-step metrics of a block of states (invariant errors relative to the initial state)."""
        q0, p0 = self.suite.state0
        per_step, _ = self.suite.metrics(np.concatenate([[0.0], times]), np.concatenate([q0[None], q]),
                                         np.concatenate([p0[None], p]))
        return {k: v[1:] for k, v in per_step.items()}


def prepare(suite: Suite, name: str, h: float | None = None, n_steps: int | None = None,
            options: dict | None = None) -> Run:
    """Resolve the integrator (with the suite's options for it) and its problem; errors before any work."""
    options = suite.options_for(name, options)
    method = integrators.get(name, **options)
    h = suite.h if h is None else float(h)
    n_steps = suite.n_steps if n_steps is None else int(n_steps)
    return Run(suite, name, method, suite.problem_for(method), options, h, n_steps)


def _open_log(run: Run, log_dir, log_every: int, *, q_size: int, p_size: int, invariant_names, pose,
              n_bodies: int = 1, point_clouds=()) -> tuple[RunLog, Path]:
    path = log_path(log_dir, run.suite, run.name, run.h)
    metadata = {"params": run.suite.params, "options": run.options, "h": repr(run.h), "steps": str(run.n_steps),
                "reference": run.suite.reference_provenance}
    plugins = {kind: source for kind, source in (("integrator", integrators.registry.PLUGINS.get(run.name)),
                                                 ("suite", suites.PLUGINS.get(run.suite.name))) if source}
    if plugins:  # what a replay must install
        metadata["plugins"] = plugins
    return RunLog(path, suite=run.suite.name, integrator=run.name, run=metadata, q_size=q_size, p_size=p_size,
                  invariant_names=invariant_names, n_bodies=n_bodies, pose=pose, log_every=log_every,
                  point_clouds=point_clouds), path


def run_one(suite: Suite, name: str, h: float | None = None, n_steps: int | None = None,
            options: dict | None = None, log_dir=None, log_every: int = 1, progress: Callable | None = None) -> Result:
    """Run ``suite`` with the registered integrator ``name``; never raises on non-convergence.

    With ``log_dir`` the run is logged to a new MCAP there as it goes (suites/harness/log_mcap.py).
    ``progress(done, total)`` is called as segments or frames finish.
    """
    run = prepare(suite, name, h, n_steps, options)
    if isinstance(suite, EnsembleSuite):
        return _run_ensemble(run, log_dir, progress)
    return _run_trajectory(run, log_dir, log_every, progress)


def _run_trajectory(run: Run, log_dir, log_every: int, progress) -> Result:
    suite = run.suite
    result = Result(run.name, run.options, run.h, run.n_steps)
    log = contextlib.nullcontext()
    if log_dir is not None:
        q0, p0 = (np.asarray(x) for x in suite.state0)
        names = list(run.block_metrics(np.zeros(0), np.zeros((0, *q0.shape)), np.zeros((0, *p0.shape))))
        n_bodies = suite.pose(q0[None])[0].shape[1] if suite.pose else 1
        log, result.log_path = _open_log(run, log_dir, log_every, q_size=q0.size, p_size=p0.size,
                                         invariant_names=names, pose=suite.pose, n_bodies=n_bodies)

    def on_segment(first, times, q, p):
        if log_dir is not None:
            log.write_steps(np.arange(first, first + len(times)), times, q, p, run.block_metrics(times, q, p))
        if progress:
            progress(first + len(times) - 1, run.n_steps)

    segmented = log_dir is not None or progress is not None
    with log:
        try:
            traj = run.integrate(segment_steps=LOG_SEGMENT_STEPS if segmented else None,
                                 on_segment=on_segment if segmented else None)
        except ConvergenceError as exc:
            result.error = str(exc)
            if log_dir is not None:
                log.finish(f"failed: {exc}")
            return result
        result.per_step, result.metrics = run.evaluate(traj)
        result.times = traj.times
        if log_dir is not None:
            log.finish("ok", {k: _finite_or_none(v) for k, v in result.metrics.items()})
    result.wall_time_s, result.compile_time_s = traj.wall_time_s, traj.compile_time_s
    result.trajectory = traj
    return result


def _run_ensemble(run: Run, log_dir, progress) -> Result:
    """The ensemble's frames, their metrics and the log (one record per frame, and its point clouds)."""
    suite = run.suite
    result = Result(run.name, run.options, run.h, run.n_steps)
    frames = suite.frames(run.method, run.h, run.n_steps)  # checks the setting before any work
    total = suite.n_frames(run.n_steps)
    log = contextlib.nullcontext()
    if log_dir is not None:
        log, result.log_path = _open_log(run, log_dir, 1, q_size=suite.state_sizes[0], p_size=suite.state_sizes[1],
                                         invariant_names=suite.frame_metrics, pose=suite.pose,
                                         point_clouds=suite.point_clouds)
    done, start = [], time.perf_counter()
    # the log closes on any exit (an interrupt marks it so), after every finished frame has been written
    with log:
        try:
            for frame in frames:
                done.append(frame)
                if log_dir is not None:
                    log.write_steps(np.array([frame.step]), np.array([frame.t]), frame.q[None], frame.p[None],
                                    {k: np.array([frame.metrics[k]]) for k in suite.frame_metrics})
                    for key, (xyz, rgb) in frame.points.items():
                        log.write_points(key, frame.t, xyz, rgb, step=frame.step)
                if progress:
                    progress(len(done), total)
        except ConvergenceError as exc:
            result.error = str(exc)
            if log_dir is not None:
                log.finish(f"failed: {exc}")
            return result
        result.wall_time_s = time.perf_counter() - start
        result.metrics = suite.summary(run.method, run.h, run.n_steps, done)
        result.per_step = {k: np.array([f.metrics[k] for f in done]) for k in suite.frame_metrics}
        result.times = np.array([f.t for f in done])
        if log_dir is not None:
            log.finish("ok", {k: _finite_or_none(v) for k, v in result.metrics.items()})
    if log_dir is not None and suite.picture is not None:
        suite.picture(done, result.log_path.with_name(result.log_path.stem + "-picture.png"),
                      f"{suite.name} {suite.params}, {run.name}, h = {run.h:g}")
    return result


def run_suite(suite: Suite, names=None, h=None, n_steps=None, progress: Callable | None = None,
              log_dir=None, log_every: int = 1) -> list[Result]:
    """Every integrator in ``names`` (default: the suite's set) on ``suite``; one log per run.
    ``progress(name, done, total)`` follows each run."""
    results = []
    for name in list(names or suite.integrators):
        step = (lambda done, total, name=name: progress(name, done, total)) if progress else None
        results.append(run_one(suite, name, h, n_steps, log_dir=log_dir, log_every=log_every, progress=step))
    return results


def run_json(suite: Suite, results: list[Result]) -> dict:
    return {"suite": suite.name, "params": suite.params, "results": [r.to_json() for r in results]}


@dataclass
class Results(Tabular):
    """The runs of one suite: indexable like a list of Result; as a table, one row per run (the integrator,
    its setting, wall and compile time, the error if it failed, and the summary metrics)."""

    suite: Suite
    results: list[Result]

    def __getitem__(self, key):
        """The ``key``-th result, or the result of the integrator named ``key``."""
        if isinstance(key, int):
            return self.results[key]
        for result in self.results:
            if result.integrator == key:
                return result
        raise KeyError(f"no run of {key!r}; ran: {', '.join(r.integrator for r in self.results)}")

    def __iter__(self):
        return iter(self.results)

    def __len__(self) -> int:
        return len(self.results)

    def rows(self) -> list[dict]:
        return [{"integrator": r.integrator, "h": r.h, "steps": r.steps, "wall_time_s": r.wall_time_s,
                 "compile_time_s": r.compile_time_s, "error": r.error, **r.metrics} for r in self.results]

    def to_json(self) -> dict:
        return run_json(self.suite, self.results)


def _suite(suite, params: dict | None, **setting) -> Suite:
    """A built suite from a name, a SuiteSpec or a built suite (which takes no params)."""
    if isinstance(suite, str):
        suite = suites.spec(suite)
    if isinstance(suite, SuiteSpec):
        return suite.build(params, **setting)
    if params:
        raise ValueError("`params` are for a suite given by name or spec, not for a built suite.")
    return suite


def run(suite, integrators=None, h=None, steps=None, params=None, log_dir=None, log_every: int = 1) -> Results:
    """The Python API's run (``suites.run``): every integrator on the suite."""
    built = _suite(suite, params)
    names = [integrators] if isinstance(integrators, str) else integrators
    return Results(built, run_suite(built, names, h, steps, log_dir=log_dir, log_every=log_every))


def converge(suite, integrator: str, vary: str = "h", params=None, **study) -> Study:
    """The Python API's convergence study (``suites.converge``): :func:`converge_h` or :func:`converge_nodes`."""
    spec = suites.spec(suite) if isinstance(suite, str) else suite
    if not isinstance(spec, SuiteSpec):
        raise TypeError("`suite` must be a suite name or a SuiteSpec: a study builds the suite at each setting.")
    params = spec.parse_params(params)
    if vary == "h":
        return converge_h(spec, params, integrator, **study)
    if vary == "nodes":
        return converge_nodes(spec, params, integrator, **study)
    raise ValueError(f"`vary` must be 'h' or 'nodes', got {vary!r}.")


@dataclass
class Study(Tabular):
    """A convergence study: error at each point and the fit; as a table, one row per point."""

    suite: Suite
    integrator: str
    vary: str
    points: list  # dicts with h, nodes, error, wall_time_s
    fit: _metrics.Fit
    expected: float | None
    predicted_rho: float | None

    def rows(self) -> list[dict]:
        return [{**p, "error": _finite_or_none(p["error"])} for p in self.points]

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


def converge_h(spec: SuiteSpec, params: dict, name: str, h0: float | None = None, halvings: int = 6,
               progress: Callable | None = None, log_dir=None, log_every: int = 1) -> Study:
    """Fixed method, h = h0 / 2^k for k = 0..halvings over the spec's span, the suite's error metric at its end.

    ``h0`` defaults to the spec's choice for the method's order."""
    if spec.converge_h is None:
        raise ValueError(f"suite {spec.name!r} has no `--vary h` study (its orders are measured on kepler).")
    if halvings < 5:
        raise ValueError(f"`halvings` must be >= 5 for an order fit, got {halvings}.")
    order = integrators.get(name).order
    if h0 is None:
        if order is None:
            raise ValueError(f"{name} has no established order to choose the first h from; pass h0 (--h0).")
        h0 = spec.converge_h.h0(order, **params)
    t_end = spec.converge_h.t_end
    suite = spec.build(params)
    points = []
    for k in range(halvings + 1):
        n_steps = round(t_end / h0) * 2**k
        h = t_end / n_steps
        if progress:
            progress(k, halvings + 1, f"h = {h:.4g}")
        err, wall = _final_error(suite, name, h, n_steps, log_dir, log_every)
        points.append({"h": h, "nodes": None, "error": err, "wall_time_s": wall})
    fit = _metrics.fit_order([p["h"] for p in points], [p["error"] for p in points])
    return Study(suite, name, "h", points, fit, order, None)


def converge_nodes(spec: SuiteSpec, params: dict, family: str, counts=None, progress: Callable | None = None,
                   h: float | None = None, n_steps: int | None = None, log_dir=None, log_every: int = 1) -> Study:
    """Fixed h and steps (default: the spec's nodes study), every node count n in ``counts`` of a spectral family."""
    fam = integrators.FAMILIES.get(family)
    if fam is None or not fam.varies_nodes:
        spectral = sorted(f for f, v in integrators.FAMILIES.items() if v.varies_nodes)
        raise ValueError(f"`--vary nodes` needs a spectral family, one of {spectral}; got {family!r}.")
    setting = spec.converge_nodes
    h = setting.h if h is None else h
    n_steps = setting.n_steps if n_steps is None else n_steps
    counts = list(range(setting.nodes[0], setting.nodes[1] + 1) if counts is None else counts)
    suite = spec.build(params) if h is None else spec.build(params, h=h)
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
    logged_by: str  # the geomint version and commit that wrote the log


def replay_log(path) -> Replay:
    """Run a logged run again from its metadata and compare with its exact-state channel, bit for bit.

    An interrupted or failed run is re-run up to its last logged step.
    """
    record = read_run(path)
    meta = record.metadata
    try:
        spec = suites.spec(meta["suite"])
        suite = spec.build(json.loads(meta["params"]))
        h, steps, options = float(meta["h"]), int(meta["steps"]), json.loads(meta["options"])
        name = meta["integrator"]
        integrators.get(name)
    except (KeyError, ValueError) as exc:
        message = exc.args[0] if exc.args else repr(exc)
        if "plugins" in meta:
            plugins = json.loads(meta["plugins"])
            needed = "; ".join(f"{kind} from {source}" for kind, source in plugins.items())
            raise LogError(f"{path}: the run used plug-ins ({needed}); install them to replay it ({message})") from None
        raise LogError(f"{path}: geomint.run metadata incomplete or unknown ({message})") from None
    if isinstance(suite, EnsembleSuite):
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
    logged_by = f"geomint {meta.get('geomint_version', '?')} at commit {meta.get('git_commit') or '?'}"
    return Replay(Path(path), len(record.steps), diff, identical, logged_by)
