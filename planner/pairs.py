r"""The time grid of the clearance conditions (3): pieces, restricted curves, coefficients.

Clearance compares two vehicles at the *same* time t, so pair conditions live on a grid of
normalised time :math:`u = t / t_{\max}` shared by the fleet (:math:`t_{\max}` the longest
:math:`t_i^*`). On a grid piece :math:`[u_0, u_1]` vehicle i is at
:math:`\tau \in [u_0 r_i, u_1 r_i]`, :math:`r_i = t_{\max} / t_i^*`, or held at its goal
once it has arrived; its control points on the piece are :math:`R(\tau_0, \tau_1) P_i`
(de Casteljau restriction), and :math:`\|x_i - x_j\|^2` on the piece is the degree-2N
Bernstein polynomial of the difference (``bernstein.squared_norm_batch``). A pair that needed
a finer grid (tightness splits) keeps its own breaks.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.planner.formulation import restriction

__all__ = [
    "MIN_PIECE",
    "PairTable",
    "pair_index",
    "pair_pieces",
    "pair_table",
    "refine_grid_for_guess",
    "vehicle_piece",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MIN_PIECE = 1.0 / 512.0  # narrowest pair piece (in normalised time) a split may create


def vehicle_piece(u0: float, u1: float, ratio: float) -> tuple[float, float] | None:
    """tau interval of a vehicle on [u0, u1] of normalised time (ratio = t_max / t_i*).

    None once the vehicle has arrived: it is held at its goal.
    """
    if u0 * ratio >= 1.0 - 1e-12:
        return None
    return (u0 * ratio, min(u1 * ratio, 1.0))


def pair_pieces(grid: FloatArray, durations: FloatArray) -> list[list[tuple[float, float] | None]]:
    """Per grid piece and vehicle: its tau interval, or None once it has arrived (held)."""
    ratio = float(np.max(durations)) / durations
    return [
        [vehicle_piece(float(u0), float(u1), float(r)) for r in ratio]
        for u0, u1 in itertools.pairwise(grid)
    ]


def _restricted_points(
    points: FloatArray, pieces: list[list[tuple[float, float] | None]]
) -> FloatArray:
    """Control points of every vehicle on every pair piece, shape (K, n, N+1, 3)."""
    big_n = points.shape[1] - 1
    out = np.empty((len(pieces), *points.shape))
    for k, row in enumerate(pieces):
        for v, piece in enumerate(row):
            if piece is None:
                out[k, v] = points[v, -1]
            else:
                out[k, v] = restriction(big_n, *piece) @ points[v]
    return out


def _pair_coefficients(restricted: FloatArray, iu: IntArray, ju: IntArray) -> FloatArray:
    """Squared-distance coefficients, shape (K, pairs, 2N+1)."""
    k, _, n1, _ = restricted.shape
    diff = restricted[:, iu] - restricted[:, ju]
    return bz.squared_norm_batch(diff.reshape(-1, n1, 3)).reshape(k, iu.size, -1)


def pair_index(n: int, i: int, j: int) -> int:
    """Position of pair (i, j), i < j, in ``np.triu_indices(n, 1)`` order."""
    return i * n - i * (i + 1) // 2 + (j - i - 1)


@dataclass(frozen=True)
class PairTable:
    """Every (pair, piece) of the clearance conditions with its distance coefficients.

    Attributes
    ----------
    i, j : ndarray (entries,)
        The pair, i < j.
    u0, u1 : ndarray (entries,)
        The piece in normalised time.
    coeffs : ndarray (entries, 2N+1)
        Bernstein coefficients of the squared distance on the piece, m^2.
    ratio : ndarray (n,)
        t_max / t_i* per vehicle.
    t_max : float
        The longest duration, s.
    """

    i: IntArray
    j: IntArray
    u0: FloatArray
    u1: FloatArray
    coeffs: FloatArray
    ratio: FloatArray
    t_max: float

    def time_at(self, entry: IntArray | int, tau: FloatArray | float) -> FloatArray:
        """Time (s) of the local parameter tau in [0, 1] on the given entries."""
        return (self.u0[entry] + np.asarray(tau) * (self.u1[entry] - self.u0[entry])) * self.t_max


def pair_table(
    n: int,
    grid: FloatArray,
    pair_grids: dict[tuple[int, int], FloatArray],
    points: FloatArray,
    durations: FloatArray,
) -> PairTable:
    """The shared grid for most pairs (vectorised), a pair's own grid once it was refined."""
    iu, ju = np.triu_indices(n, 1)
    ratio = float(np.max(durations)) / durations
    coeffs = _pair_coefficients(_restricted_points(points, pair_pieces(grid, durations)), iu, ju)
    k_idx, q_idx = np.meshgrid(np.arange(grid.size - 1), np.arange(iu.size), indexing="ij")
    keep = np.ones(iu.size, dtype=bool)
    for i, j in pair_grids:
        keep[pair_index(n, i, j)] = False
    mask = np.broadcast_to(keep[None, :], k_idx.shape)
    parts_i, parts_j = [iu[q_idx[mask]]], [ju[q_idx[mask]]]
    parts_u0, parts_u1 = [grid[k_idx[mask]]], [grid[k_idx[mask] + 1]]
    parts_c = [coeffs[mask]]
    big_n = points.shape[1] - 1
    for (i, j), g in pair_grids.items():
        rows = []
        for u0, u1 in itertools.pairwise(g):
            q = []
            for v in (i, j):
                piece = vehicle_piece(float(u0), float(u1), float(ratio[v]))
                if piece is None:
                    q.append(np.broadcast_to(points[v, -1], points[v].shape))
                else:
                    q.append(restriction(big_n, *piece) @ points[v])
            rows.append(q[0] - q[1])
        parts_c.append(bz.squared_norm_batch(np.array(rows)))
        parts_i.append(np.full(g.size - 1, i))
        parts_j.append(np.full(g.size - 1, j))
        parts_u0.append(g[:-1])
        parts_u1.append(g[1:])
    return PairTable(
        np.concatenate(parts_i),
        np.concatenate(parts_j),
        np.concatenate(parts_u0),
        np.concatenate(parts_u1),
        np.concatenate(parts_c),
        ratio,
        float(np.max(durations)),
    )


def refine_grid_for_guess(
    grid: FloatArray, points: FloatArray, durations: FloatArray, e: float
) -> FloatArray:
    """Bisect pair pieces until the guess meets the coefficient conditions where it can."""
    n = points.shape[0]
    if n < 2:
        return grid
    iu, ju = np.triu_indices(n, 1)
    for _ in range(8):
        pieces = pair_pieces(grid, durations)
        coeffs = _pair_coefficients(_restricted_points(points, pieces), iu, ju)
        hull = coeffs.min(axis=2)
        short = hull < (1.02 * e) ** 2
        if not short.any():
            break
        rows = np.argwhere(short)
        lower, _, _ = bz.certified_minimum_batch(coeffs[short], 1e-6 * e**2)
        fixable = lower >= (1.05 * e) ** 2  # refining can only help where the curve is clear
        split = {int(rows[q, 0]) for q in np.flatnonzero(fixable)}
        split = {k for k in split if grid[k + 1] - grid[k] > 2 * MIN_PIECE}
        if not split:
            break
        mids = [0.5 * (grid[k] + grid[k + 1]) for k in split]
        grid = np.unique(np.r_[grid, mids])
    return grid
