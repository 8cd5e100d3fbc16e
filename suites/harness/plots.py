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
