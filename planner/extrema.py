r"""Certified extrema of the planned curves: speed and acceleration (1a)-(1b), separation (3).

A curve :math:`x_i(t) = \sum_k P_k b_{k,N}(t / t_i^*)` has velocity
:math:`\dot x = (t_i^*)^{-1} \sum_k \Delta P_k b_{k,N-1}` and acceleration
:math:`\ddot x = (t_i^*)^{-2} \sum_k \Delta^2 P_k b_{k,N-2}` (chain rule), so
:math:`\|\dot x\|^2` and :math:`\|\ddot x\|^2` are Bernstein polynomials
(``bernstein.squared_norm_batch``) whose extrema ``bernstein.certified_minimum_batch`` and
``certified_maximum_batch`` enclose by branch and bound. Both ends of every interval are
kept: the sound end (upper bound of a maximum, lower bound of a minimum) proves a limit, the
attained end shows that a point violates one (the diagnosis blames only those).

This is the planner's own check. ``verify.plan_check`` certifies the returned plan again on
its own, with a rounding allowance, and shares only :mod:`fleetsync.geometry.bernstein`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.planner.pairs import pair_table

__all__ = ["DynamicsBounds", "PairMinimum", "dynamics_bounds", "pair_minimum"]

FloatArray = NDArray[np.float64]


def _sqrt0(x: FloatArray) -> FloatArray:
    return np.sqrt(np.maximum(x, 0.0))


@dataclass(frozen=True)
class DynamicsBounds:
    """Certified intervals per vehicle, shape (n,) each.

    The true min_t ||x'(t)|| lies in [speed_min_lower, speed_min_upper] (m/s); the true
    max_t ||x'(t)|| in [speed_max_lower, speed_max_upper] (m/s); the true max_t ||x''(t)||
    in [accel_max_lower, accel_max_upper] (m/s^2).
    """

    speed_min_lower: FloatArray
    speed_min_upper: FloatArray
    speed_max_lower: FloatArray
    speed_max_upper: FloatArray
    accel_max_lower: FloatArray
    accel_max_upper: FloatArray


def dynamics_bounds(points: FloatArray, durations: FloatArray, rel_tol: float) -> DynamicsBounds:
    """Speed and acceleration intervals of curves (n, N+1, 3) of durations (n,) s.

    ``rel_tol`` is the width of the squared-norm intervals relative to the largest squared
    norm coefficient of the batch.
    """
    vel = np.stack([bz.derivative(pt) for pt in points]) / durations[:, None, None]
    acc = np.stack([bz.derivative(v) for v in vel]) / durations[:, None, None]
    v2 = bz.squared_norm_batch(vel)
    a2 = bz.squared_norm_batch(acc)
    v_tol = rel_tol * max(float(v2.max()), 1e-12)
    a_tol = rel_tol * max(float(a2.max()), 1e-12)
    vmin_lo, vmin_hi, _ = bz.certified_minimum_batch(v2, v_tol)
    vmax_lo, vmax_hi, _ = bz.certified_maximum_batch(v2, v_tol)
    amax_lo, amax_hi, _ = bz.certified_maximum_batch(a2, a_tol)
    return DynamicsBounds(
        _sqrt0(vmin_lo),
        _sqrt0(vmin_hi),
        _sqrt0(vmax_lo),
        _sqrt0(vmax_hi),
        _sqrt0(amax_lo),
        _sqrt0(amax_hi),
    )


@dataclass(frozen=True)
class PairMinimum:
    """The least certified separation over every pair: lower <= min_t d <= upper (m)."""

    lower: float
    upper: float
    pair: tuple[int, int]
    t_s: float


def pair_minimum(
    n: int,
    grid: FloatArray,
    pair_grids: dict[tuple[int, int], FloatArray],
    points: FloatArray,
    durations: FloatArray,
    e: float,
) -> PairMinimum:
    """Certified smallest separation of the fleet on the clearance grid (``planner.pairs``).

    Pieces whose coefficient hull exceeds (1.5 E)^2 are bounded by the hull (convex hull
    property); the rest by branch and bound to 1e-7 E^2.
    """
    if n < 2:
        return PairMinimum(math.inf, math.inf, (-1, -1), 0.0)
    table = pair_table(n, grid, pair_grids, points, durations)
    hull = table.coeffs.min(axis=1)
    near = np.flatnonzero(hull < (1.5 * e) ** 2)
    if near.size == 0:
        k = int(np.argmin(hull))
        d = math.sqrt(max(float(hull[k]), 0.0))
        return PairMinimum(d, math.inf, (int(table.i[k]), int(table.j[k])), 0.0)
    lower, upper, tau = bz.certified_minimum_batch(table.coeffs[near], 1e-7 * e**2)
    q = int(np.argmin(lower))
    k = int(near[q])
    return PairMinimum(
        math.sqrt(max(float(lower[q]), 0.0)),
        math.sqrt(max(float(upper[q]), 0.0)),
        (int(table.i[k]), int(table.j[k])),
        float(table.time_at(k, tau[q])),
    )
