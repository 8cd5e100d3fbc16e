"""Free rigid body on SO(3): J = diag(2, 1, 2/3), Pi0 = (cos 1.1, 0, sin 1.1), R0 = I by default (HLW IV.1).

Euler's equations Pi' = Pi x Omega, Omega = J^-1 Pi, R' = R hat(Omega).

Reference for the body momentum: the exact solution through Jacobi elliptic
functions, for any inertia (diagonalized: J = Q diag(I) Q^T) and any
initial momentum off the separatrix.  With the principal moments ordered
I_a < I_b < I_c, C = |Pi|^2 and 2E = sum Pi_i^2 / I_i, the body precesses
about axis q = c if C > 2E I_b and about q = a if C < 2E I_b; with p the
other extreme axis and m = b,

    Pi_p = alpha cn(u, k),  Pi_m = beta sn(u, k),  Pi_q = gamma dn(u, k),  u = u0 + lambda t,
    alpha^2 = I_p (2E I_q - C) / (I_q - I_p),     beta^2 = I_m (2E I_q - C) / (I_q - I_m),
    gamma^2 = I_q (C - 2E I_p) / (I_q - I_p),     lambda^2 = (I_q - I_m)(C - 2E I_p) / (I_p I_m I_q),
    k^2 = (I_m - I_p)(2E I_q - C) / ((I_q - I_m)(C - 2E I_p))

(Landau & Lifshitz, "Mechanics", Section 37, written for either case by
exchanging the extreme axes).  The signs (alpha, beta >= 0, gamma with
Pi_q(0)) fix the orientation; the sign of lambda is the one for which the
ansatz's derivative at t = 0 is Euler's, and u0 = F(phi0 | k^2) with
phi0 = atan2(Pi_m(0) / beta, Pi_p(0) / alpha) (incomplete elliptic integral,
continued past +-pi/2 by quasi-periodicity).  ``scipy.special.ellipj`` loses
digits at large arguments, so u is reduced modulo 4K first.

Reference for the attitude: ``attitude``, the zxz Euler angles about the
conserved spatial momentum, two of them from Pi(t) and the precession angle
by a quadrature, for any parameters.  It is checked against an independent
extended-precision solve of the default case shipped in
``reference_data/rigid_body_default.npz`` (tests/test_rigid_body.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import ellipj, ellipk, ellipkinc

from integrators import RigidBodyProblem, so3
from suites import metrics
from suites.base import BenchCase, HStudy, NodesStudy, Param, SuiteSpec, TrajectorySuite

PARAMS = {
    "I1": Param(2.0, "principal moment of inertia about body axis 1 (> 0)"),
    "I2": Param(1.0, "principal moment of inertia about body axis 2 (> 0)"),
    "I3": Param(2.0 / 3.0, "principal moment of inertia about body axis 3 (> 0)"),
    "Pi1": Param(float(np.cos(1.1)), "initial body momentum, component 1 (Pi0 not 0, not on the separatrix)"),
    "Pi2": Param(0.0, "initial body momentum, component 2"),
    "Pi3": Param(float(np.sin(1.1)), "initial body momentum, component 3"),
}

METRIC_DOCS = {
    "final_attitude_error": "geodesic angle between R_N and the reference attitude (rad)",
    "max_attitude_error": "max_k geodesic angle between R_k and the reference attitude (rad)",
    "final_body_momentum_error": "|Pi_N - Pi(t_N)| against the elliptic-function solution",
    "max_body_momentum_error": "max_k |Pi_k - Pi(t_k)|",
    "max_rel_energy_error": "max_k |E_k - E_0| / |E_0|",
    "max_rel_casimir_error": "max_k ||Pi_k| - |Pi_0|| / |Pi_0|",
    "max_momentum_map_error": "max_k |R_k Pi_k - R_0 Pi_0| (spatial angular momentum)",
    "max_orthogonality_error": "max_k max|R_k^T R_k - I|",
    "newton_iterations_mean": "mean Newton iterations per step (0 for explicit methods)",
    "newton_iterations_max": "max Newton iterations in one step",
}

DEFAULT_INTEGRATORS = ("lgvi-exp", "lgvi-cayley", "rk4-so3")


def default_h0(order: int, **_params) -> float:
    """Coarsest h of an order study: the body turns by about |Omega| h = 0.2 rad per step."""
    return 0.2


@dataclass(frozen=True)
class EulerSolution:
    """The exact Pi(t) of Euler's equations in the principal frame (see the module docstring).

    ``Q`` (right-handed) maps principal to body coordinates: Pi_body = Q Pi_principal.
    ``axes`` = (p, m, q) indexes the principal moments; None for a stationary rotation
    (spherical body, or Pi0 along a principal axis), where Pi is constant.
    """

    moments: np.ndarray
    Q: np.ndarray
    P0: np.ndarray
    axes: tuple[int, int, int] | None = None
    amplitudes: tuple[float, float, float] = (0.0, 0.0, 0.0)  # alpha, beta, gamma
    lam: float = 0.0
    k2: float = 0.0
    u0: float = 0.0

    def principal(self, times) -> np.ndarray:
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if self.axes is None:
            return np.tile(self.P0, (len(t), 1))
        p, m, q = self.axes
        alpha, beta, gamma = self.amplitudes
        u = np.mod(self.u0 + self.lam * t, 4 * ellipk(self.k2))
        sn, cn, dn, _ = ellipj(u, self.k2)
        P = np.zeros((len(u), 3))
        P[:, p], P[:, m], P[:, q] = alpha * cn, beta * sn, gamma * dn
        return P


def euler_solution(inertia, Pi0) -> EulerSolution:
    """Parameters of the elliptic-function solution for inertia J and initial body momentum Pi0."""
    J = np.asarray(inertia, dtype=np.float64)
    moments, Q = np.linalg.eigh(J)
    if np.linalg.det(Q) < 0:  # Euler's equations keep their form only in a right-handed principal frame
        Q[:, 0] = -Q[:, 0]
    P0 = Q.T @ np.asarray(Pi0, dtype=np.float64)
    C, E2 = P0 @ P0, np.sum(P0 * P0 / moments)
    if np.linalg.norm(np.cross(P0, P0 / moments)) <= 1e-14 * C / moments.min():  # Pi0 x Omega0 = 0
        return EulerSolution(moments, Q, P0)
    a, b, c = np.argsort(moments)
    if min(moments[b] - moments[a], moments[c] - moments[b]) <= 1e-12 * moments.max():
        raise ValueError("`inertia`: symmetric bodies (two equal principal moments) are not supported yet.")
    if abs(C - E2 * moments[b]) <= 1e-12 * C:
        raise ValueError("initial momentum on the separatrix (C = 2E I_2): no elliptic solution.")
    p, m, q = (a, b, c) if C > E2 * moments[b] else (c, b, a)
    Ip, Im, Iq = moments[p], moments[m], moments[q]
    alpha = np.sqrt(Ip * (E2 * Iq - C) / (Iq - Ip))
    beta = np.sqrt(Im * (E2 * Iq - C) / (Iq - Im))
    gamma = np.copysign(np.sqrt(Iq * (C - E2 * Ip) / (Iq - Ip)), P0[q])
    lam = np.sqrt((Iq - Im) * (C - E2 * Ip) / (Ip * Im * Iq))
    k2 = (Im - Ip) * (E2 * Iq - C) / ((Iq - Im) * (C - E2 * Ip))

    phi0 = np.arctan2(P0[m] / beta, P0[p] / alpha)
    turns = np.round(phi0 / np.pi)  # F(phi + n pi) = F(phi) + 2 n K
    u0 = ellipkinc(phi0 - turns * np.pi, k2) + 2 * turns * ellipk(k2)
    # the sign of lambda: d Pi_m / dt = beta lambda cn dn must equal Euler's (Pi x Omega)_m at t = 0
    sn0, cn0, dn0, _ = ellipj(u0, k2)
    euler = np.cross(P0, P0 / moments)
    if beta * cn0 * dn0 * euler[m] < 0 or (euler[m] == 0 and -alpha * sn0 * dn0 * euler[p] < 0):
        lam = -lam
    return EulerSolution(moments, Q, P0, (int(p), int(m), int(q)), (alpha, beta, gamma), lam, k2, u0)


def body_momentum(times, inertia, Pi0) -> np.ndarray:
    """Exact Pi(t) of Euler's equations for a diagonal-or-not inertia matrix (see module docstring)."""
    solution = euler_solution(inertia, Pi0)
    return solution.principal(times) @ solution.Q.T


def _rot(axis: int, angles) -> np.ndarray:
    """Rotations by ``angles`` about coordinate axis 0 (x) or 2 (z), shape (len(angles), 3, 3)."""
    c, s = np.cos(angles), np.sin(angles)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == 0:
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def attitude(times, inertia, Pi0, R0=None) -> np.ndarray:
    """R(t) of the free rigid body: the elliptic Pi(t) and one quadrature (Landau & Lifshitz, Section 37).

    In a right-handed principal frame (e1, e2, e3) = (e_p, e_q x e_p, e_q), with
    the spatial Z along the conserved m = R Pi and zxz Euler angles,
    R_euler = Rz(phi) Rx(theta) Rz(psi), the body components of Z give theta
    and psi from Pi(t) (Pi = |m| (sin th sin psi, sin th cos psi, cos th)),
    and the precession angle obeys

        phi' = |m| (Pi_1^2 / I_1 + Pi_2^2 / I_2) / (Pi_1^2 + Pi_2^2),

    smooth since Pi_1^2 + Pi_2^2 = alpha^2 cn^2 + beta^2 sn^2 > 0.  phi is
    integrated by 16-point Gauss-Legendre on pieces of at most a sixteenth of
    the period of Pi (an analytic integrand: error at round-off), and

        R(t) = S Rz(phi(t) - phi(0)) Rx(theta(t)) Rz(psi(t)) B,

    with B the body -> Euler-frame change and S fixed by R(0) = R0.  A
    stationary rotation (Pi0 along a principal axis, or a spherical body)
    gives R(t) = R0 exp(t Omega0^).
    """
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if np.any(times < 0) or not np.all(np.isfinite(times)):
        raise ValueError("`times` must be finite and >= 0.")
    solution = euler_solution(inertia, Pi0)
    R0 = np.eye(3) if R0 is None else np.asarray(R0, dtype=np.float64)
    if solution.axes is None:
        Omega0 = np.linalg.solve(np.asarray(inertia, dtype=np.float64), np.asarray(Pi0, dtype=np.float64))
        return np.asarray(jax.vmap(lambda t: R0 @ so3.exp(t * Omega0))(jnp.asarray(times)))
    p, m, q = solution.axes
    frame = np.eye(3)[:, [p, m, q]].copy()
    frame[:, 1] = np.cross(frame[:, 2], frame[:, 0])
    to_euler = frame.T  # principal -> Euler-frame coordinates
    I_euler = solution.moments[[p, m, q]]
    mu = np.linalg.norm(solution.P0)

    def euler_components(t):
        return solution.principal(t) @ to_euler.T

    def phi_dot(t):
        P = euler_components(t)
        return mu * (P[:, 0] ** 2 / I_euler[0] + P[:, 1] ** 2 / I_euler[1]) / (P[:, 0] ** 2 + P[:, 1] ** 2)

    # phi(t) - phi(0) at every time: composite Gauss-Legendre on the gaps of the sorted times
    ends = np.unique(np.concatenate([[0.0], times]))
    period = 4 * ellipk(solution.k2) / abs(solution.lam)
    gaps = np.diff(ends)
    pieces = np.maximum(1, np.ceil(gaps / (period / 16))).astype(int)
    piece_gap = np.repeat(np.arange(len(gaps)), pieces)
    piece_index = np.arange(len(piece_gap)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    width = (gaps / pieces)[piece_gap]
    start = ends[:-1][piece_gap] + piece_index * width
    x, w = np.polynomial.legendre.leggauss(16)
    nodes = start[:, None] + (x + 1)[None] / 2 * width[:, None]
    integrals = (phi_dot(nodes.ravel()).reshape(nodes.shape) @ w) * width / 2
    phi_at_ends = np.concatenate([[0.0], np.cumsum(np.bincount(piece_gap, integrals, len(gaps)))])
    phi = phi_at_ends[np.searchsorted(ends, times)]

    def tilt(P):  # R_euler with phi = 0, from the body components of Z
        theta = np.arccos(np.clip(P[:, 2] / mu, -1.0, 1.0))
        return _rot(0, theta) @ _rot(2, np.arctan2(P[:, 0], P[:, 1]))

    body_to_euler = to_euler @ solution.Q.T
    S = R0 @ body_to_euler.T @ tilt(euler_components(0.0))[0].T  # fixed by R(0) = R0
    return S @ _rot(2, phi) @ tilt(euler_components(times)) @ body_to_euler


def make(I1: float = PARAMS["I1"].default, I2: float = PARAMS["I2"].default, I3: float = PARAMS["I3"].default,
         Pi1: float = PARAMS["Pi1"].default, Pi2: float = PARAMS["Pi2"].default,
         Pi3: float = PARAMS["Pi3"].default, h: float = 0.1, n_steps: int = 1000) -> TrajectorySuite:
    """The free rigid body with principal moments (I1, I2, I3), Pi0 = (Pi1, Pi2, Pi3), R0 = I."""
    for name, value in (("I1", I1), ("I2", I2), ("I3", I3)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"`{name}` must be a positive number, got {value!r}.")
    Pi0 = np.array([Pi1, Pi2, Pi3], dtype=np.float64)
    if not (np.all(np.isfinite(Pi0)) and np.any(Pi0 != 0)):
        raise ValueError(f"`Pi0` = ({Pi1!r}, {Pi2!r}, {Pi3!r}) must be finite and nonzero.")
    inertia = np.diag([I1, I2, I3])
    euler_solution(inertia, Pi0)  # refuses the separatrix and symmetric bodies now, not mid-run
    problem = _problem(tuple(map(tuple, inertia)))

    def reference(times):
        return attitude(times, inertia, Pi0), body_momentum(times, inertia, Pi0)

    def suite_metrics(times, R, Pi):
        R_ref, Pi_ref = reference(times)
        per_step = {
            "attitude_error": np.asarray(jax.vmap(so3.geodesic_angle)(jnp.asarray(R), jnp.asarray(R_ref))),
            "body_momentum_error": np.linalg.norm(Pi - Pi_ref, axis=1),
            **metrics.invariant_errors(problem.invariants, R, Pi, relative={"energy", "casimir"}),
            "orthogonality_error": np.asarray(jax.vmap(so3.orthogonality_error)(R)),
        }
        summary = {
            "final_attitude_error": float(per_step["attitude_error"][-1]),
            "max_attitude_error": float(per_step["attitude_error"].max()),
            "final_body_momentum_error": float(per_step["body_momentum_error"][-1]),
            "max_body_momentum_error": float(per_step["body_momentum_error"].max()),
            "max_rel_energy_error": float(per_step["energy_error"].max()),
            "max_rel_casimir_error": float(per_step["casimir_error"].max()),
            "max_momentum_map_error": float(per_step["momentum_map_error"].max()),
            "max_orthogonality_error": float(per_step["orthogonality_error"].max()),
        }
        return per_step, summary

    return TrajectorySuite(
        name="rigid_body",
        params={"I1": float(I1), "I2": float(I2), "I3": float(I3), "Pi1": float(Pi1), "Pi2": float(Pi2),
                "Pi3": float(Pi3)},
        problems=(problem,),
        state0=(np.eye(3), Pi0),
        h=h,
        n_steps=n_steps,
        integrators=DEFAULT_INTEGRATORS,
        reference=reference,
        reference_provenance="closed form (suites/rigid_body.py): body momentum by Jacobi elliptic functions, "
                             "attitude by one Gauss-Legendre quadrature of the precession rate; cross-checked "
                             "against reference_data/rigid_body_default.npz (extended-precision GBS)",
        metrics=suite_metrics,
        metric_docs=METRIC_DOCS,
        pose=attitude_pose,
        error_metric="final_body_momentum_error",
    )


def attitude_pose(R):
    """Log pose of the body: at the origin, rotated by R (quaternion in x, y, z, w order)."""
    quat = np.asarray(jax.vmap(so3.matrix_to_quat)(jnp.asarray(R).reshape(-1, 3, 3)))  # (w, x, y, z)
    return np.zeros((len(quat), 1, 3)), quat[:, None, [1, 2, 3, 0]]


_PROBLEMS: dict = {}


def _problem(inertia) -> RigidBodyProblem:
    """One problem object per inertia, so compiled runs are reused across suite builds."""
    if inertia not in _PROBLEMS:
        J = jnp.asarray(inertia)

        def energy(R, Pi):
            return 0.5 * jnp.dot(Pi, jnp.linalg.solve(J, Pi))

        def casimir(R, Pi):
            return jnp.linalg.norm(Pi)

        def momentum_map(R, Pi):
            return R @ Pi

        _PROBLEMS[inertia] = RigidBodyProblem(
            inertia, None, (("energy", energy), ("casimir", casimir), ("momentum_map", momentum_map)),
            name="rigid_body")
    return _PROBLEMS[inertia]


SPEC = SuiteSpec(
    name="rigid_body", doc="free rigid body on SO(3) against the elliptic-function momentum and closed-form attitude",
    make=make, params=PARAMS, integrators=DEFAULT_INTEGRATORS,
    converge_h=HStudy(t_end=10.0, h0=default_h0),
    # --vary nodes: long steps (the body turns by about 0.8 rad per step), 20 of them
    converge_nodes=NodesStudy(h=0.6, n_steps=20, nodes=(3, 16)),
    bench=(BenchCase("lgvi-exp", 0.1, 1000), BenchCase("lgvi-cayley", 0.1, 1000, quick=True),
           BenchCase("rk4-so3", 0.1, 1000, quick=True), BenchCase("spectral-lie-cayley-5", 0.6, 20),
           BenchCase("hp-lie-cayley-2", 0.1, 200)),
)

__all__ = ["PARAMS", "SPEC", "EulerSolution", "attitude", "body_momentum", "euler_solution", "make"]
