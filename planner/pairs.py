r"""The time grid of the clearance conditions (3): pieces, restricted curves, coefficients.

Clearance compares two vehicles at the *same* time t, so pair conditions live on a grid of
normalised time :math:`u = t / t_{\max}` shared by the fleet (:math:`t_{\max}` the longest
:math:`t_i^*`). On a grid piece :math:`[u_0, u_1]` vehicle i is at
:math:`\tau \in [u_0 r_i, u_1 r_i]`, :math:`r_i = t_{\max} / t_i^*`, or held at its goal
once it has arrived; its control points on the piece are :math:`R(\tau_0, \tau_1) P_i`
(de Casteljau restriction), and :math:`\|x_i - x_j\|^2` on the piece is the degree-2N
Bernstein polynomial of the difference (``bernstein.squared_norm_batch``). A pair that needed
a finer grid (tightness splits) keeps its own breaks.

The stop after arrival (:mod:`fleetsync.geometry.braking`): with stop ratios
:math:`k_i = T_i / t_i^*` given, vehicle i brakes on :math:`u \in [1/r_i, (1 + k_i)/r_i]` and is
held at its stop point :math:`b_5` from then on, instead of at its goal. Its control points on a
piece of the stop, :math:`s = (u r_i - 1)/k_i \in [s_0, s_1]`, are
:math:`E_{5 \to N} R_5(s_0, s_1) S_{k_i} P_i` (the stop matrix S of
:func:`fleetsync.geometry.braking.stop_matrix`, elevated to the path's degree N >= 5): linear in
the path's control points, so the clearance (3) applies to the stop exactly as to the path. The
grid is extended past u = 1 to the last stop's end (:func:`stop_breaks`), with the arrivals,
the stops' ends and their midpoints as breaks.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache
from typing import overload

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.braking import stop_matrix
from fleetsync.planner.formulation import restriction

__all__ = [
    "MIN_PIECE",
    "PairTable",
    "near_pairs",
    "pair_index",
    "pair_pieces",
    "pair_table",
    "refine_grid_for_guess",
    "stop_breaks",
    "vehicle_matrix",
    "vehicle_piece",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MIN_PIECE = 1.0 / 512.0  # narrowest pair piece (in normalised time) a split may create
# breaks of the stop grid closer than this (normalised time) are one: the symmetric stops of a
# fleet differ by rounding, and one piece per rounding error multiplied the pair table
_STOP_BREAK_TOL = 1e-9
#: the stop needs the path's degree at least its own (5) to share the pair rows of degree N
STOP_MIN_DEGREE = 5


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


def stop_breaks(durations: FloatArray, stops: FloatArray | None) -> FloatArray:
    """Breaks (normalised time u = t / t_max) of the stops: their starts, ends and midpoints.

    Empty without stops (``stops`` None or all 0); vehicle i with k_i > 0 stops on
    [1/r_i, (1 + k_i)/r_i], r_i = t_max / t_i*.
    """
    if stops is None or not np.any(stops > 0.0):
        return np.zeros(0)
    arrive = durations / float(np.max(durations))
    k = np.asarray(stops)[stops > 0.0]
    a = arrive[stops > 0.0]
    return np.r_[a, a * (1.0 + k), a * (1.0 + 0.5 * k)]


def _with_stops(grid: FloatArray, durations: FloatArray, stops: FloatArray | None) -> FloatArray:
    """The grid with the stop breaks, breaks closer than _STOP_BREAK_TOL merged."""
    extra = stop_breaks(durations, stops)
    if extra.size == 0:
        return grid
    merged = np.unique(np.r_[grid, extra])
    keep = np.r_[True, np.diff(merged) > _STOP_BREAK_TOL]
    return merged[keep]


@lru_cache(maxsize=8192)
def _stop_piece_matrix(degree: int, ratio: float, s0: float, s1: float) -> FloatArray:
    m = (
        bz.elevation_matrix(5, degree - 5)
        @ bz.restriction_matrix(5, s0, s1)
        @ stop_matrix(degree, ratio)
    )
    m.setflags(write=False)
    return m


@lru_cache(maxsize=1024)
def _stopped_matrix(degree: int, ratio: float) -> FloatArray:
    m = np.repeat(stop_matrix(degree, ratio)[5:6], degree + 1, axis=0)
    m.setflags(write=False)
    return m


@lru_cache(maxsize=32)
def _held_matrix(degree: int) -> FloatArray:
    held = np.zeros((degree + 1, degree + 1))
    held[:, degree] = 1.0
    held.setflags(write=False)
    return held


def vehicle_matrix(u0: float, u1: float, ratio: float, stop: float, degree: int) -> FloatArray:
    """M (N+1, N+1) with M P_i the control points of vehicle i on [u0, u1] (module docstring).

    ``ratio`` = t_max / t_i*, ``stop`` = k_i (0: no stop, held at the goal once arrived):
    the path's restriction before the arrival, the stop's piece after it (degree >= 5), the
    stop point once stopped. A piece that straddles a break is clipped to the phase it starts
    in (the grids put every break of a vehicle between pieces).
    """
    a, b = u0 * ratio, u1 * ratio
    if a < 1.0 - 1e-12:
        return restriction(degree, a, min(b, 1.0))
    if stop <= 0.0 or degree < STOP_MIN_DEGREE:
        return _held_matrix(degree)
    s0, s1 = (a - 1.0) / stop, (b - 1.0) / stop
    if s0 >= 1.0 - 1e-9:
        return _stopped_matrix(degree, float(stop))
    return _stop_piece_matrix(degree, float(stop), max(s0, 0.0), min(s1, 1.0))


def _restricted_points(
    points: FloatArray, grid: FloatArray, durations: FloatArray, stops: FloatArray | None
) -> FloatArray:
    """Control points of every vehicle on every pair piece, shape (K, n, N+1, 3)."""
    big_n = points.shape[1] - 1
    ratio = float(np.max(durations)) / durations
    k = np.zeros(points.shape[0]) if stops is None else np.asarray(stops)
    out = np.empty((grid.size - 1, *points.shape))
    for q, (u0, u1) in enumerate(itertools.pairwise(grid)):
        for v in range(points.shape[0]):
            mat = vehicle_matrix(float(u0), float(u1), float(ratio[v]), float(k[v]), big_n)
            out[q, v] = mat @ points[v]
    return out


def _pair_coefficients(restricted: FloatArray, iu: IntArray, ju: IntArray) -> FloatArray:
    """Squared-distance coefficients, shape (K, pairs, 2N+1)."""
    k, _, n1, _ = restricted.shape
    diff = restricted[:, iu] - restricted[:, ju]
    return bz.squared_norm_batch(diff.reshape(-1, n1, 3)).reshape(k, iu.size, -1)


@overload
def pair_index(n: int, i: int, j: int) -> int: ...
@overload
def pair_index(n: int, i: IntArray, j: IntArray) -> IntArray: ...
def pair_index(n: int, i: int | IntArray, j: int | IntArray) -> int | IntArray:
    """Position of pair (i, j), i < j, in ``np.triu_indices(n, 1)`` order (elementwise on arrays)."""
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
    stops: FloatArray | None = None,
    within: float | None = None,
) -> PairTable:
    """The shared grid for most pairs (vectorised), a pair's own grid once it was refined.

    ``stops`` (n,): the stop ratios k_i (module docstring); None or 0 holds a vehicle at its
    goal once it has arrived. Every grid gets the stops' breaks (:func:`stop_breaks`).

    ``within`` (m): the broad phase. Only the shared-grid pieces whose two control-point
    boxes come closer than ``within`` get an entry (:func:`near_pairs`); every curve lies
    in the convex hull of its control points, so a pair left out is at least ``within``
    apart on that piece, and so is anything within ``g`` of either curve at ``within`` - 2g.
    None expands every pair (O(n^2) entries per piece); refined pairs always get theirs.
    """
    iu, ju = np.triu_indices(n, 1)
    ratio = float(np.max(durations)) / durations
    grid = _with_stops(grid, durations, stops)
    restricted = _restricted_points(points, grid, durations, stops)
    keep = np.ones(iu.size, dtype=bool)
    for i, j in pair_grids:
        keep[pair_index(n, i, j)] = False
    if within is None:
        k_idx, q_idx = np.meshgrid(np.arange(grid.size - 1), np.arange(iu.size), indexing="ij")
        mask = np.broadcast_to(keep[None, :], k_idx.shape)
        k_sel, i_sel, j_sel = k_idx[mask], iu[q_idx[mask]], ju[q_idx[mask]]
    else:
        k_sel, i_sel, j_sel = near_pairs(restricted, within)
        shared = keep[pair_index(n, i_sel, j_sel)]
        k_sel, i_sel, j_sel = k_sel[shared], i_sel[shared], j_sel[shared]
    diff = restricted[k_sel, i_sel] - restricted[k_sel, j_sel]
    parts_i, parts_j = [i_sel], [j_sel]
    parts_u0, parts_u1 = [grid[k_sel]], [grid[k_sel + 1]]
    big_n = points.shape[1] - 1
    parts_c = [bz.squared_norm_batch(diff) if diff.size else np.zeros((0, 2 * big_n + 1))]
    for (i, j), g in pair_grids.items():
        g = _with_stops(g, durations, stops)
        parts_c.append(bz.squared_norm_batch(_pair_points(points, g, durations, stops, i, j)))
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


def near_pairs(restricted: FloatArray, within: float) -> tuple[IntArray, IntArray, IntArray]:
    r"""(piece, i, j), i < j, of the pieces where the control-point boxes of i and j lie
    closer than ``within`` (m), in piece-then-pair order.

    ``restricted`` (K, n, N+1, 3): the control points of every vehicle on every piece. The
    boxes' Euclidean distance bounds the curves' from below (convex hull property). A k-d
    tree over the boxes' centres (scipy.spatial.cKDTree) finds the pairs whose centres lie
    within ``within`` + 2 h_max (h the half-diagonal: boxes farther apart cannot come closer
    than ``within``); the exact box distance then decides. O(n log n + candidates) per piece
    instead of n (n - 1) / 2.
    """
    from scipy.spatial import cKDTree

    lo, hi = restricted.min(axis=2), restricted.max(axis=2)  # (K, n, 3)
    centre, half = 0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo, axis=2)
    out_k, out_i, out_j = [], [], []
    for k in range(restricted.shape[0]):
        radius = float(within) + 2.0 * float(half[k].max())
        cand = cKDTree(centre[k]).query_pairs(radius, output_type="ndarray")
        if cand.size == 0:
            continue
        i, j = cand[:, 0], cand[:, 1]
        gap = np.maximum(0.0, np.maximum(lo[k, j] - hi[k, i], lo[k, i] - hi[k, j]))
        near = np.einsum("ij,ij->i", gap, gap) < float(within) ** 2
        order = np.lexsort((j[near], i[near]))
        out_k.append(np.full(int(near.sum()), k))
        out_i.append(i[near][order])
        out_j.append(j[near][order])
    if not out_k:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    return (
        np.concatenate(out_k).astype(np.int64),
        np.concatenate(out_i).astype(np.int64),
        np.concatenate(out_j).astype(np.int64),
    )


def _pair_points(
    points: FloatArray,
    g: FloatArray,
    durations: FloatArray,
    stops: FloatArray | None,
    i: int,
    j: int,
) -> FloatArray:
    """x_i - x_j's control points on every piece of the pair's own grid g, (K, N+1, 3)."""
    big_n = points.shape[1] - 1
    ratio = float(np.max(durations)) / durations
    k = np.zeros(points.shape[0]) if stops is None else np.asarray(stops)
    rows = []
    for u0, u1 in itertools.pairwise(g):
        q = [
            vehicle_matrix(float(u0), float(u1), float(ratio[v]), float(k[v]), big_n) @ points[v]
            for v in (i, j)
        ]
        rows.append(q[0] - q[1])
    return np.array(rows)


def refine_grid_for_guess(
    grid: FloatArray, points: FloatArray, durations: FloatArray, e: float
) -> FloatArray:
    """Bisect pair pieces until the guess meets the coefficient conditions where it can."""
    n = points.shape[0]
    if n < 2:
        return grid
    iu, ju = np.triu_indices(n, 1)
    for _ in range(8):
        coeffs = _pair_coefficients(_restricted_points(points, grid, durations, None), iu, ju)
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
