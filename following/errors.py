r"""Path-following error x_PF = [e_x; e_v; e_R] of (11), and the SO(3) maps it uses.

.. math::
    e_x = x_d - x \ (8), \qquad e_v = \dot x_d - \dot x \ (9), \qquad
    e_R = \tfrac12 (R_d^T R - R^T R_d)^\vee \ (10)

The kernels compute these inline (:func:`fleetsync.following.controller.geometric_control_kernel` returns
x_PF); the functions here are the plain numpy form for analysis, logs and tests.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["attitude_error", "hat", "path_following_error", "vee"]


def hat(w: ArrayLike) -> NDArray[np.float64]:
    """hat map R^3 -> so(3): hat(w) u = w x u; w (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    if w.shape[-1:] != (3,):
        raise ValueError(f"w must have a last axis of 3, got {w.shape}")
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def vee(s: ArrayLike) -> NDArray[np.float64]:
    """vee map so(3) -> R^3, the inverse of :func:`hat`; (..., 3, 3) -> (..., 3)."""
    s = np.asarray(s, dtype=float)
    if s.shape[-2:] != (3, 3):
        raise ValueError(f"s must end in (3, 3), got {s.shape}")
    return np.stack([s[..., 2, 1], s[..., 0, 2], s[..., 1, 0]], axis=-1)


def attitude_error(R: ArrayLike, R_d: ArrayLike) -> NDArray[np.float64]:
    """e_R = 1/2 (R_d^T R - R^T R_d)^vee (10); (..., 3, 3) pairs -> (..., 3).

    For R = R_d exp(theta hat(u)) it is sin(theta) u: zero at R = R_d, largest at 90 deg.
    """
    R = np.asarray(R, dtype=float)
    R_d = np.asarray(R_d, dtype=float)
    if R.shape[-2:] != (3, 3) or R_d.shape[-2:] != (3, 3):
        raise ValueError(f"R and R_d must end in (3, 3), got {R.shape} and {R_d.shape}")
    m = np.swapaxes(R_d, -1, -2) @ R
    return 0.5 * vee(m - np.swapaxes(m, -1, -2))


def path_following_error(
    x: ArrayLike, v: ArrayLike, R: ArrayLike, x_d: ArrayLike, xdot_d: ArrayLike, R_d: ArrayLike
) -> NDArray[np.float64]:
    """x_PF,i = [e_x; e_v; e_R] (11) for every vehicle, shape (n, 9).

    Parameters
    ----------
    x, v : array_like (n, 3)
        Actual position (m) and velocity (m/s).
    R : array_like (n, 3, 3)
        Actual attitude.
    x_d, xdot_d : array_like (n, 3)
        Desired position and velocity x_d,i(gamma_i(t)), d/dt of it.
    R_d : array_like (n, 3, 3)
        Desired attitude (the controller's R_c).
    """
    x, v, x_d, xdot_d = (np.asarray(a, dtype=float) for a in (x, v, x_d, xdot_d))
    for name, a in (("x", x), ("v", v), ("x_d", x_d), ("xdot_d", xdot_d)):
        if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] != x.shape[0]:
            raise ValueError(f"{name} must have shape (n, 3) with n = {x.shape[0]}, got {a.shape}")
    e_r = attitude_error(R, R_d)
    if e_r.shape != x.shape:
        raise ValueError(f"R and R_d must have shape ({x.shape[0]}, 3, 3)")
    return np.hstack([x_d - x, xdot_d - v, e_r])
