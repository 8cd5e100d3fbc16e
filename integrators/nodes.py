"""Quadrature nodes and weights, and barycentric Lagrange interpolation.

Everything here runs once, at method construction, in numpy float64; the
integrators turn the results into constant JAX arrays.  All rules live on
[-1, 1]; :func:`to_unit_interval` maps a rule to [0, 1].

- Gauss-Legendre: roots of P_n, weights 2 / ((1 - x^2) P_n'(x)^2)
  (Abramowitz & Stegun 25.4.29).
- Gauss-Lobatto-Legendre: +-1 and the roots of P'_{n-1}, weights
  2 / (n (n - 1) P_{n-1}(x)^2) (A&S 25.4.32).
- Chebyshev-Gauss-Lobatto: x_j = cos(pi j / (n - 1)) with Clenshaw-Curtis
  weights (Trefethen, "Spectral Methods in MATLAB", ch. 12, clencurt).

Roots are found by Newton's method on the three-term recurrence from the
classical Chebyshev-type initial guesses, which converges to round-off for
any n (Trefethen, lglnodes; Hale & Townsend 2013 for the analysis).

Interpolation uses the barycentric formula of the second kind and the
differentiation matrix D_ij = (w_j / w_i) / (x_i - x_j), D_ii = -sum_j D_ij
(Berrut & Trefethen, "Barycentric Lagrange interpolation", SIAM Rev. 46,
2004, eqs. (4.2), (9.4), (9.5)).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "barycentric_weights",
    "chebyshev_lobatto",
    "differentiation_matrix",
    "gauss_legendre",
    "gauss_lobatto",
    "interpolation_matrix",
    "legendre_values",
    "quadrature_rule",
    "to_unit_interval",
]

_NEWTON_MAX = 100


def _check_count(n: int, least: int) -> int:
    if int(n) != n or n < least:
        raise ValueError(f"`n` must be an integer >= {least}, got {n!r}.")
    return int(n)


def legendre_values(m: int, x) -> tuple[np.ndarray, np.ndarray]:
    """P_m(x) and P_m'(x) by the recurrence (k+1) P_{k+1} = (2k+1) x P_k - k P_{k-1}.

    The derivative uses (1 - x^2) P_m' = m (P_{m-1} - x P_m); at x = +-1 it is
    replaced by its limit P_m'(+-1) = (+-1)^(m-1) m (m+1) / 2.
    """
    x = np.asarray(x, dtype=np.float64)
    p_prev, p = np.ones_like(x), x.copy()
    if m == 0:
        return np.ones_like(x), np.zeros_like(x)
    for k in range(1, m):
        p_prev, p = p, ((2 * k + 1) * x * p - k * p_prev) / (k + 1)
    one_minus_x2 = 1.0 - x * x
    at_end = np.isclose(one_minus_x2, 0.0, atol=1e-300)
    safe = np.where(at_end, 1.0, one_minus_x2)
    dp = np.where(at_end, np.sign(x) ** (m - 1) * m * (m + 1) / 2.0, m * (p_prev - x * p) / safe)
    return p, dp


def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss-Legendre rule on [-1, 1] (exact for degree 2n - 1), ascending nodes."""
    n = _check_count(n, 1)
    i = np.arange(1, n + 1)
    x = np.cos(np.pi * (4 * i - 1) / (4 * n + 2))
    for _ in range(_NEWTON_MAX):
        p, dp = legendre_values(n, x)
        dx = p / dp
        x = x - dx
        if np.max(np.abs(dx)) < 1e-16:
            break
    _, dp = legendre_values(n, x)
    w = 2.0 / ((1.0 - x * x) * dp * dp)
    order = np.argsort(x)
    return x[order], w[order]


def gauss_lobatto(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss-Lobatto-Legendre rule on [-1, 1] (exact for degree 2n - 3), ascending."""
    n = _check_count(n, 2)
    m = n - 1
    x = -np.cos(np.pi * np.arange(n) / m)
    inner = x[1:-1]
    for _ in range(_NEWTON_MAX):
        p, dp = legendre_values(m, inner)
        # Newton on P_m': P_m'' = (2 x P_m' - m (m+1) P_m) / (1 - x^2).
        d2p = (2 * inner * dp - m * (m + 1) * p) / (1.0 - inner * inner)
        dx = dp / d2p
        inner = inner - dx
        if dx.size == 0 or np.max(np.abs(dx)) < 1e-16:
            break
    x = np.concatenate(([-1.0], np.sort(inner), [1.0]))
    p, _ = legendre_values(m, x)
    w = 2.0 / (n * m * p * p)
    return x, w


def chebyshev_lobatto(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n Chebyshev-Gauss-Lobatto points with Clenshaw-Curtis weights, ascending.

    Clenshaw-Curtis is exact for polynomials of degree n - 1 (n - 1 + 1 for
    odd n - 1 by symmetry).
    """
    n = _check_count(n, 2)
    N = n - 1
    theta = np.pi * np.arange(n) / N
    x = -np.cos(theta)
    w = np.zeros(n)
    v = np.ones(N - 1)
    interior = theta[1:-1]
    if N % 2 == 0:
        w[0] = w[N] = 1.0 / (N * N - 1)
        for k in range(1, N // 2):
            v -= 2.0 * np.cos(2 * k * interior) / (4 * k * k - 1)
        v -= np.cos(N * interior) / (N * N - 1)
    else:
        w[0] = w[N] = 1.0 / (N * N)
        for k in range(1, (N - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * interior) / (4 * k * k - 1)
    w[1:-1] = 2.0 * v / N
    return x, w


_RULES = {"gauss": gauss_legendre, "lobatto": gauss_lobatto, "cheb": chebyshev_lobatto}


def quadrature_rule(family: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights on [-1, 1] of a named family: 'gauss', 'lobatto' or 'cheb'."""
    try:
        rule = _RULES[family]
    except KeyError:
        raise ValueError(f"`family` must be one of {sorted(_RULES)}, got {family!r}.") from None
    return rule(n)


def quadrature_order(family: str, n: int) -> int:
    """Order (exact polynomial degree + 1) of the n-point rule of ``family``."""
    if family == "gauss":
        return 2 * n
    if family == "lobatto":
        return 2 * n - 2
    if family == "cheb":
        N = n - 1  # Clenshaw-Curtis: exact for degree N, and N + 1 when N is even
        return N + 1 + (N % 2 == 0)
    raise ValueError(f"`family` must be one of {sorted(_RULES)}, got {family!r}.")


def to_unit_interval(x, w) -> tuple[np.ndarray, np.ndarray]:
    """Map a rule from [-1, 1] to [0, 1]."""
    return (np.asarray(x) + 1.0) / 2.0, np.asarray(w) / 2.0


def barycentric_weights(x) -> np.ndarray:
    """w_j = 1 / prod_{k != j} (x_j - x_k), scaled to max |w_j| = 1.

    Each product is taken over the differences scaled by 4 / (b - a) (the
    capacity of the interval) so that it neither overflows nor underflows for
    hundreds of nodes.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size == 1:
        return np.ones(1)
    scale = 4.0 / (x.max() - x.min())
    diff = (x[:, None] - x[None, :]) * scale
    np.fill_diagonal(diff, 1.0)
    w = 1.0 / np.prod(diff, axis=1)
    return w / np.max(np.abs(w))


def interpolation_matrix(x_nodes, x_eval) -> np.ndarray:
    """Matrix E with E[i, j] = l_j(x_eval[i]), the Lagrange basis of x_nodes.

    Barycentric formula of the second kind; a point that coincides with a
    node gets the exact unit row.
    """
    x_nodes = np.asarray(x_nodes, dtype=np.float64)
    x_eval = np.atleast_1d(np.asarray(x_eval, dtype=np.float64))
    w = barycentric_weights(x_nodes)
    diff = x_eval[:, None] - x_nodes[None, :]
    exact = diff == 0.0
    safe = np.where(exact, 1.0, diff)
    terms = w / safe
    with np.errstate(divide="ignore", invalid="ignore"):  # rows at a node are replaced below
        E = terms / terms.sum(axis=1, keepdims=True)
    hit = exact.any(axis=1)
    E[hit] = exact[hit].astype(np.float64)
    return E


def differentiation_matrix(x_nodes) -> np.ndarray:
    """D with (D f)_i = p'(x_i), p the interpolant of f at x_nodes."""
    x = np.asarray(x_nodes, dtype=np.float64)
    w = barycentric_weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (w[None, :] / w[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    # Negative-sum trick: rows of D annihilate constants exactly (Berrut & Trefethen, 9.5).
    np.fill_diagonal(D, -D.sum(axis=1))
    return D
