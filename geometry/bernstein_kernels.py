"""The compiled (numba) Bernstein kernels of the simulator's hot loop.

Apart from :mod:`fleetsync.geometry.bernstein` so that importing the algebra (every command,
``fleetsync validate`` included) does not import numba: only the closed loop, which compiles
or calls these kernels, does. :mod:`fleetsync.geometry.bernstein` still exports them by name
(``bernstein.evaluate_kernel`` ...), importing this module on first use.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numba import njit

__all__ = [
    "evaluate_core",
    "evaluate_into",
    "evaluate_kernel",
    "trajectory_state_core",
    "trajectory_state_into",
    "trajectory_state_kernel",
]

#: njit's keywords as a dict: Any, since numba takes internal options (``no_cpython_wrapper``,
#: ``no_cfunc_wrapper``) that its stubs do not list among njit's keywords
NjitOptions: TypeAlias = dict[str, Any]

# Options of a kernel that only compiled code calls: no Python or C wrapper is generated (and
# optimised again in every caller that links it); see ``following._so3.INTERNAL``.
_CORE: NjitOptions = {"cache": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}


@njit(cache=True)
def evaluate_kernel(coeffs: np.ndarray, tau: float) -> np.ndarray:  # pragma: no cover - compiled
    """de Casteljau evaluation of a curve in R^3, compiled for the simulator's hot loop.

    The entry from Python of :func:`evaluate_core`, which compiled callers call.

    Parameters
    ----------
    coeffs : ndarray, shape (N+1, 3), float64, C-contiguous
    tau : float

    Returns
    -------
    ndarray, shape (3,)
    """
    return evaluate_core(coeffs, tau)


@njit(**_CORE)
def evaluate_core(coeffs, tau):  # pragma: no cover - compiled
    """:func:`evaluate_kernel`, without the Python wrapper."""
    out = np.empty(3)
    evaluate_into(coeffs, tau, np.empty((coeffs.shape[0], 3)), out)
    return out


@njit(**_CORE)
def evaluate_into(coeffs, tau, work, out):  # pragma: no cover - compiled
    """:func:`evaluate_core` into ``out`` (3,), with ``work`` (>= N+1, 3) as its scratch.

    No array is allocated: the closed loop evaluates every vehicle's path at every step, and
    the two arrays each call of :func:`evaluate_core` allocates were a third of the loop's
    reference work at 256 vehicles.
    """
    n1 = coeffs.shape[0]
    for k in range(n1):
        for d in range(3):
            work[k, d] = coeffs[k, d]
    s = 1.0 - tau
    for r in range(1, n1):
        for k in range(n1 - r):
            for d in range(3):
                work[k, d] = s * work[k, d] + tau * work[k + 1, d]
    for d in range(3):
        out[d] = work[0, d]


@njit(cache=True)
def trajectory_state_kernel(
    breaks: np.ndarray, control_points: np.ndarray, t: float
) -> np.ndarray:  # pragma: no cover - compiled
    r"""Position, velocity and acceleration of a piecewise Bezier trajectory at time t (compiled).

    One de Casteljau pass gives all three: with the last three intermediate points
    :math:`q_0, q_1, q_2` (level N-2) and the last two :math:`r_0, r_1` (level N-1) on a
    piece of length h, :math:`\dot x = N (r_1 - r_0)/h` and
    :math:`\ddot x = N(N-1)(q_2 - 2 q_1 + q_0)/h^2` (chain rule d/dt = (1/h) d/dtau).
    Outside [0, duration] the position is held at the start or goal and the derivatives
    are zero, as in ``Trajectory.evaluate``. The entry from Python of
    :func:`trajectory_state_core`, which compiled callers call.

    Parameters
    ----------
    breaks : ndarray, shape (K+1,), breaks[0] == 0, increasing
    control_points : ndarray, shape (K, N+1, 3)
    t : float, seconds

    Returns
    -------
    ndarray, shape (3, 3): rows position (m), velocity (m/s), acceleration (m/s^2).
    """
    return trajectory_state_core(breaks, control_points, t)


@njit(**_CORE)
def trajectory_state_core(breaks, control_points, t):  # pragma: no cover - compiled
    """:func:`trajectory_state_kernel`, without the Python wrapper."""
    out = np.empty((3, 3))
    trajectory_state_into(breaks, control_points, t, np.empty((control_points.shape[1], 3)), out)
    return out


@njit(**_CORE)
def trajectory_state_into(breaks, control_points, t, work, out):  # pragma: no cover - compiled
    """:func:`trajectory_state_core` into rows 0-2 of ``out`` (>= 3, 3), with ``work``
    (>= N+1, 3) as its scratch: no array is allocated (:func:`evaluate_into`)."""
    n_pieces = control_points.shape[0]
    n1 = control_points.shape[1]
    n = n1 - 1
    for row in range(3):
        for d in range(3):
            out[row, d] = 0.0
    if t < breaks[0]:
        for d in range(3):
            out[0, d] = control_points[0, 0, d]
        return
    if t > breaks[n_pieces]:
        for d in range(3):
            out[0, d] = control_points[n_pieces - 1, n, d]
        return
    k = 0
    while k < n_pieces - 1 and t >= breaks[k + 1]:
        k += 1
    h = breaks[k + 1] - breaks[k]
    tau = (t - breaks[k]) / h
    if tau > 1.0:
        tau = 1.0
    s = 1.0 - tau
    b = work
    for j in range(n1):
        for d in range(3):
            b[j, d] = control_points[k, j, d]
    for r in range(1, n1):
        if r == n - 1:
            for d in range(3):
                out[2, d] = n * (n - 1) * (b[2, d] - 2.0 * b[1, d] + b[0, d]) / (h * h)
        if r == n:
            for d in range(3):
                out[1, d] = n * (b[1, d] - b[0, d]) / h
        for j in range(n1 - r):
            for d in range(3):
                b[j, d] = s * b[j, d] + tau * b[j + 1, d]
    for d in range(3):
        out[0, d] = b[0, d]
