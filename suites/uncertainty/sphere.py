"""Attitude uncertainty drawn on the sphere: where each body axis points (Lee, Leok & McClamroch 2008,
"Global symplectic uncertainty propagation on SO(3)", CDC, Fig. 2; seed 000, "attitude uncertainty on a
sphere").

The density of the direction r = R e_i of body axis i is the fibre average

    p_i(r) = (1 / 2 pi) int_0^{2 pi} p(R_r exp(theta e_i^)) d theta,    R_r e_i = r,

a density on S^2 w.r.t. the normalized area measure.  It is computed in coefficient space: with a fixed
rotation P_i taking e3 to e_i, R_r exp(theta e_i^) = (R_r P_i) exp(theta e3^) P_i^T, so p_i is the average
over gamma of g(R) = p(R P_i^T) (coefficients by ``so3_harmonic.right_translates``) at R = Rz(phi) Ry(theta)
for r = (sin theta cos phi, sin theta sin phi, cos theta); averaging over gamma keeps the n = 0 coefficients,
so p_i is one evaluation per direction (tests/test_uncertainty_so3.py checks it against the fibre average by
quadrature).  The picture
colours a white sphere by (1 - c2 - c3, 1 - c1 - c3, 1 - c1 - c2) with c_i = p_i / max p_i (clipped to
[0, 1]): axis 1 red, axis 2 green, axis 3 blue.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from suites.uncertainty import so3_harmonic

__all__ = ["axis_density", "cap_probability", "colours", "sphere_grid", "write_png"]


def sphere_grid(n_lat: int = 48, n_lon: int = 96) -> np.ndarray:
    """Unit vectors (n_lat, n_lon, 3) at cell centres in colatitude and longitude."""
    theta = np.pi * (np.arange(n_lat) + 0.5) / n_lat
    phi = 2 * np.pi * np.arange(n_lon) / n_lon
    T, P = np.meshgrid(theta, phi, indexing="ij")
    return np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)


# P_i with P_i e3 = e_i: Ry(pi / 2), Rx(-pi / 2), I
_AXIS_FRAMES = (np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]), np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]), np.eye(3))


def axis_density(flmn, axis: int, directions, eps: float = so3_harmonic.NUFFT_TOLERANCE) -> np.ndarray:
    """p_axis at unit vectors ``directions`` (..., 3) of the density with coefficients flmn (module docstring),
    evaluated to relative tolerance ``eps``."""
    if axis not in (0, 1, 2):
        raise ValueError(f"`axis` must be 0, 1 or 2, got {axis!r}.")
    L = np.asarray(flmn).shape[1]
    translated = so3_harmonic.right_translates(flmn, rep=_axis_representation(axis, L))
    fibre_mean = np.zeros_like(translated)
    fibre_mean[L - 1] = translated[L - 1]  # n = 0
    r = np.asarray(directions, dtype=np.float64)
    r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    phi, theta = np.arctan2(r[..., 1], r[..., 0]), np.arccos(np.clip(r[..., 2], -1.0, 1.0))
    return so3_harmonic.evaluate(fibre_mean, so3_harmonic.euler_to_matrix(phi, theta, np.zeros_like(phi)), eps)


@cache
def _axis_representation(axis: int, L: int) -> np.ndarray:
    return so3_harmonic.representation(_AXIS_FRAMES[axis][None], L)


def _frame(centre) -> np.ndarray:
    """A rotation whose third column is the unit vector ``centre``."""
    c = np.asarray(centre, dtype=np.float64) / np.linalg.norm(centre)
    u = np.cross(np.eye(3)[np.argmin(np.abs(c))], c)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(c, u), c], axis=1)


def cap_probability(flmn, axis: int, centre, radius: float, n_radial: int = 32, n_azimuth: int = 64,
                    eps: float = 1e-10) -> float:
    """P(angle(R e_axis, centre) < radius) = int_cap p_axis dA / (4 pi): Gauss-Legendre in cos(psi) over
    [cos(radius), 1], trapezoid in azimuth; the density evaluated to relative tolerance ``eps``."""
    x, w = np.polynomial.legendre.leggauss(n_radial)
    lo = np.cos(radius)
    cos_psi = (1 - lo) / 2 * x + (1 + lo) / 2
    sin_psi = np.sqrt(1 - cos_psi**2)
    phi = 2 * np.pi * np.arange(n_azimuth) / n_azimuth
    frame = _frame(centre)
    local = np.stack([sin_psi[:, None] * np.cos(phi), sin_psi[:, None] * np.sin(phi),
                      np.broadcast_to(cos_psi[:, None], (n_radial, n_azimuth))], -1)
    p = axis_density(flmn, axis, local @ frame.T, eps)
    return float(np.sum(w[:, None] * p) * (1 - lo) / 2 * (2 * np.pi / n_azimuth) / (4 * np.pi))


def colours(densities) -> np.ndarray:
    """RGB in [0, 1] from the three axis densities (3, ...): white where none is, red/green/blue blobs."""
    c = np.stack([d / d.max() if d.max() > 0 else d for d in np.asarray(densities)])
    c = np.clip(c, 0.0, 1.0)
    return np.clip(np.stack([1 - c[1] - c[2], 1 - c[0] - c[2], 1 - c[0] - c[1]], -1), 0.0, 1.0)


def write_png(path, frames, times, title: str = "", key=()) -> None:
    """One row of spheres, one per frame: ``frames`` are RGB arrays on ``sphere_grid``'s (n_lat, n_lon); ``key``
    pairs (label, RGB in 0..255) for the colour key below them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(3 * len(frames), 3.3))
    for k, (rgb, t) in enumerate(zip(frames, times)):
        ax = fig.add_subplot(1, len(frames), k + 1, projection="3d")
        n_lat, n_lon = rgb.shape[:2]
        theta = np.linspace(0, np.pi, n_lat + 1)
        phi = np.linspace(0, 2 * np.pi, n_lon + 1)
        T, P = np.meshgrid(theta, phi, indexing="ij")
        ax.plot_surface(np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T), facecolors=rgb, rstride=1,
                        cstride=1, linewidth=0, antialiased=False, shade=False)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        ax.view_init(elev=20, azim=30)
        ax.set_title(f"t = {t:g}", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    if key:
        from matplotlib.patches import Patch

        fig.legend(handles=[Patch(color=np.asarray(rgb) / 255, label=label) for label, rgb in key],
                   loc="lower center", ncol=len(key), fontsize=8, frameon=False)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
