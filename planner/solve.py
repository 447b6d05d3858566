r"""Problem 1 with CasADi and IPOPT: certified Bernstein conditions in lazy trust-region rounds.

The decision variables are the free control points of every vehicle's Bezier curve and, when
it is free, the final time (:mod:`planner.formulation`). Every condition is a sufficient
condition on Bernstein coefficients of the squared speed, acceleration and distance
polynomials on de Casteljau pieces, with exact structured derivatives
(:mod:`planner.constraints`). A round is:

1. *prune*: every control-point coordinate may move at most :math:`\Delta` (the trust
   radius) in this round, so a curve point moves at most :math:`\sqrt{d}\,\Delta` (d free
   axes) and a pair's distance changes by at most :math:`2\sqrt{d}\,\Delta`. A pair piece
   whose certified lower bound (the coefficient hull) exceeds :math:`E + 2\sqrt{d}\,\Delta`
   cannot come within E and gets no rows; likewise an obstacle piece whose control-point box
   grown by :math:`\Delta` keeps the clearance (``box_distance``). Every round's solution
   therefore meets every clearance, not only the ones with rows;
2. *solve* the NLP with IPOPT (warm-started from the previous round's point);
3. *check* with the certified extrema of :mod:`planner.bernstein`: vehicles whose speed or
   acceleration leaves its limits get speed and acceleration rows; a clearance piece that
   binds while its true minimum stays above :math:`E (1 + \text{tightness\_tol})` is split at
   its minimiser (the closest approach becomes a break, where the coefficient is the value
   itself), so the plan tightens toward E;
4. *repeat* while the trust region binds (re-centred at the new point) or a check added rows.

With a free final time, t* is held at its initial value (a generous pace, see
:func:`planner.initial_guess.initial_t_final`) until a round ends with every row met, and is
free from the next round on (at once if a held round fails). From the infeasible initial
guess, rounds that move the control points and t* together made IPOPT's multipliers and
Hessian regularisation blow up (dual infeasibility ~1e10, ~1e8 regularisation, 0.3-1.7 s per
iteration on 20 vehicles); with t* held the early rounds are fixed-time rounds (~0.03 s per
iteration), and t* is then optimised from a feasible point. Only the path to the optimum
changes: every row, check and certificate is the same.

The initial guess (:mod:`planner.initial_guess`) bends the straight lines into a consistent
roundabout; the pair grid is bisected until the guess itself meets the coefficient
conditions of the pairs that start close, so IPOPT starts feasible. Limits carry a relative
planning margin (settings.margin) so that a certificate with its interval width still
proves the plan.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner import bernstein as bz
from planner.constraints import (
    LinearBlock,
    NlpStructure,
    SquaredNormBatch,
    SquaredNormBlock,
    assemble,
    build_solver,
)
from planner.diagnosis import LIMIT_STATUSES, NAMES, Violation, diagnose, pre_check
from planner.formulation import Layout, restriction
from planner.initial_guess import initial_guess, initial_t_final
from planner.plan import Plan, SolverStats
from planner.problem import PlanningInfeasible, PlanningProblem
from planner.trajectory import Trajectory

__all__ = ["ipopt_options", "plan"]

FloatArray = NDArray[np.float64]

_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_MIN_PIECE = 1.0 / 512.0  # narrowest pair piece (in normalised time) a split may create
_MAX_REFINE_ROUNDS = 4
_MAX_ESCALATIONS = 3
# later rounds start from the previous round's primal and dual point
_WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-4,
}


def ipopt_options(problem: PlanningProblem) -> dict[str, Any]:
    """nlpsol options for IPOPT (exact Hessian; MUMPS with AMD ordering, measured fastest here)."""
    s = problem.settings
    return {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.hessian_approximation": "exact",
        "ipopt.linear_solver": "mumps",
        # AMD ordering and no MUMPS scaling: the rows are already normalised, and on the
        # saddle-point systems of these NLPs this halves the factorisation time (measured)
        "ipopt.mumps_pivot_order": 0,
        "ipopt.mumps_permuting_scaling": 0,
        "ipopt.mumps_scaling": 0,
        "ipopt.mumps_mem_percent": 100,
        "ipopt.mu_strategy": "adaptive",
        "ipopt.tol": s.ipopt_tol,
        "ipopt.constr_viol_tol": 1e-9,
        "ipopt.acceptable_tol": 1e-5,
        "ipopt.acceptable_constr_viol_tol": 1e-9,
        "ipopt.max_iter": s.ipopt_max_iter,
        "ipopt.max_wall_time": s.max_wall_time_s,
        # fewer refactorisations when the Hessian of these non-convex rows needs a shift
        "ipopt.perturb_inc_fact_first": 10.0,
        "ipopt.perturb_inc_fact": 10.0,
        "ipopt.max_hessian_perturbation": 1e10,
    }


@dataclass(frozen=True)
class _Limits:
    """Planning limits: the desired limits tightened by the margin."""

    clearance: float
    v_lo: FloatArray
    v_hi: FloatArray
    a_hi: FloatArray
    obstacle_clearance: float

    @classmethod
    def of(cls, p: PlanningProblem) -> _Limits:
        m = p.settings.margin
        return cls(
            p.clearance * (1.0 + m),
            np.asarray(p.v_min) * (1.0 + m),
            np.asarray(p.v_max) * (1.0 - m),
            np.asarray(p.a_max) * (1.0 - m),
            p.obstacle_clearance * (1.0 + m) + m * p.clearance,
        )


@dataclass
class _State:
    """What changes between rounds."""

    grid: FloatArray  # shared pair grid breaks in normalised time u = t / t_max
    pair_grids: dict[tuple[int, int], FloatArray]  # pairs refined beyond the shared grid
    vehicle_grid: list[FloatArray]  # per vehicle, tau breaks for speed and acceleration
    obstacle_grid: list[FloatArray]  # per vehicle, tau breaks for the obstacle conditions
    dynamics_on: NDArray[np.bool_]  # vehicles with speed and acceleration rows
    delta: float  # trust radius, m
    time_step: float = 0.1  # relative trust radius of t* (only when curves depend on it)
    multipliers: dict[tuple, FloatArray] = field(default_factory=dict)
    refine_rounds: int = 0
    uncapped: bool = False
    time_frozen: bool = False  # free t* held at its value until a round ends feasible


# --------------------------------------------------------------------------- numeric pieces


def _bisect(breaks: FloatArray) -> FloatArray:
    """Every piece split in two."""
    return np.unique(np.r_[breaks, 0.5 * (breaks[:-1] + breaks[1:])])


def _vehicle_piece(u0: float, u1: float, ratio: float) -> tuple[float, float] | None:
    """tau interval of a vehicle on [u0, u1] of normalised time (ratio = t_max / t_i*)."""
    if u0 * ratio >= 1.0 - 1e-12:
        return None  # arrived: held at the goal
    return (u0 * ratio, min(u1 * ratio, 1.0))


def _pair_pieces(grid: FloatArray, durations: FloatArray) -> list[list[tuple[float, float] | None]]:
    """Per grid piece and vehicle: its tau interval, or None once it has arrived (held)."""
    ratio = float(np.max(durations)) / durations
    return [
        [_vehicle_piece(float(u0), float(u1), float(r)) for r in ratio]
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


def _pair_coefficients(
    restricted: FloatArray, iu: NDArray[np.int64], ju: NDArray[np.int64]
) -> FloatArray:
    """Squared-distance coefficients, shape (K, pairs, 2N+1)."""
    k, _, n1, _ = restricted.shape
    diff = restricted[:, iu] - restricted[:, ju]
    return bz.squared_norm_batch(diff.reshape(-1, n1, 3)).reshape(k, iu.size, -1)


@dataclass(frozen=True)
class _PairTable:
    """Every (pair, piece) of the clearance conditions with its distance coefficients."""

    i: NDArray[np.int64]
    j: NDArray[np.int64]
    u0: FloatArray
    u1: FloatArray
    coeffs: FloatArray  # (entries, 2N+1), squared distance on the piece
    ratio: FloatArray  # t_max / t_i* per vehicle
    t_max: float


def _pair_table(
    n: int,
    grid: FloatArray,
    pair_grids: dict[tuple[int, int], FloatArray],
    points: FloatArray,
    durations: FloatArray,
) -> _PairTable:
    """The shared grid for most pairs (vectorised), a pair's own grid once it was refined."""
    iu, ju = np.triu_indices(n, 1)
    ratio = float(np.max(durations)) / durations
    coeffs = _pair_coefficients(_restricted_points(points, _pair_pieces(grid, durations)), iu, ju)
    k_idx, q_idx = np.meshgrid(np.arange(grid.size - 1), np.arange(iu.size), indexing="ij")
    keep = np.ones(iu.size, dtype=bool)
    for i, j in pair_grids:
        keep[i * n - i * (i + 1) // 2 + (j - i - 1)] = False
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
                piece = _vehicle_piece(float(u0), float(u1), float(ratio[v]))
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
    return _PairTable(
        np.concatenate(parts_i),
        np.concatenate(parts_j),
        np.concatenate(parts_u0),
        np.concatenate(parts_u1),
        np.concatenate(parts_c),
        ratio,
        float(np.max(durations)),
    )


def _refine_grid_for_guess(
    layout: Layout, grid: FloatArray, points: FloatArray, durations: FloatArray, e: float
) -> FloatArray:
    """Bisect pair pieces until the guess meets the coefficient conditions where it can."""
    n = layout.n
    if n < 2:
        return grid
    iu, ju = np.triu_indices(n, 1)
    for _ in range(8):
        pieces = _pair_pieces(grid, durations)
        coeffs = _pair_coefficients(_restricted_points(points, pieces), iu, ju)
        hull = coeffs.min(axis=2)
        short = hull < (1.02 * e) ** 2
        if not short.any():
            break
        rows = np.argwhere(short)
        lower, _, _ = bz.certified_minimum_batch(coeffs[short], 1e-6 * e**2)
        fixable = lower >= (1.05 * e) ** 2  # refining can only help where the curve is clear
        split = {int(rows[q, 0]) for q in np.flatnonzero(fixable)}
        split = {k for k in split if grid[k + 1] - grid[k] > 2 * _MIN_PIECE}
        if not split:
            break
        mids = [0.5 * (grid[k] + grid[k + 1]) for k in split]
        grid = np.unique(np.r_[grid, mids])
    return grid


# --------------------------------------------------------------------------- blocks


def _blocks(
    p: PlanningProblem,
    layout: Layout,
    state: _State,
    lim: _Limits,
    points: FloatArray,
    durations: FloatArray,
    move: FloatArray,
) -> tuple[list[SquaredNormBlock | SquaredNormBatch | LinearBlock], int]:
    """All condition blocks of one round, after trust-region pruning; and the pair count.

    ``move`` (n, 3) bounds how far each vehicle's curve can move per axis in the round (m).
    """
    n = layout.n
    reach = np.linalg.norm(move, axis=1)
    blocks: list[SquaredNormBlock | SquaredNormBatch | LinearBlock] = []
    pairs_with_rows: set[tuple[int, int]] = set()
    if n > 1:
        table = _pair_table(n, state.grid, state.pair_grids, points, durations)
        hull = table.coeffs.min(axis=1)
        keys, i_idx, j_idx, mats_i, mats_j = [], [], [], [], []
        held = layout.held_matrix()
        fixed = layout.determined
        limit = (lim.clearance + reach[table.i] + reach[table.j]) ** 2
        for e in np.flatnonzero(hull < limit):
            i, j = int(table.i[e]), int(table.j[e])
            u0, u1 = float(table.u0[e]), float(table.u1[e])
            pi = _vehicle_piece(u0, u1, float(table.ratio[i]))
            pj = _vehicle_piece(u0, u1, float(table.ratio[j]))
            if pi is None and pj is None:
                continue  # both at their goals: checked before the solve
            if fixed[i] and fixed[j]:
                continue  # two fixed curves: constant, checked before the solve
            keys.append(("pair", i, j, u0, u1))
            i_idx.append(i)
            j_idx.append(j)
            mats_i.append(held if pi is None else restriction(layout.N, *pi))
            mats_j.append(held if pj is None else restriction(layout.N, *pj))
            pairs_with_rows.add((i, j))
        if keys:
            blocks.append(
                layout.pair_batch(
                    keys,
                    np.array(i_idx),
                    np.array(j_idx),
                    np.array(mats_i),
                    np.array(mats_j),
                    lim.clearance,
                )
            )
    for i in np.flatnonzero(state.dynamics_on & ~layout.determined):
        g = state.vehicle_grid[i]
        for t0, t1 in itertools.pairwise(g):
            piece = (float(t0), float(t1))
            blocks += layout.speed_blocks(
                ("speed", int(i), *piece), int(i), piece, float(lim.v_lo[i]), float(lim.v_hi[i])
            )
            blocks.append(
                layout.accel_block(("accel", int(i), *piece), int(i), piece, float(lim.a_hi[i]))
            )
    if p.obstacles:
        blocks += _obstacle_blocks(p, layout, state, lim, points, move)
    blocks += layout.geofence_blocks()
    if layout.free_time:
        blocks.append(layout.time_definition_block())
    return blocks, len(pairs_with_rows)


def _obstacle_blocks(
    p: PlanningProblem,
    layout: Layout,
    state: _State,
    lim: _Limits,
    points: FloatArray,
    move: FloatArray,
) -> list[SquaredNormBlock | SquaredNormBatch | LinearBlock]:
    out: list[SquaredNormBlock | SquaredNormBatch | LinearBlock] = []
    big_n = layout.N
    for i in map(int, np.flatnonzero(~layout.determined)):
        g = state.obstacle_grid[i]
        for t0, t1 in itertools.pairwise(g):
            piece = (float(t0), float(t1))
            q = restriction(big_n, *piece) @ points[i]
            lo, hi = q.min(axis=0) - move[i], q.max(axis=0) + move[i]
            for k, ob in enumerate(p.obstacles):
                if float(ob.box_distance(lo[None], hi[None])[0]) >= lim.obstacle_clearance:
                    continue  # cannot reach the obstacle within the trust region
                mode = layout.obstacle_mode(ob, q, lim.obstacle_clearance)
                key = ("obstacle", i, k, *piece, *mode)
                out.append(layout.obstacle_block(key, i, piece, ob, mode, lim.obstacle_clearance))
    return out


def _steps(layout: Layout, state: _State, z: FloatArray) -> FloatArray:
    """Trust region per entry of z: delta for positions; t* only where curves depend on it."""
    step = np.full(layout.nz, np.inf)
    step[: layout.n_position] = state.delta / layout.scale
    if layout.free_time and layout.time_moves_points():
        step[layout.i_t] = state.time_step * abs(z[layout.i_t])
        step[layout.i_s] = 2.0 * state.time_step * abs(z[layout.i_s])
    return step


def _binds(
    z: FloatArray, z_new: FloatArray, step: FloatArray, lo: FloatArray, hi: FloatArray
) -> bool:
    """Did some entry stop at its trust-region bound (and not at its own bound)?"""
    finite = np.isfinite(step)
    at_step = np.abs(z_new[finite] - z[finite]) > 0.999 * step[finite]
    own = (np.abs(z_new[finite] - lo[finite]) < 1e-9) | (np.abs(z_new[finite] - hi[finite]) < 1e-9)
    return bool(np.any(at_step & ~own))


# --------------------------------------------------------------------------- checks


def _dynamics_extrema(
    points: FloatArray, durations: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Certified bounds per vehicle: (speed max upper, speed min lower, accel max upper)."""
    vel = np.stack([bz.derivative(pt) for pt in points]) / durations[:, None, None]
    acc = np.stack([bz.derivative(v) for v in vel]) / durations[:, None, None]
    v2 = bz.squared_norm_batch(vel)
    a2 = bz.squared_norm_batch(acc)
    _, v_up, _ = bz.certified_maximum_batch(v2, 1e-6 * max(float(v2.max()), 1e-12))
    v_lo, _, _ = bz.certified_minimum_batch(v2, 1e-6 * max(float(v2.max()), 1e-12))
    _, a_up, _ = bz.certified_maximum_batch(a2, 1e-6 * max(float(a2.max()), 1e-12))
    return np.sqrt(np.maximum(v_up, 0)), np.sqrt(np.maximum(v_lo, 0)), np.sqrt(np.maximum(a_up, 0))


def _needs_dynamics(
    points: FloatArray, durations: FloatArray, lim: _Limits, slack: float
) -> NDArray[np.bool_]:
    """Vehicles whose certified speed or acceleration comes within ``slack`` of a limit."""
    v_up, v_low, a_up = _dynamics_extrema(points, durations)
    return (
        (v_up > slack * lim.v_hi)
        | ((lim.v_lo > 0) & (v_low < lim.v_lo / slack))
        | (a_up > slack * lim.a_hi)
    )


def _pair_minima(
    n: int,
    state: _State,
    points: FloatArray,
    durations: FloatArray,
    e: float,
) -> tuple[float, tuple[int, int], float]:
    """Certified lower bound of the smallest separation over all pairs: (m, pair, t_s)."""
    if n < 2:
        return math.inf, (-1, -1), 0.0
    table = _pair_table(n, state.grid, state.pair_grids, points, durations)
    hull = table.coeffs.min(axis=1)
    near = np.flatnonzero(hull < (1.5 * e) ** 2)
    if near.size == 0:
        k = int(np.argmin(hull))
        return math.sqrt(max(hull[k], 0.0)), (int(table.i[k]), int(table.j[k])), 0.0
    lower, _, tau = bz.certified_minimum_batch(table.coeffs[near], 1e-7 * e**2)
    q = int(np.argmin(lower))
    k = int(near[q])
    u = table.u0[k] + tau[q] * (table.u1[k] - table.u0[k])
    return math.sqrt(max(lower[q], 0.0)), (int(table.i[k]), int(table.j[k])), float(u * table.t_max)


def _tightness_splits(
    n: int,
    st: NlpStructure,
    g: FloatArray,
    state: _State,
    points: FloatArray,
    durations: FloatArray,
    lim: _Limits,
    tol: float,
) -> dict[tuple[int, int], FloatArray]:
    """Refined grids of the pairs whose binding clearance pieces are not yet tight.

    A piece is split at the minimiser of its distance, which becomes a break: there the
    coefficient is the value itself, so the condition is exact at the closest approach.
    """
    binding = set()
    for b, key in enumerate(st.keys):
        if key[0] == "pair" and float(np.min(g[st.rows_of(b)])) <= 1.0 + 1e-4:
            binding.add((int(key[1]), int(key[2]), float(key[3]), float(key[4])))
    if not binding:
        return {}
    table = _pair_table(n, state.grid, state.pair_grids, points, durations)
    rows = [
        e
        for e in range(table.i.size)
        if (int(table.i[e]), int(table.j[e]), float(table.u0[e]), float(table.u1[e])) in binding
    ]
    if not rows:
        return {}
    lower, _, tau = bz.certified_minimum_batch(table.coeffs[rows], 1e-7 * lim.clearance**2)
    out: dict[tuple[int, int], FloatArray] = {}
    for e, lo, t in zip(rows, lower, tau, strict=True):
        width = float(table.u1[e] - table.u0[e])
        if lo <= ((1.0 + tol) * lim.clearance) ** 2 or width <= 2 * _MIN_PIECE:
            continue
        pair = (int(table.i[e]), int(table.j[e]))
        t_c = min(max(float(t), 0.15), 0.85)  # at the minimiser, away from the ends
        base = out.get(pair, state.pair_grids.get(pair, state.grid))
        out[pair] = np.unique(np.r_[base, table.u0[e] + t_c * width])
    return out


def _check_determined(
    p: PlanningProblem, layout: Layout, points: FloatArray, durations: FloatArray
) -> None:
    """Certified checks of the curves that have no free coordinate (``Layout.determined``).

    Such a curve is fixed by its end points, boundary conditions and t* (fixed), so the NLP
    cannot change it: it gets no rows of its own (a constant row whose coefficient hull is
    conservative could make the NLP infeasible for a curve that meets the limit), and it is
    checked here instead against the desired limits, with the same certified extrema as
    the final check. Its pairs with free vehicles keep their rows; a pair of two determined
    curves is constant, gets no rows, and is checked here too.

    Raises
    ------
    PlanningInfeasible
        Naming the limit and every determined vehicle that violates it.
    """
    fixed = np.flatnonzero(layout.determined)
    if fixed.size == 0:
        return
    names = p.names
    v_up, v_low, a_up = _dynamics_extrema(points[fixed], durations[fixed])
    for label, bad, value, limit in (
        ("max speed (1a)", v_up > p.v_max[fixed], v_up, p.v_max[fixed]),
        ("min speed (1a)", v_low < p.v_min[fixed], v_low, p.v_min[fixed]),
        ("max acceleration (1b)", a_up > p.a_max[fixed], a_up, p.a_max[fixed]),
    ):
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise PlanningInfeasible(
                label,
                [names[fixed[q]] for q in np.flatnonzero(bad)],
                f"the curve of {names[fixed[k]]} is fixed by its end points, boundary "
                f"velocities and t* (no free control point at degree {p.degree}), and its "
                f"certified bound is {value[k]:.6g}, limit {limit[k]:g}",
                "raise the degree (free control points), change the boundary velocities or "
                "the final time, or relax the limit",
            )
    suggestion = "raise the degree (free control points) or change the boundary velocities"
    if fixed.size > 1:
        # pairs of two fixed curves, on the shared time grid (arrivals are breaks)
        u = durations[fixed] / float(np.max(durations))
        grid = np.unique(np.r_[np.linspace(0.0, 1.0, p.pieces + 1), u[u < 1.0]])
        table = _pair_table(fixed.size, grid, {}, points[fixed], durations[fixed])
        lower, upper, tau = bz.certified_minimum_batch(table.coeffs, 1e-7 * p.clearance**2)
        bad = lower < p.clearance**2
        if np.any(bad):
            k = int(np.argmin(lower))
            i, j = int(fixed[table.i[k]]), int(fixed[table.j[k]])
            t_at = (table.u0[k] + tau[k] * (table.u1[k] - table.u0[k])) * table.t_max
            who = sorted(
                {names[fixed[q]] for q in np.r_[table.i[bad], table.j[bad]]},
                key=names.index,
            )
            raise PlanningInfeasible(
                "clearance (3)",
                who,
                f"the curves of {names[i]} and {names[j]} are fixed (no free control point) "
                f"and come {np.sqrt(max(upper[k], 0.0)):.4g} m apart near t = {t_at:.3f} s, "
                f"E = {p.clearance:g} m",
                suggestion + ", or reduce E",
            )
    if p.geofence is not None:
        lo, hi = p.geofence
        coords = points[fixed].transpose(0, 2, 1).reshape(-1, layout.N + 1)  # (f*3, N+1)
        c_lo, _, _ = bz.certified_minimum_batch(coords, 1e-9)
        _, c_hi, _ = bz.certified_maximum_batch(coords, 1e-9)
        out = (c_lo.reshape(-1, 3) < lo - 1e-6) | (c_hi.reshape(-1, 3) > hi + 1e-6)
        bad = np.flatnonzero(out.any(axis=1))
        if bad.size:
            raise PlanningInfeasible(
                "geofence",
                [names[fixed[q]] for q in bad],
                f"the fixed curve of {names[fixed[bad[0]]]} (no free control point) leaves the "
                f"geofence {lo.tolist()} .. {hi.tolist()} m",
                suggestion + ", or enlarge the geofence",
            )
    # obstacles: the control-point box of each of 256 pieces bounds the piece (convex hull)
    pieces = np.linspace(0.0, 1.0, 257)
    for q in fixed:
        parts = np.stack(
            [
                restriction(layout.N, float(a), float(b)) @ points[q]
                for a, b in itertools.pairwise(pieces)
            ]
        )
        lo_b, hi_b = parts.min(axis=1), parts.max(axis=1)
        for k, ob in enumerate(p.obstacles):
            d = float(np.min(ob.box_distance(lo_b, hi_b)))
            if d < p.obstacle_clearance or d <= 0.0:
                raise PlanningInfeasible(
                    "obstacle clearance",
                    [names[q]],
                    f"the fixed curve of {names[q]} (no free control point) comes within "
                    f"{d:.4g} m (certified lower bound) of obstacle {k} "
                    f"({type(ob).__name__.lower()}), required {p.obstacle_clearance:g} m",
                    suggestion + ", or move the obstacle",
                )


def _violations(
    p: PlanningProblem, state: _State, points: FloatArray, durations: FloatArray
) -> list[Violation]:
    """The desired limits the curves actually violate (attained values beyond the limit).

    Clearance: the attained value of the certified pair minima (its upper end); speed and
    acceleration: the attained ends of the certified extrema; obstacles and the geofence:
    dense samples. A coefficient row that fails while the curve meets the limit is not a
    violation (the rows are sufficient conditions with the planning margin).
    """
    names, out = p.names, []
    e = p.clearance
    if p.n > 1:
        table = _pair_table(p.n, state.grid, state.pair_grids, points, durations)
        near = np.flatnonzero(table.coeffs.min(axis=1) < e**2)
        if near.size:
            _, upper, tau = bz.certified_minimum_batch(table.coeffs[near], 1e-7 * e**2)
            bad = upper < e**2 * (1.0 - 1e-9)
            if np.any(bad):
                q = int(np.argmin(upper))
                k = int(near[q])
                i, j = int(table.i[k]), int(table.j[k])
                d = math.sqrt(max(float(upper[q]), 0.0))
                t_at = (table.u0[k] + tau[q] * (table.u1[k] - table.u0[k])) * table.t_max
                out.append(
                    Violation(
                        "pair",
                        1.0 - d / e,
                        tuple(
                            sorted({int(v) for v in np.r_[table.i[near[bad]], table.j[near[bad]]]})
                        ),
                        f"{names[i]} and {names[j]} are {d:.4g} m apart near t = {t_at:.3f} s, "
                        f"E = {e:g} m",
                    )
                )
    vel = np.stack([bz.derivative(pt) for pt in points]) / durations[:, None, None]
    acc = np.stack([bz.derivative(v) for v in vel]) / durations[:, None, None]
    v2 = bz.squared_norm_batch(vel)
    a2 = bz.squared_norm_batch(acc)
    v_hi = np.sqrt(
        np.maximum(bz.certified_maximum_batch(v2, 1e-9 * max(float(v2.max()), 1e-12))[0], 0)
    )
    v_lo = np.sqrt(
        np.maximum(bz.certified_minimum_batch(v2, 1e-9 * max(float(v2.max()), 1e-12))[1], 0)
    )
    a_hi = np.sqrt(
        np.maximum(bz.certified_maximum_batch(a2, 1e-9 * max(float(a2.max()), 1e-12))[0], 0)
    )
    for kind, amount, what, unit, value, limit in (
        ("speed_max", v_hi / p.v_max - 1.0, "speed", "m/s", v_hi, p.v_max),
        (
            "speed_min",
            1.0 - v_lo / np.where(p.v_min > 0, p.v_min, 1.0),
            "speed",
            "m/s",
            v_lo,
            p.v_min,
        ),
        ("accel", a_hi / p.a_max - 1.0, "acceleration", "m/s^2", a_hi, p.a_max),
    ):
        if kind == "speed_min":
            amount = np.where(p.v_min > 0, amount, 0.0)
        bad = np.flatnonzero(amount > 1e-9)
        if bad.size:
            w = int(bad[np.argmax(amount[bad])])
            side = "reaches" if kind != "speed_min" else "drops to"
            out.append(
                Violation(
                    kind,
                    float(amount[w]),
                    tuple(int(b) for b in bad),
                    f"the {what} of {names[w]} {side} {value[w]:.4g} {unit}, limit {limit[w]:g} "
                    f"{unit}",
                )
            )
    if p.obstacles or p.geofence is not None:
        tau = np.linspace(0.0, 1.0, 401)
        x = np.stack([bz.evaluate(pt, tau) for pt in points])  # (n, 401, 3)
        for k, ob in enumerate(p.obstacles):
            c = p.obstacle_clearance
            d = np.asarray(ob.signed_distance(x.reshape(-1, 3))).reshape(p.n, -1).min(axis=1)
            bad = np.flatnonzero(d < c - 1e-9)
            if bad.size:
                w = int(bad[np.argmin(d[bad])])
                out.append(
                    Violation(
                        "obstacle",
                        float((c - d[w]) / max(c, e)),
                        tuple(int(b) for b in bad),
                        f"{names[w]} comes {d[w]:.4g} m from obstacle {k} "
                        f"({type(ob).__name__.lower()}), required {c:g} m",
                    )
                )
        if p.geofence is not None:
            lo, hi = p.geofence
            excess = np.maximum(lo - x, x - hi).max(axis=(1, 2))
            bad = np.flatnonzero(excess > 1e-6)
            if bad.size:
                w = int(bad[np.argmax(excess[bad])])
                out.append(
                    Violation(
                        "geofence",
                        float(excess[w] / max(e, 1.0)),
                        tuple(int(b) for b in bad),
                        f"{names[w]} leaves the geofence by {excess[w]:.4g} m",
                    )
                )
    return out


_DYNAMICS = ("speed_max", "speed_min", "accel")
_DYNAMICS_NAMES = tuple(NAMES[k] for k in _DYNAMICS)


def _failure(
    p: PlanningProblem,
    state: _State,
    points: FloatArray,
    durations: FloatArray,
    status: str,
    iterations: int,
    analyse: bool,
) -> PlanningInfeasible:
    """The diagnosis of a failed solve at IPOPT's last point (diagnosis module docstring).

    When the worst violated limit is a speed or acceleration limit and IPOPT did not stop on
    a limit of its own, the blame is checked (``analyse``):

    1. every vehicle is planned alone (same limits, geofence, obstacles, time): the
       vehicles that cannot meet a speed or acceleration limit even alone are all named;
    2. if each can alone, the fleet is planned without speed and acceleration limits: if
       that is infeasible too, the clearance (or obstacle, geofence) is what binds, whatever
       the time or v_d,max, and it is blamed instead;
    3. otherwise the detours the clearance needs do not fit the speed limits in the time:
       the speed or acceleration stays blamed.
    """
    violations = _violations(p, state, points, durations)
    err = diagnose(p, status, iterations, violations)
    dynamic = [v for v in violations if v.kind in _DYNAMICS]
    if not (analyse and p.n > 1 and err.constraint in _DYNAMICS_NAMES):
        return err
    if status in LIMIT_STATUSES:
        return err
    alone: dict[str, list[int]] = {}
    first: dict[str, str] = {}
    for i in range(p.n):
        try:
            _plan(_single(p, i), None, analyse=False)
        except PlanningInfeasible as exc:
            if exc.constraint in _DYNAMICS_NAMES:
                alone.setdefault(exc.constraint, []).append(i)
                first.setdefault(exc.constraint, exc.detail)
    if alone:
        constraint = (
            err.constraint if err.constraint in alone else max(alone, key=lambda c: len(alone[c]))
        )
        who = alone[constraint]
        return PlanningInfeasible(
            constraint,
            [p.names[i] for i in who],
            f"{', '.join(p.names[i] for i in who)} cannot meet it even when planned alone "
            f"({first[constraint]})",
            err.suggestion,
        )
    try:
        _plan(_without_dynamics(p), None, analyse=False)
    except PlanningInfeasible as exc:
        if exc.constraint not in _DYNAMICS_NAMES:
            suggestion = {
                "clearance (3)": "reduce E or enlarge the geofence (more time or a higher "
                "v_d,max does not help)",
            }.get(exc.constraint, exc.suggestion)
            return PlanningInfeasible(
                exc.constraint,
                exc.vehicles,
                "it cannot be met even without the speed and acceleration limits (every "
                f"vehicle meets those alone): {exc.detail}",
                suggestion,
            )
    kind = err.constraint
    who = sorted({i for v in dynamic if NAMES[v.kind] == kind for i in v.vehicles})
    return PlanningInfeasible(
        kind,
        [p.names[i] for i in who],
        f"{err.detail}; every vehicle meets the speed and acceleration limits alone and the "
        "fleet meets the clearance without them, so the detours the clearance needs do not "
        "fit these limits in the time",
        err.suggestion,
    )


def _single(p: PlanningProblem, i: int) -> PlanningProblem:
    """Vehicle i alone, with its limits, boundary conditions, time, geofence and obstacles."""
    sel = [i]
    return replace(
        p,
        names=(p.names[i],),
        starts=p.starts[sel],
        goals=p.goals[sel],
        v_min=p.v_min[sel],
        v_max=p.v_max[sel],
        a_max=p.a_max[sel],
        arrival_offsets=np.asarray(p.arrival_offsets)[sel],
        start_velocities=p.start_velocities[sel],
        goal_velocities=p.goal_velocities[sel],
        start_accelerations=p.start_accelerations[sel],
        goal_accelerations=p.goal_accelerations[sel],
    )


def _without_dynamics(p: PlanningProblem) -> PlanningProblem:
    """The fleet without speed and acceleration limits (v_d,min = 0, the others far away)."""
    reach = float(np.max(np.abs(np.r_[p.starts, p.goals]))) + 1.0
    t_lo = p.t_final if p.t_final is not None else p.t_final_bounds[0]
    big_v = 1e3 * max(reach / max(t_lo, 1e-3), float(np.max(p.v_max)))
    big_a = 1e3 * max(reach / max(t_lo, 1e-3) ** 2, float(np.max(p.a_max)))
    return replace(p, v_min=np.zeros(p.n), v_max=np.full(p.n, big_v), a_max=np.full(p.n, big_a))


# --------------------------------------------------------------------------- main entry


def plan(problem: PlanningProblem, *, progress: Callable[[str], None] | None = None) -> Plan:
    r"""Solve Problem 1 (module docstring) and return the plan.

    Parameters
    ----------
    problem : PlanningProblem
    progress : callable(str), optional
        Called with a one-line message after every lazy round.

    Returns
    -------
    Plan
        One Bezier trajectory per vehicle that meets (1a)-(1b), the arrival rule (2) or the
        schedule, clearance (3), the geofence and the obstacles, by the planner's certified
        checks (the mission layer certifies it independently with verify.plan_check).

    Raises
    ------
    PlanningInfeasible
        A pre-check proves the problem infeasible, IPOPT fails, or the final check rejects
        the result; the exception names the constraint, the vehicles and what to relax.
    """
    return _plan(problem, progress, analyse=True)


def _plan(
    problem: PlanningProblem, progress: Callable[[str], None] | None, *, analyse: bool
) -> Plan:
    """:func:`plan`; ``analyse`` allows the re-plans that check a diagnosis (_failure)."""
    import casadi as ca

    if not isinstance(problem, PlanningProblem):
        raise ValueError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
    t_begin = time.perf_counter()
    p = problem
    s = p.settings
    pre_check(p, s.margin)
    lim = _Limits.of(p)
    t_ref = initial_t_final(p)
    layout = Layout(p, t_ref)
    guess = initial_guess(p, t_ref)
    z = layout.pack(guess, t_ref)
    points = layout.points(z)
    durations = layout.durations(z)
    t_check = time.perf_counter()
    _check_determined(p, layout, points, durations)
    grid = np.linspace(0.0, 1.0, p.pieces + 1)
    arrivals = durations / durations.max()
    grid = np.unique(np.r_[grid, arrivals[arrivals < 1.0]])
    grid = _refine_grid_for_guess(layout, grid, points, durations, lim.clearance)
    dynamics = (
        np.ones(p.n, dtype=bool)
        if layout.free_time
        else _needs_dynamics(points, durations, lim, 0.9)
    )
    state = _State(
        grid=grid,
        pair_grids={},
        vehicle_grid=[np.linspace(0.0, 1.0, s.speed_pieces + 1) for _ in range(p.n)],
        obstacle_grid=[np.linspace(0.0, 1.0, s.obstacle_pieces + 1) for _ in range(p.n)],
        dynamics_on=dynamics,
        delta=s.trust_radius_m or max(p.clearance, 1.0),
        # a free t* is held at the guess's until the geometry is feasible (module docstring)
        time_frozen=layout.free_time,
    )
    check_time = time.perf_counter() - t_check
    energy_ref = max(layout.energy_value(points, durations), 1e-6)
    if p.objective == "weighted" and layout.free_time:
        energy_ref = max(energy_ref, p.time_weight * t_ref)
    lbz_fence, ubz_fence = layout.bounds()
    options = ipopt_options(p)
    build_time = solve_time = 0.0
    iterations = rounds = escalations = 0
    status = ""
    st: NlpStructure | None = None
    n_pairs = 0
    z_sym = ca.MX.sym("z", layout.nz)
    objective = layout.objective(z_sym, energy_ref)
    while rounds < s.max_rounds:
        rounds += 1
        t0 = time.perf_counter()
        step = _steps(layout, state, z)
        move = layout.movement(step)
        blocks, n_pairs = _blocks(p, layout, state, lim, points, durations, move)
        st = assemble(blocks, layout.nz)
        round_options = dict(options)
        if state.multipliers:
            round_options.update(_WARM)
        # early rounds only need a step, not the optimum inside their trust region
        capped = s.round_iter_cap > 0 and rounds <= s.max_rounds // 2 and not state.uncapped
        if capped:
            round_options["ipopt.max_iter"] = min(s.round_iter_cap, s.ipopt_max_iter)
        solver = build_solver(st, objective, z_sym, round_options)
        lbz = np.maximum(lbz_fence, z - step)
        ubz = np.minimum(ubz_fence, z + step)
        held = state.time_frozen
        if held:
            for k in (layout.i_t, layout.i_s):
                lbz[k] = ubz[k] = z[k]
        x0 = np.clip(z, lbz, ubz)
        lam0 = np.zeros(st.m)
        for b, key in enumerate(st.keys):
            prev = state.multipliers.get(key)
            rows = st.rows_of(b)
            if prev is not None and prev.size == rows.stop - rows.start:
                lam0[rows] = prev
        t1 = time.perf_counter()
        result = solver(x0=x0, lbx=lbz, ubx=ubz, lbg=st.lb, ubg=st.ub, lam_g0=lam0)
        t2 = time.perf_counter()
        build_time += t1 - t0
        solve_time += t2 - t1
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iterations += int(stats.get("iter_count", 0))
        z_new = np.clip(np.asarray(result["x"]).ravel(), lbz, ubz)
        g = np.asarray(result["g"]).ravel()
        viol = float(np.max(np.r_[st.lb - g, g - st.ub, 0.0]))
        early = capped and status == "Maximum_Iterations_Exceeded"
        if early and viol > 1e-6:
            state.uncapped = True  # stuck infeasible: let the next rounds converge or fail
        if status not in _SUCCESS and viol > 1e-7 and not early:
            if state.time_frozen:
                state.time_frozen = False  # no feasible point at this t*: let it move
                continue
            if escalations < _MAX_ESCALATIONS and _binds(z, z_new, step, lbz_fence, ubz_fence):
                # the trust region, or obstacle pieces too long for one face each, may be
                # what makes this round infeasible: widen the one, halve the others
                escalations += 1
                state.delta *= 4.0
                state.time_step *= 4.0
                state.obstacle_grid = [_bisect(g) for g in state.obstacle_grid]
                continue
            raise _failure(
                p,
                state,
                layout.points(z_new),
                layout.durations(z_new),
                status,
                iterations,
                analyse,
            )
        lam = np.asarray(result["lam_g"]).ravel()
        state.multipliers = {key: lam[st.rows_of(b)].copy() for b, key in enumerate(st.keys)}
        tr_active = _binds(z, z_new, step, lbz_fence, ubz_fence) or early
        z = z_new
        points = layout.points(z)
        durations = layout.durations(z)
        t3 = time.perf_counter()
        changed = False
        if state.time_frozen and viol <= 1e-7:
            state.time_frozen = False  # feasible geometry: now optimise t* too
            changed = True
        late = _needs_dynamics(points, durations, lim, 1.0) & ~state.dynamics_on
        if late.any():
            state.dynamics_on |= late
            changed = True
        if not (tr_active or changed or status not in _SUCCESS):
            if state.refine_rounds < _MAX_REFINE_ROUNDS:
                splits = _tightness_splits(
                    p.n, st, g, state, points, durations, lim, s.tightness_tol
                )
                if splits:
                    state.pair_grids.update(splits)
                    state.refine_rounds += 1
                    changed = True
        check_time += time.perf_counter() - t3
        if progress is not None:
            progress(
                f"round {rounds}: {status}, {st.m} conditions on {n_pairs} pairs, "
                f"{int(stats.get('iter_count', 0))} iterations"
                + (", trust region binds" if tr_active else "")
                + (", t* held" if held else "")
            )
        if not (tr_active or changed or status not in _SUCCESS):
            break
    if status not in _SUCCESS:
        assert st is not None
        raise _failure(p, state, points, durations, status, iterations, analyse)
    t4 = time.perf_counter()
    _final_check(p, state, points, durations)
    check_time += time.perf_counter() - t4
    trajectories = tuple(
        Trajectory(np.array([0.0, durations[i]]), points[i][None]) for i in range(p.n)
    )
    stats_out = SolverStats(
        build_time_s=build_time,
        solve_time_s=solve_time,
        iterations=iterations,
        n_constraints=int(st.m) if st is not None else 0,
        n_pair_rounds=rounds,
        n_variables=layout.nz,
        status=status,
        check_time_s=check_time,
        total_time_s=time.perf_counter() - t_begin,
        n_pairs_constrained=n_pairs,
    )
    return Plan(p.names, trajectories, stats_out)


def _final_check(
    p: PlanningProblem, state: _State, points: FloatArray, durations: FloatArray
) -> None:
    """The planner's own certified check against the desired limits (not the margins)."""
    sep, (i, j), t_at = _pair_minima(p.n, state, points, durations, p.clearance)
    if sep < p.clearance:
        raise PlanningInfeasible(
            "clearance (3)",
            [p.names[i], p.names[j]],
            f"the solved plan's certified separation of {p.names[i]} and {p.names[j]} is "
            f"{sep:.6g} m near t = {t_at:.3f} s, below E = {p.clearance:g} m",
            "raise settings.margin or reduce E slightly",
        )
    v_up, v_low, a_up = _dynamics_extrema(points, durations)
    for name, bad, value, limit in (
        ("max speed (1a)", v_up > p.v_max, v_up, p.v_max),
        ("min speed (1a)", v_low < p.v_min, v_low, p.v_min),
        ("max acceleration (1b)", a_up > p.a_max, a_up, p.a_max),
    ):
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise PlanningInfeasible(
                name,
                [p.names[q] for q in np.flatnonzero(bad)],
                f"the solved plan's certified bound for {p.names[k]} is {value[k]:.6g}, "
                f"limit {limit[k]:g}",
                "raise settings.margin or relax the limit slightly",
            )
