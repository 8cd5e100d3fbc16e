"""Invariant errors, fitted orders and geometric rates, long-time drift.

Fitting rules (stated once here, used by the CLI and the tests):

- **Order** (``fit_order``): least-squares slope of log10 E against log10 h.
  Used points: E < ``ceiling`` (default 1e-2, so the error is small against
  the O(1) solution: the asymptotic regime) and E > ``floor`` (default
  1e-11, the round-off plateau of float64 over thousands of steps), and
  strictly below the error of the next coarser h (a point that did not
  improve on its neighbour sits on the plateau).
- **Rate** (``fit_rate``): least-squares slope of log10 E against n, in
  decades per node.  With E(n) in order of n, n_lo is the first n after the
  last n with E >= ``ceiling`` (default 0.1: pre-asymptotic), n_hi the first
  n > n_lo with E < ``floor`` (default 1e-8: well above the round-off floor
  so that the plateau never enters); used points n_lo <= n < n_hi.
- **Standard error**: every fit reports the standard error of its slope
  (``scipy.stats.linregress``: the residuals' spread over the spread of
  the abscissae, n - 2 degrees of freedom; nan with fewer than 3 points).
- **Drift** (``drift_ratio``): split the run into ``intervals`` equal
  pieces, take the max |error| in each, fit a line through those maxima
  against the interval index i = 1..m; the ratio slope * m / mean(maxima)
  is ~0 for a bounded error and ~2 for one that grows linearly (maxima
  proportional to i: slope * m / mean = m / ((m + 1) / 2) -> 2).  Below 0.5
  is classed bounded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Fit", "drift_class", "drift_ratio", "fit_order", "fit_rate", "invariant_errors", "linear_fit"]


@dataclass(frozen=True)
class Fit:
    kind: str  # "order" | "rate"
    value: float  # slope (order) or decades of error per node (rate); nan if too few points
    r2: float
    used_points: list  # the h or n values the fit used
    intercept: float = float("nan")  # of log10 E against log10 h (order) or n (rate)
    stderr: float = float("nan")  # standard error of the slope (module docstring)

    def to_json(self, expected=None) -> dict:
        return {"kind": self.kind, "value": self.value, "stderr": self.stderr, "r2": self.r2, "expected": expected,
                "used_points": list(self.used_points)}

    def __str__(self) -> str:
        return f"{self.value:.2f} +- {self.stderr:.2f}"


def invariant_errors(invariants, q, p, relative=()) -> dict:
    """Per-step |I(q_k, p_k) - I(q_0, p_0)| for each named invariant (a norm for vector
    invariants), divided by |I_0| if in ``relative``."""
    import jax

    out = {}
    for name, fn in invariants:
        values = np.asarray(jax.vmap(fn)(q, p))
        diff = (values - values[0]).reshape(len(values), -1)  # vector invariants: norm of the change
        err = np.linalg.norm(diff, axis=1)
        if name in relative:
            err = err / np.linalg.norm(values[0])
        out[f"{name}_error"] = err
    return out


def linear_fit(x, y) -> tuple[float, float, float, float]:
    """Least squares y = slope x + intercept: (slope, intercept, R^2, standard error of the slope)."""
    from scipy.stats import linregress

    x, y = np.asarray(x, float), np.asarray(y, float)
    fit = linregress(x, y)
    total = np.sum((y - y.mean()) ** 2)
    r2 = fit.rvalue**2 if total > 0 else 1.0
    stderr = fit.stderr if len(x) > 2 else float("nan")
    return float(fit.slope), float(fit.intercept), float(r2), float(stderr)


def fit_order(hs, errors, ceiling=1e-2, floor=1e-11, min_points=3) -> Fit:
    """Empirical order from errors at step sizes ``hs`` (any order of hs)."""
    hs, errors = np.asarray(hs, float), np.asarray(errors, float)
    order = np.argsort(-hs)
    hs, errors = hs[order], errors[order]
    keep = (errors < ceiling) & (errors > floor) & np.isfinite(errors)
    keep[1:] &= errors[1:] < errors[:-1]
    if keep.sum() < min_points:
        return Fit("order", float("nan"), float("nan"), hs[keep].tolist())
    slope, intercept, r2, stderr = linear_fit(np.log10(hs[keep]), np.log10(errors[keep]))
    return Fit("order", slope, r2, hs[keep].tolist(), intercept, stderr)


def fit_rate(ns, errors, ceiling=1e-1, floor=1e-8, min_points=3) -> Fit:
    """Geometric rate s in E ~ 10^(a - s n), decades per node."""
    ns, errors = np.asarray(ns, float), np.asarray(errors, float)
    order = np.argsort(ns)
    ns, errors = ns[order], errors[order]
    big = np.nonzero(~(errors < ceiling))[0]  # also catches nan
    lo = big[-1] + 1 if big.size else 0
    small = np.nonzero(errors[lo:] < floor)[0]
    hi = lo + small[0] if small.size else len(ns)
    used = slice(lo, hi)
    if hi - lo < min_points:
        return Fit("rate", float("nan"), float("nan"), ns[used].tolist())
    slope, intercept, r2, stderr = linear_fit(ns[used], np.log10(errors[used]))
    return Fit("rate", -slope, r2, [int(n) for n in ns[used]], intercept, stderr)


def drift_ratio(errors, intervals: int = 10) -> float:
    """slope * m / mean of the per-interval maxima of |errors| (see module docstring)."""
    chunks = np.array_split(np.abs(np.asarray(errors, float)), intervals)
    maxima = np.array([c.max() for c in chunks])
    slope = np.polyfit(np.arange(1, intervals + 1), maxima, 1)[0]
    return float(slope * intervals / maxima.mean())


def drift_class(errors, intervals: int = 10) -> str:
    return "bounded" if drift_ratio(errors, intervals) < 0.5 else "linear"
