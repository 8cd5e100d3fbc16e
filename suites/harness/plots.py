"""Study plots (matplotlib, PNG): convergence curves, Liouville densities."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def convergence_plot(study, path) -> None:
    """Error against h (log-log) or nodes (semilog), with the fit and the predicted slope."""
    pts = [p for p in study.points if p["error"] is not None and np.isfinite(p["error"])]
    x = np.array([p["nodes"] if study.vary == "nodes" else p["h"] for p in pts], float)
    y = np.array([p["error"] for p in pts], float)
    used = np.isin(x, study.fit.used_points)
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    label = study.suite.error_metric.replace("_", " ")
    ax.plot(x, y, "o-", color="0.6", label=label)
    ax.plot(x[used], y[used], "o", color="C0", label="points used in the fit")
    fit = study.fit
    if used.any() and np.isfinite(fit.value):
        xs = x[used]
        if study.vary == "nodes":
            line = 10 ** (fit.intercept - fit.value * xs)
            ax.plot(xs, line, "-", color="C0", label=f"fit: {fit.value:.3f} +- {fit.stderr:.3f} decades/node")
            if study.expected:
                ax.plot(xs, line[0] * 10 ** (-study.expected * (xs - xs[0])), "--", color="C3",
                        label=f"predicted 2 log10 rho = {study.expected:.3f}")
        else:
            line = 10**fit.intercept * xs**fit.value
            ax.plot(xs, line, "-", color="C0", label=f"fit: order {fit}")
            if study.expected:
                ax.plot(xs, line[0] * (xs / xs[0]) ** study.expected, "--", color="C3",
                        label=f"expected order {study.expected}")
    ax.set_yscale("log")
    if study.vary == "h":
        ax.set_xscale("log")
    ax.set_xlabel("nodes per step" if study.vary == "nodes" else "h")
    ax.set_ylabel(label)
    ax.set_title(f"{study.suite.name} {study.suite.params}: {study.integrator}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def liouville_plot(study: dict, path) -> None:
    """The Liouville density and the largest Monte Carlo histogram side by side (geomint liouville --plot)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, key, title in zip(axes, ("liouville", "histogram"),
                              ("Liouville: p_0(R Psi^n R x)", f"histogram of {study['rows'][-1]['samples']} samples")):
        ax.imshow(study[key].T, origin="lower", extent=study["extent"], aspect="auto", cmap="viridis")
        ax.set_title(title)
        ax.set_xlabel("q")
    axes[0].set_ylabel("p")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


_MARKERS = {"geomint": "o", "baseline": "s", "peer": "^"}


def work_precision_plot(doc: dict, path, metrics: list[str] | None = None) -> None:
    """Error against warm wall time (left) and force evaluations (right), one row per metric, one curve per
    method (suites/harness/work_precision.py's JSON document); the legend gives each curve's fitted slope in
    its setting with its standard error (order in h, decades per node, or the tolerance exponent)."""
    metrics = metrics or doc["metrics"]
    fig, axes = plt.subplots(len(metrics), 2, figsize=(12, 4.0 * len(metrics)), dpi=100, squeeze=False)
    for row, metric in zip(axes, metrics):
        for i, curve in enumerate(doc["curves"]):
            pts = [p for p in curve["points"] if p["failure"] is None and p["metrics"].get(metric, 0) > 0]
            if not pts:
                continue
            fit = curve["fits"].get(metric, {}).get("setting")
            what = {"h": "order", "nodes": "rate", "rtol": "slope in rtol", "tol": "slope in tol"}[curve["vary"]]
            label = curve["method"] + (f" ({what} {fit['value']:.2f} +- {fit['stderr']:.2f})"
                                       if fit and fit["value"] is not None and fit["stderr"] is not None else "")
            style = {"marker": _MARKERS[curve["kind"]], "color": f"C{i % 10}", "label": label,
                     "linestyle": "-" if curve["kind"] == "geomint" else "--"}
            error = [p["metrics"][metric] for p in pts]
            row[0].plot([p["wall_time_s"] for p in pts], error, **style)
            counted = [(p["evaluations"], e) for p, e in zip(pts, error) if p["evaluations"]]
            if counted:
                row[1].plot(*zip(*counted), **style)
        for ax, cost in zip(row, ("warm wall time (s)", "force evaluations")):
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(cost)
            ax.set_ylabel(metric.replace("_", " "))
            ax.set_title(f"{doc['suite']} to t = {doc['t_end']:.6g}: {metric}", fontsize=9)
            ax.grid(True, which="major", alpha=0.3)
        handles, labels = row[0].get_legend_handles_labels()
        row[1].legend(handles, labels, fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    # above the axes (tight_layout leaves no room for it); the tight bounding box keeps it in the picture
    fig.suptitle(f"{doc['suite']}, {doc['span']}: warm wall time (min of {doc['rounds']} interleaved rounds) and force "
                 "evaluations", fontsize=10, y=1 + 0.3 / fig.get_figheight())
    fig.savefig(Path(path), bbox_inches="tight")
    plt.close(fig)
