r"""The planner's certified checks against the desired limits (not the planning margins).

- :func:`final_check` runs on the solved plan before it is returned: the certified minimum
  separation (3) must be at least E and the certified speed and acceleration bounds must meet
  (1a)-(1b) (:mod:`fleetsync.planner.extrema`), else :class:`PlanningInfeasible`. A failure is never
  returned as a plan.
- :func:`check_determined` runs before the solve on the curves that have no free coordinate
  (``Layout.determined``): the NLP cannot change them, so they get no rows of their own; and
  on the pairs of curves of fixed shape that no free t* separates.

The comparison of certified bounds with the limits (:func:`limit_excess`) is the one used
by these checks and by the diagnosis (``planner.diagnosis.violations``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.constraint_names import Constraint
from fleetsync.planner.extrema import DynamicsBounds, dynamics_bounds, pair_minimum
from fleetsync.planner.formulation import Layout, restriction
from fleetsync.planner.pairs import pair_table
from fleetsync.planner.problem import PlanningInfeasible, PlanningProblem

__all__ = ["LimitExcess", "check_determined", "final_check", "limit_excess"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: relative width of the squared speed and acceleration intervals of the checks
CHECK_REL_TOL = 1e-6


@dataclass(frozen=True)
class LimitExcess:
    """One limit of (1a)-(1b) against one end of the certified intervals, per vehicle.

    Attributes
    ----------
    constraint : Constraint
    value : ndarray (n,)
        The compared bound (m/s or m/s^2).
    limit : ndarray (n,)
        The desired limit.
    violated : ndarray of bool (n,)
        value beyond the limit (a vacuous lower bound v_d,min = 0 is never violated).
    amount : ndarray (n,)
        Relative violation: v / v_d,max - 1, 1 - v / v_d,min (0 where v_d,min = 0),
        a / a_d,max - 1.
    """

    constraint: Constraint
    value: FloatArray
    limit: FloatArray
    violated: BoolArray
    amount: FloatArray


def limit_excess(
    bounds: DynamicsBounds,
    v_min: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
    *,
    attained: bool,
) -> tuple[LimitExcess, ...]:
    """Compare the certified bounds with (1a)-(1b).

    ``attained=False`` compares the sound ends (upper bound of a maximum, lower bound of a
    minimum): no violation proves the limit. ``attained=True`` compares the values the curve
    reaches: a violation there is real (the diagnosis blames only those).
    """
    if attained:
        s_max, s_min, a_top = bounds.speed_max_lower, bounds.speed_min_upper, bounds.accel_max_lower
    else:
        s_max, s_min, a_top = bounds.speed_max_upper, bounds.speed_min_lower, bounds.accel_max_upper
    slow_ref = np.where(v_min > 0, v_min, 1.0)
    return (
        LimitExcess(Constraint.SPEED_MAX, s_max, v_max, s_max > v_max, s_max / v_max - 1.0),
        LimitExcess(
            Constraint.SPEED_MIN,
            s_min,
            v_min,
            (v_min > 0) & (s_min < v_min),
            np.where(v_min > 0, 1.0 - s_min / slow_ref, 0.0),
        ),
        LimitExcess(Constraint.ACCEL_MAX, a_top, a_max, a_top > a_max, a_top / a_max - 1.0),
    )


def _raise_dynamics(
    excess: Sequence[LimitExcess],
    names: Sequence[str],
    what: str,
    suggestion: str,
    proved: bool = True,
) -> None:
    """PlanningInfeasible for the first violated limit, naming every vehicle violating it.

    ``what`` is formatted with ``name`` (the first such vehicle) and followed by the bound
    and the limit.
    """
    for row in excess:
        if np.any(row.violated):
            bad = np.flatnonzero(row.violated)
            k = int(bad[0])
            unit = row.constraint.unit
            raise PlanningInfeasible(
                row.constraint,
                [names[int(q)] for q in bad],
                what.format(name=names[k])
                + f" {row.value[k]:.6g} {unit}, limit {row.limit[k]:g} {unit}",
                suggestion,
                each_alone=True,  # a curve no free control point can change
                proved=proved,
            )


def final_check(
    p: PlanningProblem,
    grid: FloatArray,
    pair_grids: dict[tuple[int, int], FloatArray],
    points: FloatArray,
    durations: FloatArray,
) -> None:
    """The planner's own certified check of a solved plan against the desired limits.

    Raises
    ------
    PlanningInfeasible
        The certified separation lower bound is below E, or a certified speed or
        acceleration bound leaves (1a)-(1b).
    """
    sep = pair_minimum(p.n, grid, pair_grids, points, durations, p.clearance)
    if sep.lower < p.clearance:
        i, j = sep.pair
        raise PlanningInfeasible(
            Constraint.CLEARANCE,
            [p.names[i], p.names[j]],
            f"the solved plan's certified separation of {p.names[i]} and {p.names[j]} is "
            f"{sep.lower:.9g} m near t = {sep.t_s:.3f} s, below E = {p.clearance:g} m",
            "raise settings.margin or reduce E slightly",
            proved=False,  # the solver's plan falls short, not the problem
        )
    bounds = dynamics_bounds(points, durations, CHECK_REL_TOL)
    _raise_dynamics(
        limit_excess(bounds, p.v_min, p.v_max, p.a_max, attained=False),
        p.names,
        "the solved plan's certified bound for {name} is",
        "raise settings.margin or relax the limit slightly",
        proved=False,
    )


def check_determined(
    p: PlanningProblem, layout: Layout, points: FloatArray, durations: FloatArray
) -> None:
    """Certified checks of the curves that have no free coordinate (``Layout.determined``).

    Such a curve is fixed by its end points, boundary conditions and t* (fixed), so the NLP
    cannot change it: it gets no rows of its own (a constant row whose coefficient hull is
    conservative could make the NLP infeasible for a curve that meets the limit), and it is
    checked here instead against the desired limits, with the same certified extrema as
    the final check. Its pairs with free vehicles keep their rows; a pair of two determined
    curves is constant, gets no rows, and is checked here too. So are the pairs of curves of
    fixed shape that a free t* cannot separate (:func:`_check_rigid_pairs`): the NLP would
    only fail on them after its iterations, and blame the final time.

    Raises
    ------
    PlanningInfeasible
        Naming the limit and every determined vehicle that violates it.
    """
    suggestion = "raise the degree (free control points) or change the boundary velocities"
    if layout.free_time:
        _check_rigid_pairs(p, layout, points, durations, suggestion)
    fixed = np.flatnonzero(layout.determined)
    if fixed.size == 0:
        return
    names = p.names
    fixed_names = [names[q] for q in fixed]
    bounds = dynamics_bounds(points[fixed], durations[fixed], CHECK_REL_TOL)
    _raise_dynamics(
        limit_excess(bounds, p.v_min[fixed], p.v_max[fixed], p.a_max[fixed], attained=False),
        fixed_names,
        "the curve of {name} is fixed by its end points, boundary velocities and t* (no free "
        f"control point at degree {p.degree}), and its certified bound is",
        "raise the degree (free control points), change the boundary velocities or "
        "the final time, or relax the limit",
    )
    if fixed.size > 1:
        _check_fixed_pairs(p, fixed, points, durations, suggestion, "are fixed")
    if p.geofence is not None:
        lo, hi = p.geofence
        coords = points[fixed].transpose(0, 2, 1).reshape(-1, layout.N + 1)  # (f*3, N+1)
        c_lo, _, _ = bz.certified_minimum_batch(coords, 1e-9)
        _, c_hi, _ = bz.certified_maximum_batch(coords, 1e-9)
        out = (c_lo.reshape(-1, 3) < lo - 1e-6) | (c_hi.reshape(-1, 3) > hi + 1e-6)
        bad = np.flatnonzero(out.any(axis=1))
        if bad.size:
            raise PlanningInfeasible(
                Constraint.GEOFENCE,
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
                    Constraint.OBSTACLE,
                    [names[q]],
                    f"the fixed curve of {names[q]} (no free control point) comes within "
                    f"{d:.4g} m (certified lower bound) of obstacle {k} "
                    f"({ob.kind}), required {p.obstacle_clearance:g} m",
                    suggestion + ", or move the obstacle",
                )


def _check_rigid_pairs(
    p: PlanningProblem, layout: Layout, points: FloatArray, durations: FloatArray, suggestion: str
) -> None:
    """Pairs of curves of fixed shape that a free t* cannot separate.

    A curve whose control points depend on no variable (``Layout.shape_fixed``: e.g. degree
    5 from hover to hover) still has a free t*. With a free t* the vehicles arrive together
    (arrival offsets need a fixed t*), so two such curves are at the same fraction
    tau = t / t* of their paths at every t*: their distance at tau, and its minimum, do not
    depend on t*. They are checked once, at the guess's t*, with the vehicles that hold their
    start (constant curves).
    """
    rigid = np.flatnonzero(layout.shape_fixed)
    if rigid.size > 1 and not np.all(layout.determined[rigid]):
        _check_fixed_pairs(
            p, rigid, points, durations, suggestion,
            f"have fixed shapes (no free control point at degree {p.degree}) that no final "
            "time separates",
        )  # fmt: skip


def _check_fixed_pairs(
    p: PlanningProblem,
    fixed: NDArray[np.int64],
    points: FloatArray,
    durations: FloatArray,
    suggestion: str,
    how: str,
) -> None:
    """Pairs of two fixed curves, on the shared time grid (arrivals are breaks); ``how``
    completes "the curves of a and b ..." in the message."""
    names = p.names
    u = durations[fixed] / float(np.max(durations))
    grid = np.unique(np.r_[np.linspace(0.0, 1.0, p.pieces + 1), u[u < 1.0]])
    table = pair_table(fixed.size, grid, {}, points[fixed], durations[fixed])
    lower, upper, tau = bz.certified_minimum_batch(table.coeffs, 1e-7 * p.clearance**2)
    bad = lower < p.clearance**2
    if np.any(bad):
        k = int(np.argmin(lower))
        i, j = int(fixed[table.i[k]]), int(fixed[table.j[k]])
        t_at = float(table.time_at(k, tau[k]))
        who = sorted(
            {names[fixed[q]] for q in np.r_[table.i[bad], table.j[bad]]},
            key=names.index,
        )
        raise PlanningInfeasible(
            Constraint.CLEARANCE,
            who,
            f"the curves of {names[i]} and {names[j]} {how} and come "
            f"{np.sqrt(max(upper[k], 0.0)):.4g} m apart near t = {t_at:.3f} s, "
            f"E = {p.clearance:g} m",
            suggestion + ", or reduce E",
        )
