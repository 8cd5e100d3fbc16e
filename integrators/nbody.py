"""Gravitational N-body building blocks for Wisdom-Holman-type splittings: the exact Kepler drift and the
canonical coordinates that split the Hamiltonian into Kepler motion plus small interactions.

Kepler drift
------------
:func:`kepler_drift` is the exact flow over a time dt of x'' = -mu x / |x|^3 from any state (elliptic,
parabolic, hyperbolic), by universal variables (Danby, "Fundamentals of Celestial Mechanics", 2nd ed.,
Section 6.9; Stiefel & Scheifele 1971).  With r0 = |x0|, eta0 = x0 . v0, beta = 2 mu / r0 - |v0|^2 and
zeta0 = mu - beta r0, the universal anomaly X solves

    f(X) = r0 X + eta0 G2(X) + zeta0 G3(X) - dt = 0,   f'(X) = r(X) = r0 + eta0 G1 + zeta0 G2 > 0,

with the Stiefel functions G_k(X) = X^k c_k(beta X^2) and the Stumpff functions c_k (:func:`stumpff`).
f is increasing (f' = r > 0) and convex-or-concave in one piece per sign of f'', so the Laguerre-Conway
iteration (Conway 1986, Celest. Mech. 39, 199: n = 5) converges from any start; it runs in a
``lax.while_loop`` until the correction is at round-off (cap ``_MAX_ITER``).  The state then follows from
the Gauss f and g functions written as increments, which keeps the round-off relative to the change:

    x = x0 + (-mu G2 / r0) x0 + (dt - mu G3) v0,   v = v0 + (-mu G1 / (r0 r)) x0 + (-mu G2 / r) v0.

Coordinates
-----------
Jacobi coordinates (Wisdom & Holman 1991): body i >= 1 relative to the barycentre of bodies 0..i-1, index
0 the barycentre of all; momenta P' = A^-T p for positions Q' = A q, so the map is canonical.  With
eta_i = m_0 + ... + m_i and Jacobi masses m'_i = m_i eta_{i-1} / eta_i,

    H = |P'_0|^2 / (2 eta_N) + sum_{i>=1} [|P'_i|^2 / (2 m'_i) - m_i eta_{i-1} / |Q'_i|] + H_int(Q'),
    H_int = sum_{i>=2} m_i eta_{i-1} / |Q'_i| - sum_{i<j, (i,j) != (0,1)} m_i m_j / |q_i - q_j|

(G = 1): planet i moves on a Kepler orbit with mu_i = eta_i, and H_int is O(eps) against the Kepler part,
eps the planet/Sun mass ratio.  The Sun-planet-1 pair is left out of both sums because its two terms
are equal (|Q'_1| = |q_1 - q_0|): computing and subtracting them would put round-off of the size of the
Sun's force into the small interaction.

Democratic heliocentric coordinates (Duncan, Levison & Lee 1998): Q_i = q_i - q_0 (i >= 1), Q_0 the
barycentre; barycentric momenta P_i = p_i - m_i P_0 / M, P_0 the total momentum.  Then

    H = |P_0|^2 / (2 M) + sum_{i>=1} [|P_i|^2 / (2 m_i) - m_0 m_i / |Q_i|]      (Kepler, mu = m_0)
        - sum_{1<=i<j} m_i m_j / |Q_i - Q_j|                                        (interaction)
        + |sum_{i>=1} P_i|^2 / (2 m_0)                                              (jump).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from math import factorial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = ["Coordinates", "democratic_heliocentric", "drift_bodies", "interaction_gradient", "jacobi", "kepler_drift",
           "stumpff"]

_EPS = float(np.finfo(np.float64).eps)
_MAX_ITER = 50  # Laguerre-Conway converges cubically: a handful of iterations; the cap is a guard
# Below |z| = 1 the closed forms lose digits to cancellation (c3 = (1 - c1) / z loses about log10(6 / |z|));
# there the Taylor series sum_k (-z)^k / (2k + n)! is used, whose terms after 12 are below 1 / 27! < 1e-28.
_SERIES_TERMS = 12


def _series(z, n: int):
    """c_n(z) = sum_k (-z)^k / (2k + n)! by Horner's rule (for |z| <= 1)."""
    out = jnp.full_like(z, 1.0 / factorial(2 * _SERIES_TERMS + n))
    for k in range(_SERIES_TERMS - 1, -1, -1):
        out = 1.0 / factorial(2 * k + n) - z * out
    return out


def stumpff(z):
    """The Stumpff functions (c0, c1, c2, c3) at z, for any real z.

    c0 = cos s, c1 = sin s / s, c2 = (1 - cos s) / z, c3 = (s - sin s) / (s z) with s = sqrt(z) for z > 0,
    the hyperbolic functions of sqrt(-z) for z < 0; Taylor series for |z| <= 1.  Written so that every
    branch is finite wherever it is computed (``jnp.where`` evaluates both, and jacfwd differentiates both).
    """
    small = jnp.abs(z) <= 1.0
    zs = jnp.where(small, 1.0, z)  # the closed forms only see |z| > 1
    s = jnp.sqrt(jnp.abs(zs))
    elliptic = zs > 0
    half = jnp.where(elliptic, jnp.sin(s / 2), jnp.sinh(s / 2))
    c0 = jnp.where(elliptic, jnp.cos(s), jnp.cosh(s))
    c1 = jnp.where(elliptic, jnp.sin(s), jnp.sinh(s)) / s
    c2 = 2 * half * half / jnp.abs(zs)  # 1 - cos s = 2 sin^2(s / 2): no cancellation
    c3 = (1.0 - c1) / zs
    return tuple(jnp.where(small, _series(z, n), c) for n, c in enumerate((c0, c1, c2, c3)))


def kepler_drift(x, v, mu, dt):
    """The exact two-body flow over ``dt``: (x, v) of shape (3,) with gravitational parameter ``mu``.

    Pure JAX (vmap over bodies, jit, jacfwd); elliptic, parabolic and hyperbolic orbits (module docstring).
    """
    r0 = jnp.sqrt(jnp.dot(x, x))
    eta0 = jnp.dot(x, v)
    beta = 2.0 * mu / r0 - jnp.dot(v, v)
    zeta0 = mu - beta * r0

    def g_functions(X):
        c0, c1, c2, c3 = stumpff(beta * X * X)
        return c0, X * c1, X * X * c2, X * X * X * c3

    def laguerre(state):
        X, _, k = state
        G0, G1, G2, G3 = g_functions(X)
        f = r0 * X + eta0 * G2 + zeta0 * G3 - dt
        fp = r0 + eta0 * G1 + zeta0 * G2
        fpp = eta0 * G0 + zeta0 * G1
        dX = 5.0 * f / (fp + jnp.sqrt(jnp.abs(16.0 * fp * fp - 20.0 * f * fpp)))
        return X - dX, dX, k + 1

    def going(state):
        X, dX, k = state
        return (jnp.abs(dX) > 4 * _EPS * jnp.abs(X)) & (k < _MAX_ITER)

    # Start from the second-order expansion of X(dt) = dt / r0 - eta0 dt^2 / (2 r0^3) + ...; a poor start
    # only costs iterations (the iteration converges from anywhere).
    X0 = dt / r0 * (1.0 - 0.5 * dt * eta0 / (r0 * r0))
    X, _, _ = lax.while_loop(going, laguerre, laguerre((X0, jnp.inf, 0)))
    _, G1, G2, G3 = g_functions(X)
    r = r0 + eta0 * G1 + zeta0 * G2
    f, g = -mu * G2 / r0, dt - mu * G3
    fd, gd = -mu * G1 / (r0 * r), -mu * G2 / r
    return x + f * x + g * v, v + fd * x + gd * v


@dataclass(frozen=True)
class Coordinates:
    """A linear canonical point transformation Q = A q (per Cartesian component), P = A^-T p, of N bodies.

    ``matrix`` is A (N x N, nested tuples, so the object hashes and is a static constant of a compiled step).
    """

    name: str
    matrix: tuple[tuple[float, ...], ...]

    @cached_property
    def _A(self) -> np.ndarray:
        return np.array(self.matrix)

    @cached_property
    def _A_inv(self) -> np.ndarray:
        return np.linalg.inv(self._A)

    def from_inertial(self, q, p):
        """(Q, P) of shape (N, 3) from inertial q, p of shape (3N,)."""
        n = self._A.shape[0]
        return jnp.asarray(self._A) @ q.reshape(n, 3), jnp.asarray(self._A_inv).T @ p.reshape(n, 3)

    def to_inertial(self, Q, P):
        """Inertial (q, p) of shape (3N,) from (Q, P) of shape (N, 3)."""
        return (jnp.asarray(self._A_inv) @ Q).ravel(), (jnp.asarray(self._A).T @ P).ravel()

    def positions(self, Q):
        """Inertial positions (N, 3) from Q."""
        return jnp.asarray(self._A_inv) @ Q


def jacobi(gm) -> Coordinates:
    """Jacobi coordinates of bodies with masses ``gm`` in their order (module docstring)."""
    m = np.asarray(gm, dtype=np.float64)
    eta = np.cumsum(m)
    A = np.zeros((len(m), len(m)))
    A[0] = m / eta[-1]
    for i in range(1, len(m)):
        A[i, :i] = -m[:i] / eta[i - 1]
        A[i, i] = 1.0
    return Coordinates("jacobi", tuple(map(tuple, A.tolist())))


def democratic_heliocentric(gm) -> Coordinates:
    """Democratic heliocentric coordinates: heliocentric positions, barycentric momenta (module docstring)."""
    m = np.asarray(gm, dtype=np.float64)
    A = np.eye(len(m))
    A[0] = m / m.sum()
    A[1:, 0] = -1.0
    return Coordinates("democratic_heliocentric", tuple(map(tuple, A.tolist())))


def _pair_potential(x, m, pairs):
    """-sum over ``pairs`` (i, j) of m_i m_j / |x_i - x_j| (x of shape (N, 3))."""
    i, j = pairs
    d = x[i] - x[j]
    return -jnp.sum(m[i] * m[j] / jnp.sqrt(jnp.sum(d * d, axis=1)))


def drift_bodies(Q, P, masses, mus, dt):
    """Kepler drift of bodies 1..N-1 (Q, P of shape (N, 3), momenta P = m v), the first body untouched."""
    m = jnp.asarray(masses)[1:, None]
    x, v = jax.vmap(kepler_drift, in_axes=(0, 0, 0, None))(Q[1:], P[1:] / m, jnp.asarray(mus), dt)
    return Q.at[1:].set(x), P.at[1:].set(v * m)


def interaction_gradient(coordinates: Coordinates, gm, Q):
    """dH_int/dQ of the coordinates' interaction Hamiltonian (module docstring) at Q (N, 3)."""
    m = jnp.asarray(gm)
    n = len(gm)
    i, j = np.triu_indices(n, 1)
    if coordinates.name == "jacobi":
        keep = ~((i == 0) & (j == 1))
        pairs = (i[keep], j[keep])
        eta = np.cumsum(np.asarray(gm))

        def potential(Q):
            r = jnp.sqrt(jnp.sum(Q[2:] ** 2, axis=1))
            return jnp.sum(m[2:] * jnp.asarray(eta[1:-1]) / r) + _pair_potential(coordinates.positions(Q), m, pairs)
    else:
        keep = i > 0
        pairs = (i[keep], j[keep])

        def potential(Q):
            return _pair_potential(Q, m, pairs)

    return jax.grad(potential)(Q)
