"""The compiled (numba) adjacency A(t) of a network model, for the closed loop.

Apart from :mod:`fleetsync.coordination.networks` so that the network models (read by a
mission's validation, its metrics and its certificate) do not import numba; that module still
exports both kernels by name, importing this one on first use.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fleetsync.coordination._jit import INTERNAL, TIME_SLACK

__all__ = ["adjacency_core", "adjacency_kernel"]


@njit(cache=True)
def adjacency_kernel(
    schedule_times: NDArray[np.float64],
    schedule_adjacency: NDArray[np.float64],
    range_m: float,
    loss_period_s: float,
    loss_masks: NDArray[np.float64],
    t: float,
    positions: NDArray[np.float64],
) -> NDArray[np.float64]:
    """A(t) = S(t) * [||x_i - x_j|| <= R] * M(floor(t / T_u)) off the diagonal, shape (n, n).

    Parameters are the fields of :class:`CompiledNetwork`, the time t (s) and the positions
    (n, 3) (m) of the vehicles at t. Returns float64 weights (0 or the schedule's weight).
    """
    return adjacency_core(
        schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks, t, positions
    )


@njit(**INTERNAL)
def adjacency_core(
    schedule_times, schedule_adjacency, range_m, loss_period_s, loss_masks, t, positions
):
    """:func:`adjacency_kernel` for compiled callers (no Python wrapper compiled)."""
    n = positions.shape[0]
    if schedule_adjacency.shape[1] != n or loss_masks.shape[1] != n:
        raise ValueError("adjacency_kernel: positions must be (n, 3) for the compiled n")
    n_seg = schedule_adjacency.shape[0]
    seg = 0
    # last segment whose start is <= t (linear scan: schedules are short)
    for s in range(1, n_seg):
        if schedule_times[s] <= t + TIME_SLACK:
            seg = s
        else:
            break
    upd = 0
    if t > 0.0 and loss_period_s < np.inf:
        upd = int(np.floor(t / loss_period_s + TIME_SLACK))
        if upd > loss_masks.shape[0] - 1:
            upd = loss_masks.shape[0] - 1
    r2 = range_m * range_m
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            w = schedule_adjacency[seg, i, j] * loss_masks[upd, i, j]
            if w == 0.0:
                continue
            dx = positions[i, 0] - positions[j, 0]
            dy = positions[i, 1] - positions[j, 1]
            dz = positions[i, 2] - positions[j, 2]
            if dx * dx + dy * dy + dz * dz <= r2:
                out[i, j] = w
    return out
