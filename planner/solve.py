r"""Problem 1 with CasADi and IPOPT: certified Bernstein conditions in lazy trust-region rounds.

The decision variables are the free control points of every vehicle's Bezier curve and, when
it is free, the final time (:mod:`fleetsync.planner.formulation`). Every condition is a sufficient
condition on Bernstein coefficients of the squared speed, acceleration and distance
polynomials on de Casteljau pieces, with exact structured derivatives
(:mod:`fleetsync.planner.constraints`). A round is:

1. *prune*: every control point may move at most :math:`\Delta` (the trust radius) in this
   round, in the Euclidean norm (one row :math:`\|P - P_c\|^2 \le \Delta^2` per control
   point, :meth:`fleetsync.planner.formulation.Layout.trust_ball_batch`) and per coordinate (the
   bounds on z). A curve point, a convex combination of control points, then moves at most
   :math:`\Delta` and a pair's distance changes by at most :math:`2\Delta`. A pair piece
   whose certified lower bound (the coefficient hull) exceeds :math:`E + 2\Delta` cannot
   come within E and gets no rows; likewise an obstacle piece whose control-point box grown
   by :math:`\Delta` keeps the clearance (``box_distance``). Every round's solution
   therefore meets every clearance, not only the ones with rows. A broad phase comes first
   (:func:`fleetsync.planner.pairs.near_pairs`): a k-d tree over each piece's control-point
   boxes, so that only the pairs whose boxes lie within :math:`E + 2\Delta` get their
   distance coefficients computed at all (show-sphere256: 5.3k of 65k pieces);
2. *solve* the NLP with IPOPT (warm-started from the previous round's point);
3. *check* with the certified extrema of :mod:`fleetsync.geometry.bernstein`: vehicles whose speed or
   acceleration leaves its limits get speed and acceleration rows; a clearance piece that
   binds while its true minimum stays above :math:`E (1 + \text{tightness\_tol})` is split at
   its minimiser (the closest approach becomes a break, where the coefficient is the value
   itself), so the plan tightens toward E;
4. *repeat* while the trust region binds (re-centred at the new point) or a check added rows.

Why a Euclidean trust region: with the coordinate bounds alone a curve point could move
:math:`\sqrt{d}\,\Delta` and the prune limit was :math:`E + 2\sqrt{d}\,\Delta` (4.46 m at
E = delta = 1 m in 3-D), which kept rows on most pairs of a fleet bunched at its meeting
point. Those pairs couple every vehicle to every other in IPOPT's KKT systems, and MUMPS's
factorisation, most of the solve, grows with that coupling. The ball costs one row per
control point and makes the limit E + 2 delta (3 m); a diagonal step is then at most delta
instead of sqrt(d) delta, which cost rounds only where the guess is far from the plan
(show25: 5 rounds and 51 iterations against 2 and 26, still 1.08 s against 1.45 s).
Measured with ``bench/plan.py``, box against ball, on the same machine one after the other:
circle-antipodal64-3d 52.8k rows on 1552 pairs, 82 iterations in 6 rounds, 50.5 s against
32.1k rows on 932 pairs, 29 iterations in 2 rounds, 11.8 s; circle-antipodal64 9.8 s against
4.6 s; circle-antipodal32-3d 6.7 s against 4.2 s; circle-antipodal128-3d 56 s (236 s with
the box, measured in an earlier session); swap8, ring32 and ring64 the same or faster; every
plan certified.

Those figures predate the stop after arrival in the plan. circle-antipodal arrives at 6 m/s
with its fence 5 m past the goals, and the stops of the vehicles that arrive facing the
fence need a slower arrival (4.3 m/s for four of 32, 5.3 m/s for eight): with fixed t* they
cross the centre at another time and the fleet's crossing is re-arranged, a walk of many
trust regions. circle-antipodal32-3d, measured with ``bench/plan.py``: 21 rounds, 966 IPOPT
iterations, 150 s of CPU, certified at tightness 1.001 (without the stop's rows: 2 rounds,
26 iterations, 3.6 s, the stops then outside the fence); circle-antipodal64-3d did not
finish within 25 minutes.

A round that refines (tightness splits after a round that converged inside its trust
region) gets a trust radius of twice the last round's largest step (at least delta / 4):
the splits move the plan by tenths of a metre, and a smaller radius prunes more pairs
(circle-antipodal64-3d, with the box trust region: refinement rounds of 62-65k rows on ~1900
pairs, 27-40k on 940-1330 pairs with the smaller radius; 114 s to 83 s of CPU). A refinement
round that binds its smaller radius gives the next round the full delta.

Quasi-Newton early rounds: for a fleet that moves in 3-D with at least 2000 free position
variables, the capped early rounds use IPOPT's limited-memory (L-BFGS) Hessian, the later
rounds the exact one. The exact Lagrangian Hessian of the clearance rows is indefinite, and
on the largest fleets IPOPT regularised it at every iteration and took short steps:
circle-antipodal128-3d (2688 positions) took 174 iterations in 4 rounds and 131 s with it,
54 iterations in 2 rounds and 56 s with L-BFGS early rounds. Below that size the exact
Hessian is faster: circle-antipodal64-3d (1344 positions) 29 iterations and 11.8 s against
57 and 21.2 s, circle-antipodal32-3d 4.2 s against 4.8 s, and in the plane L-BFGS rounds
cost more than they save (circle-antipodal64: 90 iterations against 57, measured with the
box trust region). The boundary lies between those two measured fleets.

With a free final time, t* is held at its initial value (a generous pace, see
:func:`fleetsync.planner.initial_guess.initial_t_final`) until a held round converges with every row
met, and is free from the next round on (at once if a held round fails). A capped held round
that ends feasible does not free it: its multipliers are dropped (below), and a free round
started cold from it let the barrier push t* to its upper bound for slack in every speed row
(swap8 at minimum time on a two-piece grid: t* = 59.5 s of 60 s instead of 5.67 s). From the infeasible initial
guess, rounds that move the control points and t* together made IPOPT's multipliers and
Hessian regularisation blow up (dual infeasibility ~1e10, ~1e8 regularisation, 0.3-1.7 s per
iteration on 20 vehicles); with t* held the early rounds are fixed-time rounds (~0.03 s per
iteration), and t* is then optimised from a feasible point. A held round minimises the energy
(min t* is a constant there, and its small energy term alone left the Hessian so flat that
IPOPT shifted it by 1e5 and spent ~20 iterations undoing that), and the next round starts
from the held rounds' multipliers. The rounds of a free t* stop at IPOPT tolerance
settings.free_time_tol (10 times that while t* is held): min t* is flat in the control points,
and the last 0.13 % of t* on show25 cost 40 IPOPT iterations (85 instead of 45). Only the path
to the optimum changes: every row, check and certificate is the same.

Rounds that fail and walks that are long: after a round with no plan inside its trust
region, every later round is capped at 200 IPOPT iterations and max(20 s, 4 times the
longest round before the failure) of CPU time (a fuzzed 12-vehicle mission ran one
infeasible round for 84 s, an 8-vehicle forest 732 iterations); a capped round that ends
infeasible escalates like any failed one, and the refusal names the planner's cap, not a
setting. After 4 converged rounds in a row that all bind the trust region, its radius
doubles (up to 4 times its start): a routed guess around a dense cluster whose optimum
threads its gaps walked there 1 m per round (dense-cluster10: 30 rounds, 921 iterations,
43 s of CPU; 15 rounds, 549 iterations, 24 s with the widening). A refusal after IPOPT
failed is not a proof (``PlanningInfeasible.proved`` is False): it says that the local
solver found no solution and what was tried. With a progress callable, a heartbeat reports
at least every ITERATION_REPORT_S while IPOPT runs, inside long iterations too
(:mod:`fleetsync.planner.ipopt_progress`), and the diagnosis's re-plans report, tagged.

The initial guess (:mod:`fleetsync.planner.initial_guess`) bends the straight lines into a consistent
roundabout (interleaved rings when many vehicles meet in the plane); the pair grid is
bisected until the guess itself meets the coefficient conditions of the pairs that start
close, so IPOPT starts feasible. A problem with a ``guess`` (a plan of the same vehicles: the
safety chain's plan at E, replanned at E + margin) starts from it instead, infeasible by at
most the margin and a few rounds from the new plan. Limits carry a relative planning margin
(settings.margin) so that a certificate with its interval width still proves the plan.
"""

from __future__ import annotations

import contextlib
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.braking import MIN_BRAKING_S, braking_duration, stop_matrix
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.planner.checks import CHECK_REL_TOL, check_determined, final_check
from fleetsync.planner.constraints import (
    CasadiExpr,
    IpoptStats,
    LinearBlock,
    NlpOptions,
    NlpStructure,
    SquaredNormBatch,
    SquaredNormBlock,
    assemble,
    build_solver,
)
from fleetsync.planner.diagnosis import (
    SolveFailure,
    diagnose,
    explain_failure,
    pre_check,
    violations,
)
from fleetsync.planner.extrema import dynamics_bounds
from fleetsync.planner.formulation import Layout, restriction
from fleetsync.planner.initial_guess import initial_guess, initial_t_final, routed_vehicles
from fleetsync.planner.pairs import (
    MIN_PIECE,
    STOP_MIN_DEGREE,
    pair_table,
    refine_grid_for_guess,
    vehicle_matrix,
)
from fleetsync.planner.plan import Plan, SolverStats
from fleetsync.planner.problem import PlanningProblem

__all__ = ["ipopt_options", "plan"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: seconds between progress reports from inside a round's IPOPT solve (the first after that
#: long, so that short rounds only report their end); planner.ipopt_progress
ITERATION_REPORT_S = 2.0
_MAX_REFINE_ROUNDS = 4
# the stop ratios k_i (the stop rows, _update_stops) are the flown ones when log k moves less
# than this; at most _MAX_STOP_UPDATES rounds are added for them
_STOP_TOL = 1e-7
# the stop rows keep this far inside the geofence, m: they hold to IPOPT's constraint
# tolerance (1e-9) and k to _STOP_TOL (a stop of 10 m then moves by ~1e-6 m), and the
# certificate of the flown stop allows neither (a stop bound to the fence left it by 1e-9 m)
_STOP_FENCE_INSET_M = 1e-5
# pieces of each stop for its obstacle conditions (halved where a round violates them)
_STOP_PIECES = 2
_MAX_STOP_UPDATES = 12
# a guess's stop this close outside the fence is left to the rounds, m: ring32's stops left
# its pinned height by rounding (1e-15 m), and slowing those arrivals (_stops_in_fence) took
# the plan from 3 rounds to 17
_GUESS_FENCE_TOL_M = 1e-6
# after this many converged rounds in a row that bind the trust region, its radius doubles,
# up to _WALK_MAX times its start (_widen_on_a_long_walk)
_WALK_ROUNDS = 4
_WALK_MAX = 4.0
_MAX_ESCALATIONS = 3
# rounds after a failed one (no plan inside its trust region) run at most this many IPOPT
# iterations and max(_FAILED_ROUND_FLOOR_S, _FAILED_ROUND_FACTOR * the longest round before
# the first failure) seconds of CPU time (IPOPT's max_cpu_time: a wall cap cut rounds short
# on a loaded machine, and made the plan depend on the load): a round of a fuzzed
# 12-vehicle mission ran 84 s before IPOPT declared it infeasible (a later round
# recovered), one of an 8-vehicle forest 732 iterations. A capped round that ends
# infeasible escalates like any failed one
_FAILED_ROUND_ITER = 200
_FAILED_ROUND_FLOOR_S = 20.0
_FAILED_ROUND_FACTOR = 4.0
# a refinement round (tightness splits after a round that converged inside its trust region)
# gets a trust radius of _REFINE_RADIUS times the last round's largest step, at least
# _REFINE_FLOOR times delta: the splits move the plan by tenths of a metre, and the smaller
# radius prunes the pairs that cannot come within E + 2 radius (module docstring)
_REFINE_RADIUS = 2.0
_REFINE_FLOOR = 0.25
# capped early rounds of a fleet that moves in 3-D with at least this many free position
# variables use IPOPT's limited-memory (L-BFGS) Hessian (module docstring, "quasi-Newton")
_QUASI_NEWTON_MIN_POSITIONS = 2000
# a failed round halves the shared pair grid while it has fewer pieces than this: the grid
# starts as coarse as the guess allows (PlanningProblem.pieces), and one piece over a whole
# crossing cannot prove the pass (two vehicles crossing on degree-3 curves: infeasible on one
# piece, 27 iterations on two)
_COARSE_PAIR_PIECES = 4
# later rounds start from the previous round's primal and dual point
_WARM = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-4,
}


def ipopt_options(problem: PlanningProblem) -> NlpOptions:
    """nlpsol options for IPOPT (exact Hessian; MUMPS with AMD or QAMD ordering, measured)."""
    s = problem.settings
    return {
        "print_time": False,
        # no Lagrangian-gradient function: it serves only lam_p (there are no parameters) and
        # CasADi built it by reverse-mode AD through the whole constraint graph at every
        # round (0.47 s per round on circle-antipodal64, 20-70 ms on circle-antipodal32;
        # 1-2 ms without). x, g and lam_g are IPOPT's own
        "no_nlp_grad": True,
        "calc_lam_p": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.hessian_approximation": "exact",
        "ipopt.linear_solver": "mumps",
        # AMD ordering and no MUMPS scaling: the rows are already normalised, and on the
        # saddle-point systems of these NLPs this halves the factorisation time (measured).
        # With a free final time QAMD (AMD that detects quasi-dense rows: the t* column of
        # every speed and acceleration row): show25 15 % less CPU, same iterations; with a
        # fixed t* it was not faster (ring64 8.1 s CPU against 7.3 s)
        "ipopt.mumps_pivot_order": 6 if problem.t_final is None else 0,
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
    # trust radius of a refinement round, m (0: delta); see _REFINE_RADIUS
    refine_delta: float = 0.0
    time_step: float = 0.1  # relative trust radius of t* (only when curves depend on it)
    multipliers: dict[tuple, FloatArray] = field(default_factory=dict)
    refine_rounds: int = 0
    uncapped: bool = False
    time_frozen: bool = False  # free t* held at its value until a round ends feasible
    ball: bool = True  # the Euclidean trust region (module docstring), until it makes a round fail
    walk: int = 0  # converged rounds in a row that bound the trust region
    delta0: float = 1.0  # the trust radius at the start, m
    # per vehicle, the stop ratio k_i = T_i / t_i* the stop rows hold (0: no stop); _Stops
    stops: FloatArray = field(default_factory=lambda: np.zeros(0))
    stop_grid: list[FloatArray] = field(default_factory=list)  # per vehicle, s breaks
    # the last update's log k and log(true k) - log k per vehicle, for the secant step
    stop_last: tuple[FloatArray, FloatArray] | None = None
    stop_updates: int = 0

    @property
    def radius(self) -> float:
        """Trust radius of the positions this round, m: a refinement round's, else delta."""
        return self.refine_delta or self.delta


# IPOPT statuses returned before its first iteration: the iteration count it reports then
# is uninitialised memory (an Invalid_Option round printed "after -1432127376 iterations")
_NOT_STARTED = ("Invalid_Option", "Invalid_Problem_Definition", "Not_Enough_Degrees_Of_Freedom")


def _report(progress: Callable[[str], None] | None, message: str) -> None:
    if progress is not None:
        progress(message)


def _dual_infeasibility(stats: IpoptStats) -> float:
    """IPOPT's dual infeasibility at the last iteration of a round (0 if not recorded)."""
    history = stats.get("iterations") or {}
    values = history.get("inf_du") or [0.0]
    return float(values[-1])


def _iteration_count(stats: IpoptStats) -> int:
    """IPOPT's iterations of one round that it started."""
    return max(0, int(stats.get("iter_count", 0)))


def _bisect(breaks: FloatArray) -> FloatArray:
    """Every piece split in two."""
    return np.unique(np.r_[breaks, 0.5 * (breaks[:-1] + breaks[1:])])


# --------------------------------------------------------------------------- blocks


def _blocks(
    p: PlanningProblem,
    layout: Layout,
    state: _State,
    lim: _Limits,
    points: FloatArray,
    durations: FloatArray,
    move: FloatArray,
    z: FloatArray,
) -> tuple[list[SquaredNormBlock | SquaredNormBatch | LinearBlock], int]:
    """All condition blocks of one round, after trust-region pruning; and the pair count.

    ``move`` (n, 3) bounds how far each vehicle's curve can move per axis in the round (m);
    the Euclidean trust region (:meth:`Layout.trust_ball_batch` about z) bounds its move to
    the round's radius.
    """
    n = layout.n
    radius = state.radius
    ball = layout.trust_ball_batch(z, radius) if state.ball else None
    reach = np.linalg.norm(move, axis=1)
    if ball is not None:
        reach = np.minimum(reach, radius)
    blocks: list[SquaredNormBlock | SquaredNormBatch | LinearBlock] = [] if ball is None else [ball]
    pairs_with_rows: set[tuple[int, int]] = set()
    if n > 1:
        stops = _pair_stops(layout, state)
        k_of = np.zeros(n) if stops is None else stops
        # a pair's distance moves at most reach * (the largest row sum of |M|) per vehicle:
        # 1 on the path (convex combinations), more on the stop, an affine map of P; pieces
        # whose control-point boxes lie farther apart than E + twice that cannot come within
        # E in the round and are not expanded (the broad phase of pair_table)
        within = lim.clearance + 2.0 * _amplified(reach, k_of, layout.N)
        table = pair_table(n, state.grid, state.pair_grids, points, durations, stops, within)
        hull = table.coeffs.min(axis=1)
        keys, i_idx, j_idx, mats_i, mats_j = [], [], [], [], []
        fixed = layout.determined
        cand = np.flatnonzero(hull < within**2)
        for e in cand:
            i, j = int(table.i[e]), int(table.j[e])
            u0, u1 = float(table.u0[e]), float(table.u1[e])
            mi = vehicle_matrix(u0, u1, float(table.ratio[i]), float(k_of[i]), layout.N)
            mj = vehicle_matrix(u0, u1, float(table.ratio[j]), float(k_of[j]), layout.N)
            if _is_held(mi) and _is_held(mj):
                # both at rest: a constant pair (goals checked before the solve), or two
                # stop points whose distance the piece where the later stop ends bounds
                continue
            if fixed[i] and fixed[j]:
                continue  # two fixed curves: constant, checked before the solve
            grow = reach[i] * _row_sum(mi) + reach[j] * _row_sum(mj)
            if float(hull[e]) >= (lim.clearance + grow) ** 2:
                continue  # cannot come within E during the round
            keys.append(("pair", i, j, u0, u1))
            i_idx.append(i)
            j_idx.append(j)
            mats_i.append(mi)
            mats_j.append(mj)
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
    for i in map(int, np.flatnonzero(state.dynamics_on & ~layout.determined)):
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
    blocks += _stop_blocks(p, layout, state, lim, points, move)
    if layout.free_time:
        blocks.append(layout.time_definition_block())
    return blocks, len(pairs_with_rows)


# --------------------------------------------------------------------------- the stop


def _stop_ratios(p: PlanningProblem, points: FloatArray, durations: FloatArray) -> FloatArray:
    r"""k_i = T_i / t_i^* of the stop each path's end asks for (0: it ends at rest).

    T_i = :func:`fleetsync.geometry.braking.braking_duration` of the path's own
    :math:`v_0 = N (P_N - P_{N-1}) / t_i^*` and :math:`a_0 = N (N-1) (P_N - 2 P_{N-1} +
    P_{N-2}) / t_i^{*2}` at the braking limit a_d,max (the flown reference's stop), at least
    MIN_BRAKING_S. A vehicle whose goal velocity and acceleration are both given as zero, or
    that holds still, has no stop.
    """
    big_n = points.shape[1] - 1
    zero_v = np.all(p.goal_velocities == 0.0, axis=1)
    zero_a = np.all(p.goal_accelerations == 0.0, axis=1)
    out = np.zeros(p.n)
    for i in range(p.n):
        if (zero_v[i] and zero_a[i]) or p.holds_still[i]:
            continue
        t = float(durations[i])
        q = points[i]
        v0 = big_n * (q[-1] - q[-2]) / t
        a0 = big_n * (big_n - 1) * (q[-1] - 2.0 * q[-2] + q[-3]) / t**2
        out[i] = max(braking_duration(v0, a0, float(p.a_max[i])), MIN_BRAKING_S) / t
    return out


def _stops_in_fence(p: PlanningProblem, t_final: float, points: FloatArray) -> FloatArray:
    r"""The guess with each free arrival slowed until its stop stays in the geofence.

    Where the guess's stop (:func:`_stop_ratios`, S_k P) leaves the fence, P_{N-1} moves
    toward P_N by a fifth of their gap at a time: v_0 shrinks, a_0 turns against it, and the
    stop shortens. Where that step alone would bring the vehicle too near another, P_3 ..
    P_{N-2} move with it by the least-squares compensation (:func:`_slowdown_compensation`)
    that keeps the curve where it was before its last tenth of time. Moved alone, P_{N-1}
    carries the middle of the path with it (its weight there is N / 2^N): on
    circle-antipodal32-3d the first step took the closest pair at the crossing from 1.099 m
    to 1.012 m and was refused, which left the guess's stops 1.46 m outside the fence;
    compensated, it loses 1.2 cm. The compensation is the second choice because its curve
    moves by up to 0.3 m before the last tenth, with accelerations the plan must undo:
    taken at every step, it took ring32 from 20 IPOPT iterations in 3 rounds (0.7 s) to 564
    in 17 (40 s). Never below v_d,min, and never so that the vehicle's
    sampled distance to another falls below min(its distance before, 1.05 E): the guess is
    built clear, and a guess made unclear made swap8's first point violate the clearance;
    with 1.1 E the crossing pairs of the bent lines, 1.099 E apart, refused every step. The stop's rows are hard in every round: a guess whose
    stops leave the fence made circle-antipodal8-3d's first two rounds, and every round of
    circle-antipodal32-3d and 64-3d, infeasible inside their trust region.
    """
    if p.geofence is None:
        return points
    lo, hi = p.geofence
    big_n = p.degree
    free = ~np.all(np.isfinite(p.goal_velocities), axis=1) & ~p.holds_still
    out = points.copy()
    durations = p.durations(t_final)
    t_max = float(np.max(durations))
    times = np.linspace(0.0, t_max, 129)
    basis = [
        bz.evaluate(np.eye(big_n + 1), np.minimum(times / d, 1.0)) for d in durations
    ]  # per vehicle (times, N+1)
    xs = np.stack([basis[v] @ out[v] for v in range(p.n)])  # (n, times, 3)
    movable, weights = _slowdown_compensation(big_n)
    axes = lo < hi  # a pinned axis holds every control point at its value: no stop leaves it
    for i in map(int, np.flatnonzero(free)):
        others = np.arange(p.n) != i
        floor = np.minimum(
            np.min(np.linalg.norm(xs[others] - xs[i], axis=2), axis=1), 1.05 * p.clearance
        )
        for _ in range(8):
            k = float(_stop_ratios(p, out, durations)[i])
            stop = stop_matrix(big_n, k) @ out[i]
            speed = big_n * float(np.linalg.norm(out[i, -1] - out[i, -2])) / durations[i]
            inside = np.all(stop[:, axes] >= lo[axes] - _GUESS_FENCE_TOL_M) and np.all(
                stop[:, axes] <= hi[axes] + _GUESS_FENCE_TOL_M
            )
            if inside or 0.8 * speed < p.v_min[i]:
                break
            shift = 0.2 * (out[i, -1] - out[i, -2])
            plain = out[i].copy()
            plain[-2] += shift
            compensated = plain.copy()
            compensated[movable] += weights[:, None] * shift[None, :]
            for trial in (plain, compensated):
                x_new = basis[i] @ trial
                if np.all(np.min(np.linalg.norm(xs[others] - x_new, axis=2), axis=1) >= floor):
                    out[i], xs[i] = trial, x_new
                    break
            else:
                break
    return out


def _slowdown_compensation(degree: int) -> tuple[IntArray, FloatArray]:
    r"""Control points P_3 .. P_{N-2} and their moves c per unit move of P_{N-1}.

    c minimises :math:`\sum_s w_s \| B_{N-1}(\tau_s) + \sum_k c_k B_k(\tau_s) \|^2` over
    201 samples of [0, 1], w = 1 before tau = 0.9 and 1e-3 after: the curve keeps its place
    except in the last tenth of its time, where the arrival slows. P_0 .. P_2 (the start's
    position, velocity and acceleration) and P_N (the goal) do not move. Empty below degree 5.
    """
    movable = np.arange(3, degree - 1)
    if movable.size == 0:
        return movable, np.zeros(0)
    taus = np.linspace(0.0, 1.0, 201)
    basis = bz.evaluate(np.eye(degree + 1), taus)
    root_w = np.sqrt(np.where(taus < 0.9, 1.0, 1e-3))
    c = np.linalg.lstsq(
        basis[:, movable] * root_w[:, None], -basis[:, degree - 1] * root_w, rcond=None
    )[0]
    return movable, np.asarray(c, dtype=np.float64)


def _pair_stops(layout: Layout, state: _State) -> FloatArray | None:
    """The stop ratios the pair rows use: None below degree STOP_MIN_DEGREE or without stops
    (held at the goal once arrived, as before the stop was planned)."""
    if layout.N < STOP_MIN_DEGREE or not np.any(state.stops > 0.0):
        return None
    return state.stops


def _is_held(mat: FloatArray) -> bool:
    """Is this vehicle-piece matrix a point (every row the same: held at the goal or stopped)?"""
    return bool(np.all(mat == mat[0]))


def _row_sum(mat: FloatArray) -> float:
    """max_a sum_b |M_ab|: how far M P moves when every control point moves at most 1."""
    return float(np.max(np.sum(np.abs(mat), axis=1)))


def _amplified(reach: FloatArray, stops: FloatArray, degree: int) -> float:
    """An upper bound of reach_i * _row_sum over every vehicle piece (path and stop), m."""
    amp = np.ones(reach.size)
    for i in np.flatnonzero(stops > 0.0):
        amp[i] = max(1.0, _row_sum(stop_matrix(degree, float(stops[i]))))
    return float(np.max(reach * amp))


def _stop_blocks(
    p: PlanningProblem,
    layout: Layout,
    state: _State,
    lim: _Limits,
    points: FloatArray,
    move: FloatArray,
) -> list[SquaredNormBlock | SquaredNormBatch | LinearBlock]:
    """The geofence and obstacle rows of every stop (``Layout.stop_fence_block``, and
    ``Layout.obstacle_block`` on the pieces :math:`R_5(s_0, s_1) S_k` of ``state.stop_grid``)."""
    out: list[SquaredNormBlock | SquaredNormBatch | LinearBlock] = []
    for i in map(int, np.flatnonzero(state.stops > 0.0)):
        k = float(state.stops[i])
        fence = layout.stop_fence_block(i, k, _STOP_FENCE_INSET_M)
        if fence is not None:
            out.append(fence)
        if not p.obstacles or layout.determined[i]:
            continue
        stop = stop_matrix(layout.N, k)
        for s0, s1 in itertools.pairwise(state.stop_grid[i]):
            mat = bz.restriction_matrix(5, float(s0), float(s1)) @ stop
            q = mat @ points[i]
            grow = move[i] * _row_sum(mat)
            lo, hi = q.min(axis=0) - grow, q.max(axis=0) + grow
            for j, ob in enumerate(p.obstacles):
                if float(ob.box_distance(lo[None], hi[None])[0]) >= lim.obstacle_clearance:
                    continue  # cannot reach the obstacle within the trust region
                condition = layout.obstacle_condition(ob, q, lim.obstacle_clearance)
                key = ("stop_obstacle", i, j, float(s0), float(s1), *condition.key)
                out.append(layout.obstacle_block(key, i, (float(s0), float(s1)), condition, mat))
    return out


def _stops_hold(
    p: PlanningProblem,
    layout: Layout,
    state: _State,
    points: FloatArray,
    durations: FloatArray,
    stops: FloatArray,
) -> bool:
    """Do the stops at ratios ``stops`` (the flown ones) certifiably meet the stop's conditions?

    Their control points S_k P inside the geofence (convex hull); a keep-out condition of
    non-negative margin (``Obstacle.keep_out``) for every obstacle on every piece of
    ``state.stop_grid``; and, on the pair grid with these stops, a certified separation of
    at least E (1 + margin / 2) on every piece after an arrival: half the planning margin,
    so that the certificate, with its own tolerance, still proves E.
    """
    big_n = layout.N
    for i in map(int, np.flatnonzero(stops > 0.0)):
        b = stop_matrix(big_n, float(stops[i])) @ points[i]
        if p.geofence is not None and (np.any(b < p.geofence[0]) or np.any(b > p.geofence[1])):
            return False
        for s0, s1 in itertools.pairwise(state.stop_grid[i]):
            q = bz.restriction_matrix(5, float(s0), float(s1)) @ b
            for ob in p.obstacles:
                if max(c.margin for c in ob.keep_out(q, p.obstacle_clearance)) < 0.0:
                    return False
    if p.n < 2 or big_n < STOP_MIN_DEGREE:
        return True
    need = (p.clearance * (1.0 + 0.5 * p.settings.margin)) ** 2
    # pieces whose boxes lie sqrt(need) apart keep it (pair_table's broad phase)
    table = pair_table(p.n, state.grid, state.pair_grids, points, durations, stops, need**0.5)
    arrived = table.u1 > float(np.min(durations)) / float(np.max(durations)) + 1e-12
    near = np.flatnonzero(arrived & (table.coeffs.min(axis=1) < need))
    if near.size == 0:
        return True
    lower, _, _ = bz.certified_minimum_batch(table.coeffs[near], 1e-7 * p.clearance**2)
    return bool(np.all(lower >= need))


def _update_stops(
    p: PlanningProblem, layout: Layout, state: _State, points: FloatArray, durations: FloatArray
) -> bool:
    r"""Move the stop ratios toward the round's own; did they change (another round)?

    The rows held k fixed; the round's point asks for k' = :func:`_stop_ratios`. Where
    :math:`|\log k' - \log k| \le` _STOP_TOL everywhere the stops are the flown ones and
    nothing changes; nor where the flown stops, at k', already meet their conditions
    (:func:`_stops_hold`: a stop whose rows do not bind need not match its k to IPOPT's
    noise, 1e-4 of k on circle-antipodal8-3d). Else each k takes a secant step on :math:`g(\log k) = \log k' - \log k`
    from the last update, its slope clipped to [-3, -1] (a plain k' without one): at a
    fence that binds, the arrival speed goes as 1/k and k' as the speed, so the plain
    iteration k <- k' alternates between two values, while g is linear in log k there and
    the secant lands on the fixed point in one step. The clip keeps every step between k and
    k' (at slope -1 it is k' itself): a secant flatter than -1 stepped past k', and where a
    freed t* had halved in the round (k = T / t* doubled with it) it sent a stop ratio to
    8.2, put the stop rows 12.8 m outside the fence and made two rounds infeasible (six
    vehicles at minimum time ended at t* = 3.08 s instead of 2.35 s). After _MAX_STOP_UPDATES updates the
    stops no longer ask for rounds (the certificate of the flown references judges them).
    """
    if state.stop_updates >= _MAX_STOP_UPDATES or not np.any(state.stops > 0.0):
        return False
    target = _stop_ratios(p, points, durations)
    on = (state.stops > 0.0) & (target > 0.0)
    x = np.log(np.where(on, state.stops, 1.0))
    g = np.where(on, np.log(np.where(on, target, 1.0)) - x, 0.0)
    if float(np.max(np.abs(g))) <= _STOP_TOL or _stops_hold(
        p, layout, state, points, durations, target
    ):
        return False
    slope = np.full(x.size, -1.0)  # the plain update k <- k'
    if state.stop_last is not None:
        x_prev, g_prev = state.stop_last
        dx = x - x_prev
        ok = on & (np.abs(dx) > 1e-12)
        slope = np.where(ok, (g - g_prev) / np.where(ok, dx, 1.0), -1.0)
    # dg/dlog k is -1 where k does not change the plan and -2 where a fence binds (the
    # speed goes as 1/k); a secant steeper than -3 is noise from a round that moved for
    # other reasons (a tightness split), and one flatter than -1 steps past k' (docstring)
    slope = np.clip(slope, -3.0, -1.0)
    new = np.where(on, np.exp(x - g / slope), state.stops)
    state.stop_last = (x, g)
    state.stops = new
    state.stop_updates += 1
    return True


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
                condition = layout.obstacle_condition(ob, q, lim.obstacle_clearance)
                key = ("obstacle", i, k, *piece, *condition.key)
                out.append(layout.obstacle_block(key, i, piece, condition))
    return out


def _steps(layout: Layout, state: _State, z: FloatArray) -> FloatArray:
    """Trust region per entry of z: the radius for positions; t* only where curves depend on it."""
    step = np.full(layout.nz, np.inf)
    step[: layout.n_position] = state.radius / layout.scale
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


def _ball_binds(st: NlpStructure, g: FloatArray) -> bool:
    """Did some control point stop on the Euclidean trust region's sphere?"""
    for b, key in enumerate(st.keys):
        if key[0] == "trust" and float(g[st.row_start[b]]) > 0.998:
            return True
    return False


def _halve_violated_pieces(st: NlpStructure, g: FloatArray, state: _State) -> str:
    """Split the pieces whose rows IPOPT's last point violates; what was split ("" if none).

    Obstacle and speed/acceleration pieces of a vehicle split in its own grids, clearance
    pieces in the pair's grid; pieces already as short as ``MIN_PIECE`` stay.
    """
    split: dict[str, set[int]] = {}
    for b, key in enumerate(st.keys):
        rows = st.rows_of(b)
        if key[0] not in ("obstacle", "stop_obstacle", "pair", "speed", "accel") or not np.any(
            (g[rows] < st.lb[rows] - 1e-7) | (g[rows] > st.ub[rows] + 1e-7)
        ):
            continue
        # keys: ("pair", i, j, u0, u1), ("obstacle", i, k, t0, t1, ...), ("speed", i, t0, t1, ...)
        i, first = int(key[1]), 2 if key[0] in ("speed", "accel") else 3
        u0, u1 = float(key[first]), float(key[first + 1])
        if u1 - u0 <= 2.0 * MIN_PIECE:
            continue
        middle = 0.5 * (u0 + u1)
        if key[0] == "pair":
            pair = (i, int(key[2]))
            state.pair_grids[pair] = np.unique(
                np.r_[state.pair_grids.get(pair, state.grid), middle]
            )
        else:
            grids = {"obstacle": state.obstacle_grid, "stop_obstacle": state.stop_grid}.get(
                key[0], state.vehicle_grid
            )
            grids[i] = np.unique(np.r_[grids[i], middle])
        split.setdefault("clearance" if key[0] == "pair" else key[0], set()).add(i)
    return "; ".join(
        f"{kind} pieces of {len(v)} vehicle{'s' if len(v) > 1 else ''} halved"
        for kind, v in split.items()
    )


def _pair_rows_violated(st: NlpStructure, g: FloatArray) -> bool:
    """Does some clearance row stay below its bound at IPOPT's last point?"""
    for b, key in enumerate(st.keys):
        if key[0] == "pair":
            rows = st.rows_of(b)
            if float(np.min(g[rows] - st.lb[rows])) < -1e-7:
                return True
    return False


# --------------------------------------------------------------------------- checks


def _needs_dynamics(
    points: FloatArray, durations: FloatArray, lim: _Limits, slack: float
) -> NDArray[np.bool_]:
    """Vehicles whose certified speed or acceleration comes within ``slack`` of a limit."""
    b = dynamics_bounds(points, durations, CHECK_REL_TOL)
    return (
        (b.speed_max_upper > slack * lim.v_hi)
        | ((lim.v_lo > 0) & (b.speed_min_lower < lim.v_lo / slack))
        | (b.accel_max_upper > slack * lim.a_hi)
    )


def _tightness_splits(
    n: int,
    st: NlpStructure,
    g: FloatArray,
    state: _State,
    points: FloatArray,
    durations: FloatArray,
    lim: _Limits,
    tol: float,
    stops: FloatArray | None = None,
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
    table = pair_table(n, state.grid, state.pair_grids, points, durations, stops)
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
        if lo <= ((1.0 + tol) * lim.clearance) ** 2 or width <= 2 * MIN_PIECE:
            continue
        pair = (int(table.i[e]), int(table.j[e]))
        t_c = min(max(float(t), 0.15), 0.85)  # at the minimiser, away from the ends
        base = out.get(pair, state.pair_grids.get(pair, state.grid))
        out[pair] = np.unique(np.r_[base, table.u0[e] + t_c * width])
    return out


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

    Examples
    --------
    Four vehicles swap the corners of a 12 m square in 5 s and keep 1 m apart; the
    independent certificate bounds the separation on the polynomials, not on samples:

    >>> import numpy as np
    >>> from verify.plan_check import certify_plan
    >>> starts = np.array([[-6, -6, 5], [6, -6, 5], [6, 6, 5], [-6, 6, 5]], float)
    >>> problem = PlanningProblem(
    ...     names=("a", "b", "c", "d"), starts=starts, goals=-starts * [1, 1, -1],
    ...     v_min=np.full(4, 0.3), v_max=np.full(4, 5.0), a_max=np.full(4, 4.0),
    ...     clearance=1.0, degree=6, t_final=5.0, objective="energy",
    ... )
    >>> result = plan(problem)
    >>> result.evaluate(np.linspace(0.0, 5.0, 100)).shape  # (vehicles, times, xyz)
    (4, 100, 3)
    >>> cert = certify_plan(result.trajectories, v_min=problem.v_min, v_max=problem.v_max,
    ...                     a_max=problem.a_max, clearance=1.0)
    >>> bool(cert.feasible and cert.to_dict()["min_separation_lower_m"] >= 1.0)
    True
    """
    try:
        return _solve(problem, progress)
    except SolveFailure as failure:
        # the diagnosis checks its blame with re-plans that do not analyse again; they
        # report their rounds too, tagged (a silent diagnosis ran for minutes)
        def replan(q: PlanningProblem) -> Plan:
            return _solve(q, _tagged(progress, _replan_tag(problem, q)))

        raise explain_failure(problem, failure, replan) from None


def _replan_tag(p: PlanningProblem, q: PlanningProblem) -> str:
    """How a diagnosis re-plan's progress lines start."""
    if q.n == 1 and p.n > 1:
        return f"diagnosis, {q.names[0]} planned alone: "
    return "diagnosis, the fleet without speed and acceleration limits: "


def _tagged(progress: Callable[[str], None] | None, tag: str) -> Callable[[str], None] | None:
    """``progress`` with every line prefixed by ``tag`` (None stays None)."""
    if progress is None:
        return None
    report = progress
    return lambda line: report(tag + line)


def _solve(problem: PlanningProblem, progress: Callable[[str], None] | None) -> Plan:
    """:func:`plan` without the re-planning analysis of a failure (raises SolveFailure).

    The lazy rounds (module docstring): :func:`_solve_round` solves one, the round policy
    (:func:`_round_options`, :func:`_escalate`, :func:`_accept_round`) decides what the next
    one holds and whether there is one.
    """
    if not isinstance(problem, PlanningProblem):
        raise ValueError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
    t_begin = time.perf_counter()
    setup, state, run = _setup(problem)
    if run.routed:
        _report(
            progress,
            f"initial guess: {run.routed} vehicle{'s' if run.routed > 1 else ''} routed through "
            f"the free space between the obstacles ({time.perf_counter() - t_begin:.1f} s)",
        )
    while run.rounds < setup.problem.settings.max_rounds:
        run.rounds += 1
        rnd = _solve_round(setup, state, run, progress)
        if rnd.failed:
            run.failed_rounds += 1
            _escalate(setup, state, run, rnd, progress)  # raises when nothing is left to try
            continue
        if not _accept_round(setup, state, run, rnd, progress):
            break
    return _finish(setup, state, run, t_begin)


@dataclass(frozen=True)
class _Setup:
    """What every round of one solve shares (built once by :func:`_setup`)."""

    problem: PlanningProblem  # after _slowest_when_energy_from_rest
    lim: _Limits
    layout: Layout
    options: NlpOptions  # ipopt_options of the problem; every round adjusts a copy
    lbz_fence: FloatArray
    ubz_fence: FloatArray
    z_sym: CasadiExpr  # casadi.MX, the decision variables
    objective: CasadiExpr  # casadi.MX
    # the energy alone, the objective of the rounds that hold a free t* (None: t* fixed)
    held_objective: CasadiExpr
    quasi_newton: bool  # capped rounds use L-BFGS (_QUASI_NEWTON_MIN_POSITIONS)


@dataclass
class _Run:
    """The current point of one solve and its accounting across rounds."""

    z: FloatArray
    points: FloatArray
    durations: FloatArray
    check_time: float
    build_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = 0
    rounds: int = 0
    escalations: int = 0
    status: str = ""  # IPOPT's status of the last round
    st: NlpStructure | None = None  # the NLP of the last round
    n_pairs: int = 0  # pairs with clearance rows in the last round
    failed_rounds: int = 0  # rounds with no plan inside their trust region
    longest_round_s: float = 0.0  # CPU time of the longest round before the first failure, s
    cap_stopped: bool = False  # the last round stopped on the failed-round cap
    cap: tuple[int, float] = (0, 0.0)  # the failed-round cap last applied (iterations, s)
    routed: int = 0  # vehicles whose initial guess was routed through the free space


@dataclass(frozen=True)
class _Round:
    """One round's NLP and what IPOPT returned for it."""

    number: int
    started: float  # perf_counter at the round's start
    capped: bool  # an early round with an iteration cap
    held: bool  # t* held at its value in this round
    step: FloatArray  # trust region per entry of z
    st: NlpStructure
    status: str
    stats: IpoptStats
    iterations: int
    z_new: FloatArray  # IPOPT's last point, inside the round's bounds
    g: FloatArray
    lam_g: FloatArray
    violation: float  # largest row violation at z_new

    @property
    def early(self) -> bool:
        """Capped and stopped at its cap: by design, the next round continues from here."""
        return self.capped and self.status == "Maximum_Iterations_Exceeded"

    @property
    def failed(self) -> bool:
        """No plan inside this round's trust region."""
        return self.status not in _SUCCESS and self.violation > 1e-7 and not self.early


def _setup(problem: PlanningProblem) -> tuple[_Setup, _State, _Run]:
    """Pre-checks, the initial guess and its grids, and the NLP pieces every round shares."""
    import casadi as ca

    p = problem
    s = p.settings
    pre_check(p, s.margin)
    p = _slowest_when_energy_from_rest(p)
    lim = _Limits.of(p)
    if p.guess is not None:
        # a plan of these vehicles to start from (PlanningProblem.guess): its t* and points
        t_ref = float(p.t_final) if p.t_final is not None else p.guess[1]
        t_ref = float(np.clip(t_ref, *p.t_final_bounds))
        start, routed = p.guess[0].copy(), 0
    else:
        t_ref = initial_t_final(p)
        start, routed = initial_guess(p, t_ref), len(routed_vehicles(p))
    layout = Layout(p, t_ref)
    guess = _stops_in_fence(p, t_ref, start)
    z = layout.pack(guess, t_ref)
    points = layout.points(z)
    durations = layout.durations(z)
    t_check = time.perf_counter()
    check_determined(p, layout, points, durations)
    grid = np.linspace(0.0, 1.0, p.pieces + 1)
    arrivals = durations / durations.max()
    grid = np.unique(np.r_[grid, arrivals[arrivals < 1.0]])
    grid = refine_grid_for_guess(grid, points, durations, lim.clearance)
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
        delta0=s.trust_radius_m or max(p.clearance, 1.0),
        # a free t* is held at the guess's until the geometry is feasible (module docstring);
        # not when no curve can change its shape: holding t* would fix every variable
        time_frozen=layout.free_time and not bool(np.all(layout.shape_fixed)),
        stops=_stop_ratios(p, points, durations),
        stop_grid=[np.linspace(0.0, 1.0, _STOP_PIECES + 1) for _ in range(p.n)],
    )
    check_time = time.perf_counter() - t_check
    energy_ref = max(layout.energy_value(points, durations), 1e-6)
    if p.objective == "weighted" and layout.free_time:
        energy_ref = max(energy_ref, p.time_weight * t_ref)
    lbz_fence, ubz_fence = layout.bounds()
    options = ipopt_options(p)
    z_sym = ca.MX.sym("z", layout.nz)
    objective = layout.objective(z_sym, energy_ref)
    # while t* is held, min t* is constant: its 1e-3 energy term alone left the Hessian so flat
    # that IPOPT regularised it by 1e5 and spent ~20 iterations of a round undoing that (show25)
    held_objective = layout.objective(z_sym, energy_ref, "energy") if layout.free_time else None
    moves_in_z = bool(np.any(layout.movement(_steps(layout, state, z))[:, 2] > 0.0))
    quasi_newton = moves_in_z and layout.n_position >= _QUASI_NEWTON_MIN_POSITIONS
    setup = _Setup(
        problem=p,
        lim=lim,
        layout=layout,
        options=options,
        lbz_fence=lbz_fence,
        ubz_fence=ubz_fence,
        z_sym=z_sym,
        objective=objective,
        held_objective=held_objective,
        quasi_newton=quasi_newton,
    )
    run = _Run(z=z, points=points, durations=durations, check_time=check_time, routed=routed)
    return setup, state, run


# --------------------------------------------------------------------------- one round


def _solve_round(
    setup: _Setup, state: _State, run: _Run, progress: Callable[[str], None] | None
) -> _Round:
    """Build round ``run.rounds``'s NLP about ``run.z``, solve it, and add up its figures."""
    layout, z, number = setup.layout, run.z, run.rounds
    t0 = time.perf_counter()
    c0 = time.process_time()
    step = _steps(layout, state, z)
    move = layout.movement(step)
    blocks, run.n_pairs = _blocks(
        setup.problem, layout, state, setup.lim, run.points, run.durations, move, z
    )
    st = run.st = assemble(blocks, layout.nz)
    round_options, capped = _round_options(setup, state, number, run)
    held = state.time_frozen
    f_round = setup.held_objective if held and setup.held_objective is not None else setup.objective
    heartbeat: contextlib.AbstractContextManager[None] = contextlib.nullcontext()
    if progress is not None:
        from fleetsync.planner.ipopt_progress import IterationWatch

        def tell(k: int, seconds: float, violation: float, r: int = number) -> None:
            progress(
                f"round {r}: IPOPT iteration {k} ({seconds:.0f} s), constraint "
                f"violation {violation:.2g}"
            )

        def still(k: int, seconds: float, violation: float, r: int = number) -> None:
            last = f", last constraint violation {violation:.2g}" if k > 0 else ""
            progress(f"round {r}: IPOPT still in iteration {k} ({seconds:.0f} s){last}")

        # (round_options keeps the callback alive through the solve)
        watch = IterationWatch(
            layout.nz, st.m, st.lb, st.ub, tell, ITERATION_REPORT_S, stalled=still
        )
        round_options["iteration_callback"] = watch
        heartbeat = watch.running()
    solver = build_solver(st, f_round, setup.z_sym, round_options)
    lbz = np.maximum(setup.lbz_fence, z - step)
    ubz = np.minimum(setup.ubz_fence, z + step)
    if held:
        for k in (layout.i_t, layout.i_s):
            lbz[k] = ubz[k] = z[k]
    x0 = np.clip(z, lbz, ubz)
    lam0 = _warm_multipliers(st, state)
    t1 = time.perf_counter()
    with heartbeat:
        result = solver(x0=x0, lbx=lbz, ubx=ubz, lbg=st.lb, ubg=st.ub, lam_g0=lam0)
    t2 = time.perf_counter()
    run.build_time += t1 - t0
    run.solve_time += t2 - t1
    if not run.failed_rounds:
        # the capped rounds' own times do not raise the cap (it grew 4-fold every round)
        run.longest_round_s = max(run.longest_round_s, time.process_time() - c0)
    stats = solver.stats()
    status = run.status = str(stats.get("return_status", "unknown"))
    s = setup.problem.settings
    run.cap_stopped = bool(run.failed_rounds) and (
        (status == "Maximum_Iterations_Exceeded" and run.cap[0] < s.ipopt_max_iter)
        or (status == "Maximum_CpuTime_Exceeded" and run.cap[1] < s.max_wall_time_s)
    )
    if status in _NOT_STARTED:
        # the planner's own options or formulation, not the mission: an internal error
        raise RuntimeError(f"IPOPT refused the planner's NLP before iterating ({status})")
    round_iterations = _iteration_count(stats)
    run.iterations += round_iterations
    g = np.asarray(result["g"]).ravel()
    return _Round(
        number=number,
        started=t0,
        capped=capped,
        held=held,
        step=step,
        st=st,
        status=status,
        stats=stats,
        iterations=round_iterations,
        z_new=np.clip(np.asarray(result["x"]).ravel(), lbz, ubz),
        g=g,
        lam_g=np.asarray(result["lam_g"]).ravel(),
        violation=float(np.max(np.r_[st.lb - g, g - st.ub, 0.0])),
    )


def _warm_multipliers(st: NlpStructure, state: _State) -> FloatArray:
    """Initial row multipliers: the previous round's of every block that kept its size."""
    lam0 = np.zeros(st.m)
    for b, key in enumerate(st.keys):
        prev = state.multipliers.get(key)
        rows = st.rows_of(b)
        if prev is not None and prev.size == rows.stop - rows.start:
            lam0[rows] = prev
    return lam0


# --------------------------------------------------------------------------- round policy


def _round_options(
    setup: _Setup, state: _State, number: int, run: _Run | None = None
) -> tuple[NlpOptions, bool]:
    """IPOPT's options of round ``number`` (warm start, cap, Hessian, tolerance); capped?

    After a failed round, every round is capped (``_FAILED_ROUND_ITER`` iterations and a
    CPU time): :func:`_failed_round_cap`.
    """
    s = setup.problem.settings
    round_options = dict(setup.options)
    if run is not None and run.failed_rounds:
        iterations, seconds = run.cap = _failed_round_cap(setup.problem, run)
        round_options["ipopt.max_iter"] = min(int(round_options["ipopt.max_iter"]), iterations)
        if seconds < s.max_wall_time_s:  # else the setting's own wall limit governs
            round_options["ipopt.max_cpu_time"] = seconds
    if state.multipliers:
        round_options.update(_WARM)
    # early rounds only need a step, not the optimum inside their trust region
    capped = s.round_iter_cap > 0 and number <= s.max_rounds // 2 and not state.uncapped
    if capped:
        round_options["ipopt.max_iter"] = min(
            s.round_iter_cap, int(round_options["ipopt.max_iter"])
        )
        if setup.quasi_newton:
            round_options["ipopt.hessian_approximation"] = "limited-memory"
    if setup.layout.free_time:
        # a free t*: a looser optimality tolerance (settings.free_time_tol), looser still
        # while t* is held, where a round only has to reach a feasible start
        round_options["ipopt.tol"] = s.free_time_tol * (10.0 if state.time_frozen else 1.0)
    return round_options, capped


def _failed_round_cap(p: PlanningProblem, run: _Run) -> tuple[int, float]:
    """IPOPT iterations and CPU seconds of a round after a failed one (``_FAILED_ROUND_*``)."""
    s = p.settings
    seconds = max(_FAILED_ROUND_FLOOR_S, _FAILED_ROUND_FACTOR * run.longest_round_s)
    return min(_FAILED_ROUND_ITER, s.ipopt_max_iter), min(seconds, s.max_wall_time_s)


def _escalate(
    setup: _Setup,
    state: _State,
    run: _Run,
    rnd: _Round,
    progress: Callable[[str], None] | None,
) -> None:
    """After a failed round, change what the next one holds; raise when nothing is left."""
    p, layout, st, g = setup.problem, setup.layout, rnd.st, rnd.g
    failed = (
        f"round {rnd.number}: no plan inside this round's trust region ({rnd.status}), continuing: "
    )
    if state.time_frozen:
        state.time_frozen = False  # no feasible point at this t*: let it move
        _report(progress, failed + "t* is free from the next round")
        return
    if state.ball and _ball_binds(st, g):
        # the ball may be what makes this round infeasible: the box of the same radius
        # gives sqrt(d) times the room along a diagonal, at once and without more rows
        # (clutter12: with the ball kept and delta widened to 16 m instead, 42k rows
        # and 184 s against 7.2k rows and 39 s)
        state.ball = False
        _report(
            progress,
            failed + f"the next rounds move control points up to {state.radius:.2f} m "
            "per axis instead of in norm",
        )
        return
    if run.escalations < _MAX_ESCALATIONS:
        points_new, durations_new = layout.points(rnd.z_new), layout.durations(rnd.z_new)
        clear = not violations(p, state.grid, state.pair_grids, points_new, durations_new)
        halved = _halve_violated_pieces(st, g, state) if clear else ""
        if halved:
            # IPOPT's last point meets every limit but not the rows: the sufficient
            # conditions are too coarse there (an obstacle face held over a piece that
            # needs two), so the pieces of the violated rows are halved
            run.escalations += 1
            _report(progress, failed + halved)
            return
    binds = _binds(run.z, rnd.z_new, rnd.step, setup.lbz_fence, setup.ubz_fence)
    coarse = state.grid.size - 1 < _COARSE_PAIR_PIECES and _pair_rows_violated(st, g)
    if run.escalations < _MAX_ESCALATIONS and (binds or coarse):
        # the trust region, obstacle pieces too long for one face each, or pair
        # pieces too long for their coefficients to prove a close pass, may be what
        # makes this round infeasible: widen the one, halve the others
        run.escalations += 1
        if binds:
            state.refine_delta = 0.0
            state.delta *= 4.0
            state.time_step *= 4.0
            state.obstacle_grid = [_bisect(g) for g in state.obstacle_grid]
        if coarse:
            state.grid = _bisect(state.grid)
        _report(
            progress,
            failed
            + (f"trust radius {state.delta:.2f} m, obstacle pieces halved" if binds else "")
            + (" and " if binds and coarse else "")
            + ("pair pieces halved" if coarse else ""),
        )
        return
    raise _failure(p, state, run, layout.points(rnd.z_new), layout.durations(rnd.z_new))


def _accept_round(
    setup: _Setup,
    state: _State,
    run: _Run,
    rnd: _Round,
    progress: Callable[[str], None] | None,
) -> bool:
    """Move to a round's point and set up the next round; is there one?"""
    layout, early = setup.layout, rnd.early
    if early and rnd.violation > 1e-6:
        state.uncapped = True  # stuck infeasible: let the next rounds converge or fail
    _keep_multipliers(setup, state, rnd)
    tr_active = (
        _binds(run.z, rnd.z_new, rnd.step, setup.lbz_fence, setup.ubz_fence)
        or early
        or _ball_binds(rnd.st, rnd.g)
    )
    if rnd.capped and not early and rnd.status in _SUCCESS:
        # IPOPT converged inside the trust region within the cap: from here on the rounds
        # re-centre or refine (tightness splits) near an optimum, where capped rounds
        # stopped short and rebuilt the NLP (circle-antipodal128: after its first
        # converged round, 9 rounds of 119 iterations, 6 of 112 uncapped)
        state.uncapped = True
    moved = (
        float(np.max(np.abs(rnd.z_new - run.z)[: layout.n_position], initial=0.0)) * layout.scale
    )
    radius = state.radius
    if tr_active:
        state.refine_delta = 0.0  # a refinement round that needed more room: the full delta
    _widen_on_a_long_walk(setup, state, rnd, tr_active)
    if early and moved < 0.5 * state.delta:
        # IPOPT, not the trust region, limits this round: restarting it every 15
        # iterations only rebuilt the NLP (circle-antipodal64-3d: 13 capped rounds that
        # stepped 0.06-0.5 m of 1 m; uncapped 221 iterations in 7 rounds, not 285 in 18)
        state.uncapped = True
    run.z = rnd.z_new
    run.points = layout.points(run.z)
    run.durations = layout.durations(run.z)
    t3 = time.perf_counter()
    changed = _next_round_changes(setup, state, run, rnd, tr_active, moved)
    run.check_time += time.perf_counter() - t3
    if progress is not None:
        # an early round is capped by design (the next round continues from its point),
        # so IPOPT's Maximum_Iterations_Exceeded there is progress, not a failure
        shown = "capped early round, continuing" if early else rnd.status
        progress(
            f"round {rnd.number}: {shown}, {rnd.st.m} conditions on {run.n_pairs} pairs, "
            f"{rnd.iterations} iterations, "
            f"largest step {moved:.2f} m of {radius:.2f} m, {time.perf_counter() - rnd.started:.2f} s"
            + (", trust region binds" if tr_active else "")
            + (", t* held" if rnd.held else "")
        )
    return tr_active or changed or rnd.status not in _SUCCESS


def _widen_on_a_long_walk(setup: _Setup, state: _State, rnd: _Round, tr_active: bool) -> None:
    """Double the trust radius after ``_WALK_ROUNDS`` converged rounds that all bound it.

    A plan far from its guess (a routed guess around a dense cluster whose optimum threads
    its gaps) walked there 1 m per round: dense-cluster10 ran all 30 rounds with the trust
    region binding. Only converged, feasible rounds count, and the radius grows to at most
    ``_WALK_MAX`` times its start.
    """
    walking = tr_active and not rnd.early and rnd.status in _SUCCESS and rnd.violation <= 1e-7
    state.walk = state.walk + 1 if walking else 0
    if state.walk >= _WALK_ROUNDS and state.delta < _WALK_MAX * state.delta0:
        state.delta = min(2.0 * state.delta, _WALK_MAX * state.delta0)
        state.walk = 0


def _keep_multipliers(setup: _Setup, state: _State, rnd: _Round) -> None:
    """The warm start of the next round: this round's multipliers, unless they mislead."""
    st = rnd.st
    state.multipliers = {key: rnd.lam_g[st.rows_of(b)].copy() for b, key in enumerate(st.keys)}
    if rnd.early and (
        rnd.held
        or setup.layout.free_time
        or (rnd.violation > 1e-6 and _dual_infeasibility(rnd.stats) > 1.0)
    ):
        # a capped round at a held t* stops far from its central path: its multipliers
        # started the next round at a dual infeasibility of 1e6 and a Hessian shift of
        # 1e5 (show25: 36 iterations instead of 20). With a free t* they are worse: their
        # size scales IPOPT's dual tolerance, and the next round "converged" in 2
        # iterations at the t* the capped round had wandered to (a 6-vehicle minimum-time
        # mission at t* = 24.5 s instead of 2.24 s). Capped fixed-time rounds, by
        # contrast, warm-start well (circle-antipodal64: 57 iterations, 462 without),
        # unless they end infeasible and far from stationary (dual infeasibility above 1
        # for an objective normalised to about 1): 16 Crazyflies swapping two rows in 3-D
        # ended round 1 at 2e6 with a Hessian shift of 2e4, and its multipliers made the
        # next round 111 iterations and 85 s, against 96 and 6.8 s without them.
        # circle-antipodal128 ends its capped round 1 infeasible too, but at 0.03 and no
        # shift: there the multipliers help (384 iterations, 457 without them)
        state.multipliers = {}


def _next_round_changes(
    setup: _Setup, state: _State, run: _Run, rnd: _Round, tr_active: bool, moved: float
) -> bool:
    """Free a held t*, add speed rows, or split pieces that are not tight; changed any?"""
    changed = False
    if state.time_frozen and rnd.violation <= 1e-7 and not rnd.early:
        # feasible geometry at a converged held round: now optimise t* too (not after a
        # capped one, module docstring). The held rounds' multipliers start the
        # freed round (show25 at free_time_tol 1e-4: 16 iterations, 20 + 10 in two rounds
        # without them; at tol 1e-7 they cost more than they save, 35 + 33 vs 33 + 17)
        state.time_frozen = False
        changed = True
    late = _needs_dynamics(run.points, run.durations, setup.lim, 1.0) & ~state.dynamics_on
    if late.any():
        state.dynamics_on |= late
        changed = True
    if _update_stops(setup.problem, setup.layout, state, run.points, run.durations):
        changed = True
    if tr_active or changed or rnd.status not in _SUCCESS:
        return changed
    if state.refine_rounds < _MAX_REFINE_ROUNDS:
        p = setup.problem
        splits = _tightness_splits(
            p.n,
            rnd.st,
            rnd.g,
            state,
            run.points,
            run.durations,
            setup.lim,
            p.settings.tightness_tol,
            _pair_stops(setup.layout, state),
        )
        if splits:
            state.pair_grids.update(splits)
            state.refine_rounds += 1
            changed = True
            state.refine_delta = min(
                state.delta, max(_REFINE_RADIUS * moved, _REFINE_FLOOR * state.delta)
            )
    return changed


def _finish(setup: _Setup, state: _State, run: _Run, t_begin: float) -> Plan:
    """The plan at the last round's point, after the final check (SolveFailure if none)."""
    p = setup.problem
    if run.status not in _SUCCESS:
        assert run.st is not None
        raise _failure(p, state, run, run.points, run.durations)
    t4 = time.perf_counter()
    final_check(p, state.grid, state.pair_grids, run.points, run.durations)
    run.check_time += time.perf_counter() - t4
    trajectories = tuple(
        Trajectory(np.array([0.0, run.durations[i]]), run.points[i][None]) for i in range(p.n)
    )
    stats_out = SolverStats(
        build_time_s=run.build_time,
        solve_time_s=run.solve_time,
        iterations=run.iterations,
        n_constraints=int(run.st.m) if run.st is not None else 0,
        n_pair_rounds=run.rounds,
        n_variables=setup.layout.nz,
        status=run.status,
        check_time_s=run.check_time,
        total_time_s=time.perf_counter() - t_begin,
        n_pairs_constrained=run.n_pairs,
    )
    return Plan(p.names, trajectories, stats_out)


def _slowest_when_energy_from_rest(p: PlanningProblem) -> PlanningProblem:
    r"""Minimum energy with a free t* and every vehicle at rest at both ends: t* = its upper bound.

    Any plan flown s >= 1 times slower, :math:`y_i(t) = x_i(t / s)` for every vehicle, keeps
    its paths and ends (zero velocity, zero or free acceleration), its pair distances at
    corresponding times, and lowers every speed and acceleration (v_d,min is 0 at a rest end),
    while its energy :math:`\int \|\ddot y\|^2 dt` is :math:`s^{-3}` times that of x. So
    the optimum has t* at ``t_final_bounds[1]``, and the problem is solved with t* fixed
    there. Left free, IPOPT pushed t* against its bound along an ever flatter objective: a
    fuzzed 3-Crazyflie mission ran out of its 1000 iterations in the first free round.
    """
    if p.t_final is not None or p.objective != "energy" or not np.all(p.at_rest):
        return p
    return replace(p, t_final=float(p.t_final_bounds[1]))


def _failure(
    p: PlanningProblem, state: _State, run: _Run, points: FloatArray, durations: FloatArray
) -> SolveFailure:
    """The diagnosis of a failed solve at IPOPT's last point (``planner.diagnosis``).

    IPOPT is a local solver: the diagnosis is not a proof, and it says what was tried (the
    rounds, the initial guess, the trust radius). A round stopped by the failed-round cap
    (``_FAILED_ROUND_ITER``) is reported as the planner's cap, not as a settings limit.
    """
    status = run.status
    if run.cap_stopped:
        iterations, seconds = run.cap
        status = (
            f"{status} on the planner's cap of {iterations} iterations and {seconds:.0f} s "
            "for rounds after a failed one"
        )
    guess = "bent straight lines"
    if run.routed:
        guess += (
            f", {run.routed} vehicle{'s' if run.routed > 1 else ''} routed through the free "
            "space between the obstacles"
        )
    tried = (
        f"; tried: {run.rounds} lazy round{'s' if run.rounds > 1 else ''} "
        f"({run.failed_rounds} without a plan inside the trust region), "
        f"{run.iterations} IPOPT iterations, from an initial guess of {guess}, trust radius "
        f"up to {state.delta:.3g} m"
    )
    found = violations(p, state.grid, state.pair_grids, points, durations)
    return SolveFailure(diagnose(p, status, run.iterations, found, tried), run.status, found)
