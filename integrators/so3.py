"""The rotation group SO(3): exp, log, Cayley map, their trivialized tangents, quaternions.

Every function is pure JAX (jit / vmap / grad-able) and takes ONE vector
``w`` of shape (3,) or ONE matrix of shape (3, 3); batch with ``jax.vmap``.

Conventions
-----------
* ``hat(w) @ v == cross(w, v)``; ``vee`` is its inverse.  On so(3) the Lie
  bracket is ``[hat(a), hat(b)] = hat(cross(a, b))``, so ``ad_w = hat(w)``.
* Tangent maps are RIGHT-trivialized, as in Iserles, Munthe-Kaas, Norsett &
  Zanna, "Lie-group methods", Acta Numerica 9 (2000) 215-365, and in Hairer,
  Lubich & Wanner, "Geometric Numerical Integration" (2nd ed., 2006), III.4
  and IV.8:

      d/dt exp(w(t)) = hat(dexp_matrix(w) @ w'(t)) @ exp(w(t)),
      d/dt cay(w(t)) = hat(dcay_matrix(w) @ w'(t)) @ cay(w(t)),

  with dexp_w = sum_k ad_w^k / (k+1)!  (robotics calls this the LEFT Jacobian).
* Quaternions are (w, x, y, z), scalar first, unit, Hamilton product, acting as
  the active rotation v -> q v q^*; ``matrix_to_quat`` returns q_w >= 0.

Small-angle series
------------------
Coefficients such as sin(t)/t are 0/0 at t = 0, and their closed forms either
cancel (t - sin t) or have non-finite autodiff there.  As in jaxlie (B. Yi,
``SO3.exp`` / ``SO3.log``), below a threshold the coefficient is a Taylor
polynomial in t^2 (smooth at 0, so gradients are exact), and the closed form is
evaluated at a "safe" argument (1) in the branch not taken, so the untaken
branch cannot put inf/nan into the gradient (the "double where").

Every series keeps the terms through t^6 and switches at t^2 < eps^(1/4)
(eps = machine epsilon of the dtype: t < 0.011 in float64, t < 0.14 in
float32).  The first dropped term is c t^8 with |c| < 0.04 relative to the
leading term (exact values in each series below), so the truncation error at
the threshold is below c eps < eps.  Above the threshold the closed forms that
cancel (t - sin t, 1 - (t/2) cot(t/2)) have relative error ~ eps / t^2 in the
coefficient, but the coefficient multiplies hat(w)^2 ~ t^2, so the matrix error
stays ~ eps.

The tangent coefficients of ``dexp_coefficients`` and their first two
derivatives in t^2 are the exception: their closed forms cancel one level
deeper per derivative, so they switch at t^2 < 1, with the terms through t^18
(see there).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

__all__ = [
    "cay",
    "cay_inv",
    "components",
    "cross3",
    "dcay_inv",
    "dcay_inv_matrix",
    "dcay_matrix",
    "dexp_coefficients",
    "dexp_inv",
    "dexp_inv_matrix",
    "dexp_matrix",
    "dot",
    "dot3",
    "exp",
    "exp_coefficients",
    "from_components",
    "geodesic_angle",
    "hat",
    "hat3",
    "is_rotation",
    "log",
    "matmul3",
    "matrix_to_quat",
    "matvec3",
    "orthogonality_error",
    "quat_to_matrix",
    "rotation3",
    "tangent_hessian",
    "tangent_inverse_coefficients",
    "tangent_jacobian",
    "tangent_matrix",
    "tangent_mixed",
    "transpose3",
    "vee",
]


def _as_float(x):
    """``x`` as a floating array (ints promote to the default float; float32 stays float32)."""
    x = jnp.asarray(x)
    return x.astype(jnp.result_type(x, 1.0))


def _series_threshold(dtype) -> float:
    """Switch to the Taylor series below t^2 = eps^(1/4): with terms through t^6 the
    first dropped term is O(t^8) = O(eps) there (see the module docstring)."""
    return float(jnp.finfo(dtype).eps) ** 0.25


def _poly(x, coeffs):
    """sum_k coeffs[k] x^k (Horner)."""
    out = jnp.zeros_like(x) + coeffs[-1]
    for c in reversed(coeffs[:-1]):
        out = out * x + c
    return out


def _safe_sqrt(t2, small):
    """(sqrt(t2) where not ``small``, else 1): the closed forms' argument in the double-where."""
    return jnp.sqrt(jnp.where(small, jnp.ones_like(t2), t2))


# Taylor coefficients in x = t^2 (through x^3); the comment gives the first dropped
# term's coefficient relative to the leading one (all < 0.04, see module docstring).
_SIN_T_OVER_T = (1.0, -1 / 6, 1 / 120, -1 / 5040)  # sin t / t; next 1/9! = 2.8e-6
_ONE_MINUS_COS_OVER_T2 = (1 / 2, -1 / 24, 1 / 720, -1 / 40320)  # (1 - cos t)/t^2; next 2/10! = 5.5e-7
# a' = 2 d(sin t / t)/d(t^2) and b' = 2 d((1 - cos t)/t^2)/d(t^2) (``exp_coefficients``): the two
# series above differentiated term by term (the x^4 terms 1/9! and 1/10! give the x^3 coefficients).
_SIN_T_OVER_T_SLOPE = (-1 / 3, 1 / 30, -1 / 840, 1 / 45360)  # next -1/3991680, 7.5e-7 of the leading
_ONE_MINUS_COS_OVER_T2_SLOPE = (-1 / 12, 1 / 180, -1 / 6720, 1 / 453600)  # next -1/47900160, 2.5e-7
_T_MINUS_SIN_OVER_T3 = (1 / 6, -1 / 120, 1 / 5040, -1 / 362880)  # (t - sin t)/t^3; next 6/11! = 1.5e-7
# (1 - (t/2) cot(t/2))/t^2, from x cot x = 1 - x^2/3 - x^4/45 - 2x^6/945 - x^8/4725 - 2x^10/93555 ...
_DEXP_INV_D = (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600)  # next (2/93555)/2^10 * 12 = 2.5e-7
# asin(s)/s = sum_k (2k)! / (4^k (k!)^2 (2k+1)) s^(2k)
_ASIN_S_OVER_S = (1.0, 1 / 6, 3 / 40, 5 / 112)  # next 35/1152 = 0.030


# ---------------------------------------------------------------------------
# hat / vee
# ---------------------------------------------------------------------------


def hat(w):
    """The skew matrix of w: hat(w) @ v = cross(w, v).

        hat(w) = [[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]]

    (Murray, Li & Sastry, "A Mathematical Introduction to Robotic Manipulation",
    1994, Ch. 2, the hat map of R^3 onto so(3).)
    """
    w = jnp.asarray(w)
    z = jnp.zeros_like(w[0])
    return jnp.array([[z, -w[2], w[1]], [w[2], z, -w[0]], [-w[1], w[0], z]])


def vee(W):
    """Inverse of ``hat``: (W[2, 1], W[0, 2], W[1, 0]).

    Reads the lower/upper entries as they are (no symmetrization), so
    vee(hat(w)) == w exactly; pass W - W.T (and halve) for a non-skew W.
    """
    W = jnp.asarray(W)
    return jnp.array([W[2, 1], W[0, 2], W[1, 0]])


# ---------------------------------------------------------------------------
# Exponential and logarithm
# ---------------------------------------------------------------------------


def _exp_coefficients(w):
    """(t^2, small, safe t, sin t / t, (1 - cos t)/t^2) for t = |w|, series below the threshold."""
    t2 = w @ w
    return (t2, *_rodrigues_coefficients(t2))


def _rodrigues_coefficients(t2):
    """(small, safe t, sin t / t, (1 - cos t)/t^2) from t^2, series below the threshold."""
    small = t2 < _series_threshold(t2.dtype)
    t = _safe_sqrt(t2, small)
    a = jnp.where(small, _poly(t2, _SIN_T_OVER_T), jnp.sin(t) / t)
    # 1 - cos t = 2 sin^2(t/2) avoids the cancellation of 1 - cos t for small t.
    half_sinc = jnp.sin(t / 2) / (t / 2)
    b = jnp.where(small, _poly(t2, _ONE_MINUS_COS_OVER_T2), 0.5 * half_sinc**2)
    return small, t, a, b


def exp(w):
    """Rotation matrix exp(hat(w)) by Rodrigues' formula.

        R = I + (sin t / t) W + ((1 - cos t) / t^2) W^2,   W = hat(w), t = |w|

    (Murray, Li & Sastry 1994, Ch. 2, Rodrigues' formula, written for a non-unit
    axis: t = |w|, n = w/t.)
    Near t = 0 the coefficients are their Taylor series (module docstring), so R
    and its gradient are exact and finite at w = 0.
    """
    w = _as_float(w)
    W = hat(w)
    _, _, _, a, b = _exp_coefficients(w)
    return jnp.eye(3, dtype=w.dtype) + a * W + b * (W @ W)


def log(R):
    """The rotation vector w of R, |w| <= pi, with exp(w) = R.

    With v = vee(R - R^T) = 2 sin(t) n, cos t = (tr R - 1)/2 and sin t = |v|/2
    (Murray, Li & Sastry 1994, Ch. 2, the proof that exp maps onto SO(3)),
    t = atan2(sin t, cos t): atan2, not arccos, which loses half the digits
    near t = 0 and t = pi.

    * cos t >= 0 (t <= pi/2): w = (t / sin t) v / 2.  The factor is Taylor in
      s^2 = sin^2 t near the identity, t / sin t = asin(s)/s, so gradients are
      finite at R = I.
    * cos t < 0 (t > pi/2): dividing by sin t -> 0 would amplify round-off by
      1/sin t, so the axis comes from the symmetric part,
      (R + R^T)/2 = cos(t) I + (1 - cos t) n n^T (Rodrigues), i.e.
      B = ((R + R^T)/2 - cos(t) I) / (1 - cos t) = n n^T, which at t = pi is
      (R + I)/2.  Its column j of largest diagonal B_jj = n_j^2 >= 1/3 gives
      m = B[:, j] / sqrt(B_jj) = +-n; then w = atan2(m . v / 2, cos t) m: the
      sign of m . v = +-2 sin t fixes the sign of the angle, so w is the same
      vector for either sign of m.

    At t = pi exactly both w and -w are logarithms; which one is returned is
    decided by the sign of round-off in R - R^T.
    """
    R = _as_float(R)
    eye = jnp.eye(3, dtype=R.dtype)
    v = vee(R - R.T)
    c = (jnp.trace(R) - 1) / 2
    s2 = (v @ v) / 4

    # Near the identity (and, unused, near pi): the asin(s)/s series in s^2.
    small = s2 < _series_threshold(R.dtype)
    s = _safe_sqrt(s2, small)
    ratio = jnp.where(small, _poly(s2, _ASIN_S_OVER_S), jnp.arctan2(s, c) / s)
    w_generic = ratio * v / 2

    # Near pi: axis from the symmetric part.  Off that branch c_pi = -1 keeps
    # 1 - c_pi = 2 and B = (R + R^T + 2I)/4 (diagonal >= 1/2 for c >= 0) finite.
    near_pi = c < 0
    c_pi = jnp.where(near_pi, c, -1.0)
    B = ((R + R.T) / 2 - c_pi * eye) / (1 - c_pi)
    j = jnp.argmax(jnp.diagonal(B))
    m = B[:, j] / jnp.sqrt(B[j, j])
    w_pi = jnp.arctan2(m @ v / 2, c_pi) * m

    return jnp.where(near_pi, w_pi, w_generic)


# ---------------------------------------------------------------------------
# Cayley map
# ---------------------------------------------------------------------------


def cay(w):
    """Cayley transform cay(w) = (I - W/2)^{-1} (I + W/2), W = hat(w), in closed form.

        cay(w) = I + 4 / (4 + |w|^2) (W + W^2 / 2)

    (Hairer, Lubich & Wanner, GNI, Sec. IV.8.3; Iserles et al. 2000, Sec. 6.)
    It follows from W^3 = -|w|^2 W; it is exact (no solve), smooth for all w,
    and cay(w) is a rotation by 2 atan(|w|/2) about w/|w|: never by pi.
    """
    w = _as_float(w)
    W = hat(w)
    return jnp.eye(3, dtype=w.dtype) + 4 / (4 + w @ w) * (W + (W @ W) / 2)


def cay_inv(R):
    """Inverse Cayley map: the w with cay(w) = R, for any rotation R not by pi.

    hat(w) = 2 (I + R)^{-1} (R - I).  For R a rotation by t about n,
    v = vee(R - R^T) = 2 sin(t) n and w = 2 tan(t/2) n, so

        w = 2 v / (1 + tr R)               (tan(t/2) = sin t / (1 + cos t))
          = 2 (3 - tr R) v / |v|^2         (tan(t/2) = (1 - cos t) / sin t).

    (Check: for R = cay(w), v = 8 w / (4 + |w|^2), 1 + tr R = 16 / (4 + |w|^2),
    3 - tr R = 4 |w|^2 / (4 + |w|^2).)  The first form is used for tr R >= 1
    (t <= pi/2, |w| <= 2); for larger t, 1 + tr R -> 0 cancels and the second
    form is used, whose relative error ~ eps / sin t matches the map's own
    conditioning (|dw/dt| = 1 + |w|^2/4).  A rotation by pi gives inf/nan.
    """
    R = _as_float(R)
    v = vee(R - R.T)
    tr = jnp.trace(R)
    near_id = tr >= 1
    # Safe denominators in the branch not taken (double where).
    den_id = jnp.where(near_id, 1 + tr, 1.0)
    den_pi = jnp.where(near_id, 1.0, v @ v)
    return jnp.where(near_id, 2 * v / den_id, 2 * (3 - tr) * v / den_pi)


# ---------------------------------------------------------------------------
# Right-trivialized tangents of exp and cay
# ---------------------------------------------------------------------------


def dexp_matrix(w):
    """Right-trivialized tangent of exp: d/dt exp(w) = hat(dexp_matrix(w) @ w') exp(w).

        dexp_w = sum_k ad_w^k / (k+1)!
               = I + ((1 - cos t)/t^2) W + ((t - sin t)/t^3) W^2,   t = |w|

    (Iserles et al. 2000, Sec. 2 (the dexp series); HLW, Sec. III.4.1; the closed
    form sums the series with W^3 = -t^2 W.)  Series near t = 0.
    """
    w = _as_float(w)
    W = hat(w)
    t2, small, t, a, b = _exp_coefficients(w)
    # (t - sin t)/t^3 = (1 - sin t / t)/t^2 cancels; the series covers t^2 < eps^(1/4).
    c = jnp.where(small, _poly(t2, _T_MINUS_SIN_OVER_T3), (1 - a) / (t * t))
    return jnp.eye(3, dtype=w.dtype) + b * W + c * (W @ W)


def dexp_inv_matrix(w):
    """Inverse of ``dexp_matrix`` (right-trivialized), for |w| < 2 pi.

        dexp_w^{-1} = sum_k B_k / k! ad_w^k
                    = I - W/2 + (1/t^2) (1 - (t/2) cot(t/2)) W^2,   t = |w|

    (B_k Bernoulli numbers; Iserles et al. 2000, Sec. 2; HLW, Sec. III.4.1.)
    Series near t = 0; the coefficient has a pole at t = 2 pi.
    """
    w = _as_float(w)
    W = hat(w)
    t2 = w @ w
    small = t2 < _series_threshold(w.dtype)
    t = _safe_sqrt(t2, small)
    half = t / 2
    d_closed = (1 - half * jnp.cos(half) / jnp.sin(half)) / (t * t)  # safe t, not t2: finite grad at 0
    d = jnp.where(small, _poly(t2, _DEXP_INV_D), d_closed)
    return jnp.eye(3, dtype=w.dtype) - W / 2 + d * (W @ W)


def dexp_inv(w, v):
    """dexp_w^{-1} v (right-trivialized): the w' with d/dt exp(w) = hat(v) exp(w)."""
    return dexp_inv_matrix(w) @ _as_float(v)


def dcay_matrix(w):
    """Right-trivialized tangent of cay: d/dt cay(w) = hat(dcay_matrix(w) @ w') cay(w).

        dcay_W(H) = (I - W/2)^{-1} H (I + W/2)^{-1}   ->   dcay_w = 4 / (4 + |w|^2) (I + W/2)

    (HLW, Sec. IV.8.3; Iserles et al. 2000, Sec. 6 (Cayley coordinates); the vector form is the
    inverse of ``dcay_inv_matrix``: (I - W/2 + w w^T/4)(I + W/2) = (1 + |w|^2/4) I
    since w^T W = 0 and W^2 = w w^T - |w|^2 I.)
    """
    w = _as_float(w)
    return 4 / (4 + w @ w) * (jnp.eye(3, dtype=w.dtype) + hat(w) / 2)


def dcay_inv_matrix(w):
    """Inverse of ``dcay_matrix`` (right-trivialized), for all w.

        dcay_W^{-1}(H) = (I - W/2) H (I + W/2) = H - [W, H]/2 - W H W / 4
        ->  dcay_w^{-1} = I - W/2 + w w^T / 4

    (HLW, Sec. IV.8.3; Iserles et al. 2000, Sec. 6 (Cayley coordinates).)  On vectors
    [hat(w), hat(u)] = hat(w x u) and hat(w) hat(u) hat(w) = -(w . u) hat(w),
    so -W H W / 4 = hat(w w^T u / 4).
    """
    w = _as_float(w)
    return jnp.eye(3, dtype=w.dtype) - hat(w) / 2 + jnp.outer(w, w) / 4


def dcay_inv(w, v):
    """dcay_w^{-1} v (right-trivialized): the w' with d/dt cay(w) = hat(v) cay(w)."""
    return dcay_inv_matrix(w) @ _as_float(v)


# ---------------------------------------------------------------------------
# The tangent maps' algebra, for closed-form derivatives
# ---------------------------------------------------------------------------
#
# Both charts' trivialized tangents are
#
#     T(x) = A I + B x^ + C x^2,   A, B, C functions of s = |x|^2   (x^ = hat(x), x^2 = x x^T - s I):
#
# dexp_x has A = 1 and B, C of ``dexp_coefficients``, dcay_x has A = 4 / (4 + s), B = A / 2, C = 0, and
# the left-trivialized tangents are these at -x (B -> -B); T(x)^T = T(-x).  The coefficients come as
# k = (A, B, C) with their s-derivatives k_s = (A', B', C'), k_ss; T_s = A' I + B' x^ + C' x^2 is the
# s-derivative of T at fixed x.  From T v = A v + B x x v + C (x (x . v) - s v) and ds/dx = 2 x^T:
#
#     G(x, v) = d(T(x) v)/dx = 2 (T_s v) x^T - B v^ + C (x v^T + (x . v) I - 2 v x^T)
#
# (d(x x v)/dx = -v^).  For phi = p^T T(x) v, with gradient G^T p = 2 (p^T T_s v) x + u,
# u = B v x p + C (v (p . x) + p (x . v) - 2 (p . v) x), differentiating once more in v and in x:
#
#     N(x, p) = d^2 phi / dx dv = 2 x (T_s^T p)^T - B p^ + C ((p . x) I + p x^T - 2 x p^T) = -G(-x, p)^T,
#     H(x, v, p) = d^2 phi / dx^2 = 2 (p^T T_s v) I + 4 (p^T T_ss v) x x^T + 2 (x w^T + w x^T)
#                                   + C (v p^T + p v^T - 2 (p . v) I),
#     w = B' v x p + C' (v (p . x) + p (x . v) - 2 (p . v) x)
#
# (w is u with k_s in place of k; rows of N and H index x, the columns of N index v).  Terms whose
# coefficient is a constant 0 (Cayley's C, exp's A') are skipped.


def dot(A, B):
    """A @ B for (3,) or (3, 3) operands, as products and sums: vmapped over points, these fuse with
    the elementwise work around them, where ``@`` would be a batched dot_general (on CPU a library call
    each, a third of the kernels of a spectral Lie group VI step as first written)."""
    if A.ndim == 1:
        return jnp.sum(A * B) if B.ndim == 1 else jnp.sum(A[:, None] * B, axis=0)
    if B.ndim == 1:
        return jnp.sum(A * B[None, :], axis=1)
    return jnp.sum(A[:, :, None] * B[None, :, :], axis=1)


def _sum_terms(*terms):
    """sum of c * X over the terms (c, X), skipping those whose c is a constant 0."""
    out = None
    for c, X in terms:
        if not _is_zero(c):
            out = c * X if out is None else out + c * X
    return out


def tangent_matrix(k, x):
    """T(x) = A I + B x^ + C x^2 for k = (A, B, C) (see above)."""
    A, B, C = k
    eye = jnp.eye(3, dtype=x.dtype)
    return _sum_terms((A, eye), (B, hat(x)), (C, jnp.outer(x, x) - dot(x, x) * eye))


def tangent_jacobian(k, k_s, x, v):
    """G(x, v) = d(T(x) v)/dx (see above)."""
    _, B, C = k
    eye = jnp.eye(3, dtype=x.dtype)
    return _sum_terms((2.0, jnp.outer(dot(tangent_matrix(k_s, x), v), x)), (-B, hat(v)),
                      (C, jnp.outer(x, v) + dot(x, v) * eye - 2 * jnp.outer(v, x)))


def tangent_mixed(k, k_s, x, p):
    """N(x, p) = d^2 (p^T T(x) v) / dx dv = -G(-x, p)^T (see above): rows x, columns v."""
    return -tangent_jacobian(k, k_s, -x, p).T


def tangent_hessian(k, k_s, k_ss, x, v, p):
    """H(x, v, p) = d^2 (p^T T(x) v) / dx^2 (see above), symmetric."""
    _, _, C = k
    _, B_s, C_s = k_s
    eye = jnp.eye(3, dtype=x.dtype)
    pv = dot(p, v)
    w = _sum_terms((B_s, jnp.cross(v, p)), (C_s, dot(p, x) * v + dot(x, v) * p - 2 * pv * x))
    phi_s, phi_ss = dot(p, dot(tangent_matrix(k_s, x), v)), dot(p, dot(tangent_matrix(k_ss, x), v))
    return _sum_terms((2 * phi_s, eye), (4 * phi_ss, jnp.outer(x, x)), (2.0, jnp.outer(x, w) + jnp.outer(w, x)),
                      (C, jnp.outer(v, p) + jnp.outer(p, v) - 2 * pv * eye))


def tangent_inverse_coefficients(k, s):
    """(a, b, c) with T(x)^-1 = a I + b x^ + c x^2 for T = A I + B x^ + C x^2, s = |x|^2.

    I, x^ and x^2 span a commutative algebra with x^3 = -s x^, so a product of two such matrices is
    again one: (A I + B x^ + C x^2)(a I + b x^ + c x^2) = A a I + (A b + B a - s (B c + C b)) x^
    + (A c + B b + C a - s C c) x^2.  Equal to I: a = 1/A and

        [[A - s C, -s B], [B, A - s C]] (b, c) = -a (B, C),   so by Cramer's rule
        b = -B / D,   c = (B^2 - C (A - s C)) / (A D),   D = (A - s C)^2 + s B^2.

    (D = 0 where T is singular: for dexp at |x| = 2 pi, never for dcay.)
    """
    A, B, C = k
    AsC = A - s * C
    inv_A, inv_D = 1 / A, 1 / (AsC * AsC + s * B * B)
    return inv_A, -B * inv_D, (B * B - C * AsC) * inv_A * inv_D


# ---------------------------------------------------------------------------
# Quaternions
# ---------------------------------------------------------------------------


def quat_to_matrix(q):
    """Rotation matrix of a unit quaternion q = (w, x, y, z) (scalar first).

        R = [[1 - 2(y^2 + z^2), 2(xy - wz),       2(xz + wy)],
             [2(xy + wz),       1 - 2(x^2 + z^2), 2(yz - wx)],
             [2(xz - wy),       2(yz + wx),       1 - 2(x^2 + y^2)]]

    (Murray, Li & Sastry 1994, Ch. 2, unit quaternions; so that
    q = (cos(t/2), sin(t/2) n) gives exp(t n).)  q must be unit: the result is
    not renormalized.
    """
    q = _as_float(q)
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix, with w >= 0.

    Shepperd's method (S. W. Shepperd, "Quaternion from rotation matrix",
    J. Guidance and Control 1(3), 1978): for a rotation, M = 4 q q^T with

        M = [[1 + tr R,   R21 - R12,        R02 - R20,        R10 - R01],
             [R21 - R12,  1 + 2R00 - tr R,  R01 + R10,        R02 + R20],
             [R02 - R20,  R01 + R10,        1 + 2R11 - tr R,  R12 + R21],
             [R10 - R01,  R02 + R20,        R12 + R21,        1 + 2R22 - tr R]].

    The column i of largest diagonal M_ii = 4 q_i^2 >= 1 (the diagonal sums to 4)
    gives q = M[:, i] / (2 sqrt(M_ii)) with no small divisor; the sign is then
    set so that w >= 0 (for a rotation by pi, w = 0 and either sign may come out).
    """
    R = _as_float(R)
    tr = jnp.trace(R)
    M = jnp.array(
        [
            [1 + tr, R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]],
            [R[2, 1] - R[1, 2], 1 + 2 * R[0, 0] - tr, R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]],
            [R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], 1 + 2 * R[1, 1] - tr, R[1, 2] + R[2, 1]],
            [R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1], 1 + 2 * R[2, 2] - tr],
        ]
    )
    i = jnp.argmax(jnp.diagonal(M))
    q = M[:, i] / (2 * jnp.sqrt(M[i, i]))
    return jnp.where(q[0] < 0, -q, q)


# ---------------------------------------------------------------------------
# Component form: the 3x3 algebra as scalar expressions
# ---------------------------------------------------------------------------
#
# A vector is the tuple of its 3 components, a matrix the tuple of its 3 rows; each entry is a scalar
# array (under jax.vmap, one array over the ensemble) or, for constants such as an inertia, a Python
# float.  Every product is then elementwise, so a vmapped kernel compiles to a few fused loops, where
# (3,) and (3, 3) arrays give batched dot_generals and the transposes and copies around them.  Constant
# entries that are exactly 0 are skipped (x + 0 * y = x, so the value is the same) to keep a diagonal
# inertia's products to its diagonal.


def components(x):
    """A (3,) array as its 3 components, a (3, 3) array as its 3 rows of components."""
    x = jnp.asarray(x)
    if x.ndim == 1:
        return x[0], x[1], x[2]
    return tuple((x[i, 0], x[i, 1], x[i, 2]) for i in range(3))


def from_components(c):
    """Inverse of ``components``: the (3,) or (3, 3) array."""
    if isinstance(c[0], tuple):
        return jnp.stack([jnp.stack(row) for row in c])
    return jnp.stack(c)


def _is_zero(x) -> bool:
    return isinstance(x, (int, float)) and x == 0


def dot3(a, b):
    """a . b, skipping constant zeros."""
    terms = [x * y for x, y in zip(a, b) if not (_is_zero(x) or _is_zero(y))]
    out = terms[0] if terms else 0.0
    for term in terms[1:]:
        out = out + term
    return out


def cross3(a, b):
    """a x b (= hat(a) b)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def hat3(w):
    """hat(w), with constant zeros on the diagonal."""
    return ((0.0, -w[2], w[1]), (w[2], 0.0, -w[0]), (-w[1], w[0], 0.0))


def transpose3(A):
    return tuple(tuple(A[i][j] for i in range(3)) for j in range(3))


def matvec3(A, x):
    """A x."""
    return tuple(dot3(row, x) for row in A)


def matmul3(A, B):
    """A B."""
    columns = transpose3(B)
    return tuple(tuple(dot3(row, col) for col in columns) for row in A)


def rotation3(a, b, w):
    """I + a hat(w) + b hat(w)^2 in components: exp(w) for a = sin t / t, b = (1 - cos t)/t^2, cay(w) for
    a = 4 / (4 + t^2), b = a / 2 (t = |w|).  hat(w)^2 = w w^T - t^2 I, its diagonal written
    -(w_j^2 + w_k^2) as ``hat(w) @ hat(w)`` computes it."""
    w0, w1, w2 = w
    return ((1 - b * (w1 * w1 + w2 * w2), b * (w0 * w1) - a * w2, b * (w0 * w2) + a * w1),
            (b * (w0 * w1) + a * w2, 1 - b * (w0 * w0 + w2 * w2), b * (w1 * w2) - a * w0),
            (b * (w0 * w2) - a * w1, b * (w1 * w2) + a * w0, 1 - b * (w0 * w0 + w1 * w1)))


def exp_coefficients(t2):
    """(a, b, a', b') for exp(w) = I + a W + b W^2 as functions of t2 = t^2 = |w|^2:

        a = sin t / t,   b = (1 - cos t)/t^2,
        a' = (1/t) da/dt = (cos t - a)/t^2,   b' = (1/t) db/dt = (a - 2 b)/t^2,

    so that d a(|w|) / dw = a' w^T and likewise for b.  Series below the threshold (module docstring):
    a' = 2 da/d(t^2) and b' = 2 db/d(t^2) term by term from the series of a and b.  Above it a' and b'
    cancel, with relative error ~ eps / t^2, but they multiply terms of size t^2 (see integrators/
    lie_group.py, ExpMap.lgvi_jacobian), so the error there stays ~ eps.
    """
    small, t, a, b = _rodrigues_coefficients(t2)
    tt = t * t  # t is 1 where the series is taken, so the closed forms stay finite there (double where)
    da = jnp.where(small, _poly(t2, _SIN_T_OVER_T_SLOPE), (jnp.cos(t) - a) / tt)
    db = jnp.where(small, _poly(t2, _ONE_MINUS_COS_OVER_T2_SLOPE), (a - 2 * b) / tt)
    return a, b, da, db


# ``dexp_coefficients`` switches to its series below s = |w|^2 = 1 (see there).
_TANGENT_SERIES_SWITCH = 1.0


def _alternating_series(offset: int, derivative: int, terms: int = 10) -> tuple:
    """Taylor coefficients in x of d^r/dx^r sum_k (-1)^k x^k / (2k + offset)!, r = ``derivative``:
    the coefficient of x^j is (-1)^(j+r) (j+r)! / j! / (2(j+r) + offset)!."""
    r = derivative
    return tuple((-1) ** (j + r) * math.factorial(j + r) / math.factorial(j) / math.factorial(2 * (j + r) + offset)
                 for j in range(terms))


def dexp_coefficients(t2):
    """((B, C), (B', C'), (B'', C'')) for dexp_w = I + B W + C W^2 (``dexp_matrix``) as functions of
    s = t2 = |w|^2, primes d/ds:

        B = (1 - cos t)/t^2 = sum_k (-s)^k / (2k + 2)!,   C = (t - sin t)/t^3 = sum_k (-s)^k / (2k + 3)!.

    Closed forms, with a = sin t / t and its s-derivatives (d cos t / ds = -a/2):

        a' = (cos t - a)/(2s),          a'' = -(a/2 + 3 a')/(2s),
        B' = (a - 2B)/(2s),             B'' = (a' - 4B')/(2s),
        C  = (1 - a)/s,                 C' = -(a' + C)/s,             C'' = -(a'' + 2C')/s,

    (each the derivative of the line before; B by 2 sin^2(t/2)/t^2, no cancellation).  The k-th
    derivative of C cancels k + 1 times, an absolute error ~ eps / s^(k+1), and enters the derivatives of
    T(x) = A I + B x^ + C x^2 (``tangent_jacobian``, ``tangent_hessian``) multiplying terms of size
    s^k |v| |p| at least (C'' x x^T (p . x^2 v), C' x w^T, C (v p^T + ...)): error ~ eps / s of the
    leading term.  Hence the closed forms for s >= 1 only, where that is a few ulps, and below s = 1 the
    series (term by term derivatives through s^9, whose first dropped term is below 1e-20 relative at
    s = 1).  Neither bound depends on the dtype, so the switch does not either.  The double where keeps
    the closed forms at s = 1 where the series is taken.
    """
    small = t2 < _TANGENT_SERIES_SWITCH
    s = jnp.where(small, jnp.ones_like(t2), t2)
    # One reciprocal and one square root; the rest are products, which XLA fuses into one loop (a quotient
    # shared by several terms would be a kernel of its own).
    inv_s = 1 / s
    inv_t = jnp.sqrt(inv_s)
    t = s * inv_t
    a, cos = jnp.sin(t) * inv_t, jnp.cos(t)
    half_sin = jnp.sin(t / 2)
    da = (cos - a) * (inv_s / 2)
    dda = -(a / 2 + 3 * da) * (inv_s / 2)
    B = 2 * half_sin * half_sin * inv_s
    dB = (a - 2 * B) * (inv_s / 2)
    ddB = (da - 4 * dB) * (inv_s / 2)
    C = (1 - a) * inv_s
    dC = -(da + C) * inv_s
    ddC = -(dda + 2 * dC) * inv_s
    closed = ((B, C), (dB, dC), (ddB, ddC))
    offsets = (2, 3)  # B, C
    return tuple(tuple(jnp.where(small, _poly(t2, _alternating_series(o, r)), value)
                       for o, value in zip(offsets, level)) for r, level in enumerate(closed))


# ---------------------------------------------------------------------------
# Checks and distances
# ---------------------------------------------------------------------------


def orthogonality_error(R):
    """max_ij |(R^T R - I)_ij| (max-abs, not Frobenius: a per-entry round-off scale)."""
    R = _as_float(R)
    return jnp.max(jnp.abs(R.T @ R - jnp.eye(3, dtype=R.dtype)))


def is_rotation(R, tol=1e-10):
    """Boolean array: orthogonality_error(R) <= tol and det R > 0 (so R is in SO(3)).

    Pure jnp (usable under jit); det > 0 separates rotations from reflections
    once R is orthogonal (det = +-1).
    """
    R = _as_float(R)
    return (orthogonality_error(R) <= tol) & (jnp.linalg.det(R) > 0)


def geodesic_angle(R1, R2):
    """Rotation angle of R1^T R2, in [0, pi] (the geodesic distance on SO(3)).

        t = atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2),   R = R1^T R2

    (sin t and cos t as in ``log``).  atan2 keeps full relative accuracy for
    t ~ 1e-9, where arccos((tr R - 1)/2) = arccos(1 - t^2/2) has error ~ sqrt(eps).
    |v| is computed scaled by max |v_i| so that v . v cannot underflow (t < 1e-154),
    with safe operands where v = 0 so that the gradient is finite (0) at R1 = R2.
    """
    R = _as_float(R1).T @ _as_float(R2)
    v = vee(R - R.T)
    scale = jnp.max(jnp.abs(v))
    zero = scale == 0
    u = v / jnp.where(zero, 1.0, scale)
    uu = u @ u
    s = jnp.where(zero, 0.0, scale * jnp.sqrt(jnp.where(zero, 1.0, uu))) / 2
    return jnp.arctan2(s, (jnp.trace(R) - 1) / 2)
