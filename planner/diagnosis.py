"""Why Problem 1 cannot be met: cheap pre-checks before the NLP, and a diagnosis after it.

The pre-checks are necessary conditions (a violated one proves infeasibility):

- the end points keep the clearance E from each other (t = 0 and after every arrival), from
  every obstacle, and lie in the geofence;
- two vehicles that swap order along an axis share that coordinate at some instant, when
  the geofence's extent across the other axes bounds their distance;
- a straight line is the shortest path, so a vehicle needs
  :math:`\\|x_i^{goal} - x_i^{start}\\| / t_i^* \\le v_{d,\\max}` (with t* at its upper bound when
  it is free);
- a given boundary velocity must lie in [v_d,min, v_d,max] and a given boundary acceleration
  below a_d,max;
- rest to rest over a distance L in time t needs an acceleration of at least 4 L / t^2 at
  some instant (the bang-bang bound);
- a vehicle that arrives at speed v (at least v_d,min when its goal velocity is free, the
  given one's norm otherwise) brakes past its goal, and its stop, whose acceleration stays
  at most 3/2 a_d,max, travels at least v^2 / (3 a_d,max) along the arrival direction
  (:func:`fleetsync.geometry.braking.shortest_stop_m`) before its velocity along it first
  vanishes; the stop must stay in the geofence, so the fence must reach that far from the
  goal along the given direction (its support function) or, for a free one, in some
  direction (the distance to its farthest corner) (:func:`_check_stops`).

After an IPOPT failure the planner measures IPOPT's last point against the desired limits
themselves (:class:`Violation`: certified extrema and attained values, not the Bernstein
coefficient rows, which are sufficient conditions with a planning margin and can be violated
by a point that meets every limit). Only a limit that the point actually violates is blamed;
a point that violates none is a solver stop (an iteration or time limit, or another IPOPT
failure), and the diagnosis names IPOPT's status and the setting to raise. When IPOPT
declares the problem infeasible and a speed or acceleration limit is worst, the planner
checks the blame with re-plans (:func:`explain_failure`): every vehicle alone (all that
cannot meet the limit alone are named), then the fleet without speed and acceleration
limits (if that is infeasible too, the clearance binds whatever the time or v_d,max, and it
is blamed instead). A failure is never returned as a plan.

Only the pre-checks (and the checks of curves no free control point can change) prove a
problem infeasible (``PlanningInfeasible.proved``: "no plan can meet it"). IPOPT is a local
solver: its failure, and a re-plan's failure alone, are stated as "the local solver found
no solution" (or "found no plan for ... even when planned alone"), with what was tried and
what else to try, never as "cannot meet".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry import bernstein as bz
from fleetsync.geometry.constraint_names import Constraint
from fleetsync.planner.checks import limit_excess
from fleetsync.planner.extrema import dynamics_bounds
from fleetsync.planner.pairs import pair_table
from fleetsync.planner.plan import Plan
from fleetsync.planner.problem import PlanningInfeasible, PlanningProblem

__all__ = [
    "SolveFailure",
    "Violation",
    "diagnose",
    "explain_failure",
    "pre_check",
    "round_down",
    "round_up",
    "solver_stop",
    "violations",
]

FloatArray = NDArray[np.float64]


def round_up(x: float, digits: int = 4) -> float:
    """x rounded up to ``digits`` significant digits: a hint "at least" that still holds."""
    if x == 0.0 or not math.isfinite(x):
        return x
    near = float(f"{x:.{digits}g}")
    if near >= x:
        return near
    step = 10.0 ** (math.floor(math.log10(abs(near))) - digits + 1)
    return float(f"{near + step:.{digits}g}")


def round_down(x: float, digits: int = 4) -> float:
    """x rounded down to ``digits`` significant digits: a hint "at most" that still holds."""
    return -round_up(-x, digits)


def _check_stops(p: PlanningProblem) -> None:
    r"""The stop after arrival must fit in the geofence (module docstring, last pre-check).

    With arrival speed v and braking limit A = a_d,max the stop reaches at least
    d = v^2 / (3 A) from the goal g along the arrival direction u. The geofence [lo, hi]
    reaches :math:`h(u) = \sum_d \max(u_d (hi_d - g_d), u_d (lo_d - g_d))` along u, and at
    most :math:`\|\max(hi - g, g - lo)\|` (its farthest corner) along any u; d beyond that
    proves that no plan's stop stays inside.
    """
    from fleetsync.geometry.braking import shortest_stop_m

    if p.geofence is None:
        return
    lo, hi = p.geofence
    given = np.all(np.isfinite(p.goal_velocities), axis=1)
    v_goal = np.where(given[:, None], np.nan_to_num(p.goal_velocities), 0.0)
    speed = np.where(given, np.linalg.norm(v_goal, axis=1), p.v_min)
    need = shortest_stop_m(speed, p.a_max)
    for i in np.flatnonzero((speed > 0.0) & ~p.holds_still):
        g = p.goals[i]
        room = np.maximum(hi - g, g - lo)
        if given[i]:
            u = v_goal[i] / speed[i]
            reach = float(np.sum(np.maximum(u * (hi - g), u * (lo - g))))
            axis = int(np.argmax(np.abs(u)))
            widen = (need[i] - reach) / abs(float(u[axis]))
            side = "max" if u[axis] > 0 else "min"
            how = f"along its given goal velocity {v_goal[i].tolist()} m/s"
        else:
            reach = float(np.linalg.norm(room))
            axis = int(np.argmax(room))
            rest = reach**2 - room[axis] ** 2
            widen = math.sqrt(max(need[i] ** 2 - rest, 0.0)) - float(room[axis])
            side = "max" if hi[axis] - g[axis] >= g[axis] - lo[axis] else "min"
            how = (
                f"in any direction (its goal velocity is free, so it arrives at v_d,min = "
                f"{p.v_min[i]:g} m/s or faster)"
            )
        if reach >= need[i]:
            continue
        name = p.names[i]
        a_top = float(p.a_max[i])
        v_fit = math.sqrt(3.0 * a_top * reach)
        limit = "goal velocity" if given[i] else "v_d,min"
        raise PlanningInfeasible(
            Constraint.GEOFENCE,
            [name],
            f"proved before any solve: {name} arrives at {g.tolist()} m at {speed[i]:g} m/s, "
            f"and any stop after arrival within the braking limit a_d,max = {a_top:g} m/s^2 "
            f"(the stop's acceleration stays at most 1.5 a_d,max) travels at least v^2 / "
            f"(3 a_d,max) = {need[i]:.4g} m along its arrival direction, but the geofence "
            f"{lo.tolist()} .. {hi.tolist()} m reaches only {reach:.4g} m from that goal {how}",
            f"widen the geofence by at least {round_up(widen):g} m toward {side} "
            f"{'xyz'[axis]} beyond {name}'s goal, lower its {limit} to at most "
            f"{round_down(v_fit):g} m/s, or end at rest there (goal velocity [0, 0, 0], "
            "with v_d,min = 0)",
            targets={} if given[i] else {"v_min": round_down(v_fit)},
            each_alone=True,
        )


def _pairs_closer(points: FloatArray, limit: float) -> tuple[NDArray[np.int64], ...]:
    n = points.shape[0]
    iu, ju = np.triu_indices(n, 1)
    d = np.linalg.norm(points[iu] - points[ju], axis=1)
    bad = d < limit
    return iu[bad], ju[bad], d[bad]


def pre_check(p: PlanningProblem, margin: float) -> None:
    """Raise PlanningInfeasible if a necessary condition (module docstring) fails."""
    names = p.names
    e_plan = p.clearance * (1.0 + margin)
    for label, pts, when in (("start", p.starts, "t = 0"), ("goal", p.goals, "the end")):
        iu, ju, d = _pairs_closer(pts, e_plan)
        if iu.size:
            k = int(np.argmin(d))
            raise PlanningInfeasible(
                Constraint.CLEARANCE,
                sorted({names[i] for i in np.r_[iu, ju]}),
                f"the {label} points of {names[iu[k]]} and {names[ju[k]]} are {d[k]:.9g} m apart "
                f"at {when}, closer than E (1 + margin) = {e_plan:.9g} m, the clearance the "
                "planner keeps",
                f"reduce E to at most {round_down(float(d.min()) / (1.0 + margin), 6):g} m or "
                f"move the {label} points apart",
                targets={"clearance": round_down(float(d.min()) / (1.0 + margin), 6)},
            )
    if p.geofence is not None:
        lo, hi = p.geofence
        for label, pts in (("start", p.starts), ("goal", p.goals)):
            out = np.flatnonzero(np.any((pts < lo - 1e-9) | (pts > hi + 1e-9), axis=1))
            if out.size:
                raise PlanningInfeasible(
                    Constraint.GEOFENCE,
                    [names[i] for i in out],
                    f"the {label} of {names[out[0]]} {pts[out[0]].tolist()} m is outside the "
                    f"geofence {lo.tolist()} .. {hi.tolist()} m",
                    f"move the {label} inside or enlarge the geofence",
                )
    _check_stops(p)
    _check_passing(p, margin)
    need_clear = p.obstacle_clearance * (1.0 + margin)
    for k, ob in enumerate(p.obstacles):
        for label, pts in (("start", p.starts), ("goal", p.goals)):
            d = np.asarray(ob.signed_distance(pts))
            hit = np.flatnonzero(d < need_clear)
            if hit.size:
                where = "inside" if d[hit[0]] < 0 else f"{d[hit[0]]:.3g} m from"
                raise PlanningInfeasible(
                    Constraint.OBSTACLE,
                    [names[i] for i in hit],
                    f"the {label} of {names[hit[0]]} is {where} obstacle {k} "
                    f"({ob.kind}), required clearance "
                    f"{p.obstacle_clearance:g} m",
                    f"move the obstacle or the {label}, or lower the obstacle clearance",
                )
    length = np.linalg.norm(p.goals - p.starts, axis=1)
    t_top = p.t_final if p.t_final is not None else p.t_final_bounds[1]
    durations = t_top + p.arrival_offsets
    v_hi = p.v_max * (1.0 - margin)
    slow = np.flatnonzero(length > v_hi * durations)
    if slow.size:
        # the vehicle that needs the most time sets the time; each needs its own speed
        need_t = length / v_hi - p.arrival_offsets
        w = int(slow[np.argmax(need_t[slow])])
        which = "final time" if p.t_final is not None else "upper bound of the free final time"
        t_hint = round_up(float(need_t[w]))
        order = slow[np.argsort(-need_t[slow], kind="stable")]
        v_hints = [round_up(float(length[i] / durations[i] / (1 - margin))) for i in order]
        listed = [f"of {names[i]} to {v:g} m/s" for i, v in zip(order[:4], v_hints, strict=False)]
        if order.size > 4:
            listed.append(f"of {order.size - 4} more vehicles (their straight lines / t*)")
        raise PlanningInfeasible(
            Constraint.SPEED_MAX,
            [names[i] for i in slow],
            f"{names[w]} must cover at least {length[w]:.4g} m (the straight line) in "
            f"{durations[w]:.4g} s, {length[w] / durations[w]:.4g} m/s > v_d,max = "
            f"{p.v_max[w]:g} m/s",
            f"raise the {which} to at least {t_hint:g} s or v_d,max {' and '.join(listed)}",
            targets={
                "t_final" if p.t_final is not None else "t_final_max": t_hint,
                "v_max": max(v_hints),
            },
            each_alone=True,
        )
    _check_boundary(p, margin, length, durations)


def _check_passing(p: PlanningProblem, margin: float) -> None:
    """Two vehicles that swap order along an axis must pass each other inside the geofence.

    If :math:`(s_a - s_b)_k` and :math:`(g_a - g_b)_k` have opposite signs, the continuous
    :math:`(x_a - x_b)_k` (each vehicle holds its goal after arriving) is 0 at some instant,
    when the two are at most the geofence's extent across the other axes apart: below
    E (1 + margin), no plan can keep them E apart.
    """
    if p.geofence is None or p.n < 2:
        return
    lo, hi = (np.asarray(b, dtype=np.float64) for b in p.geofence)
    extent2 = (hi - lo) ** 2
    e_plan = p.clearance * (1.0 + margin)
    iu, ju = np.triu_indices(p.n, 1)
    swap = (p.starts[iu] - p.starts[ju]) * (p.goals[iu] - p.goals[ju]) < 0.0  # (pairs, 3)
    for axis in range(3):
        room = float(np.sqrt(extent2.sum() - extent2[axis]))
        hit = np.flatnonzero(swap[:, axis])
        if room >= e_plan or not hit.size:
            continue
        pairs = sorted({int(v) for v in np.r_[iu[hit], ju[hit]]})
        a, b = p.names[iu[hit[0]]], p.names[ju[hit[0]]]
        label = "xyz"[axis]
        others = "".join(c for k, c in enumerate("xyz") if k != axis)
        limit = round_down(room / (1.0 + margin), 6)
        raise PlanningInfeasible(
            Constraint.CLEARANCE,
            [p.names[i] for i in pairs],
            f"{a} and {b} swap order along {label} between their starts and goals, so at "
            f"some instant they share that coordinate, where the geofence (extent across "
            f"{others}) leaves them at most {room:.4g} m apart, less than E = "
            f"{p.clearance:g} m (E (1 + margin) = {e_plan:.6g} m, the clearance the planner "
            "keeps)",
            f"reduce E to at most {limit:g} m or enlarge the geofence across {others}",
            targets={"clearance": limit},
        )


def _check_boundary(
    p: PlanningProblem, margin: float, length: FloatArray, durations: FloatArray
) -> None:
    names = p.names
    for label, vel in (("start", p.start_velocities), ("goal", p.goal_velocities)):
        given = np.all(np.isfinite(vel), axis=1)
        speed = np.linalg.norm(np.where(given[:, None], vel, 0.0), axis=1)
        fast = np.flatnonzero(given & (speed > p.v_max * (1.0 - margin)))
        if fast.size:
            i = fast[0]
            raise PlanningInfeasible(
                Constraint.SPEED_MAX,
                [names[k] for k in fast],
                f"the {label} velocity of {names[i]} has speed {speed[i]:.4g} m/s > v_d,max = "
                f"{p.v_max[i]:g} m/s",
                f"lower the {label} velocity or raise v_d,max",
                each_alone=True,
            )
        slow = np.flatnonzero(given & (speed < p.v_min * (1.0 + margin)) & (p.v_min > 0))
        if slow.size:
            i = slow[0]
            if speed[i] > 0.0:
                floor = round_down(float(speed[i]) / (1.0 + margin))
                hint = f"raise the {label} speed or lower v_d,min of {names[i]} to {floor:g} m/s"
                targets = {"v_min": floor}
            else:
                hint = (
                    f"{names[i]} is at rest at its {label}: allow hovering with v_d,min = 0 (and a "
                    "physical v_min of 0), or give it a moving boundary velocity"
                )
                targets = {"v_min": 0.0}
            raise PlanningInfeasible(
                Constraint.SPEED_MIN,
                [names[k] for k in slow],
                f"the {label} velocity of {names[i]} has speed {speed[i]:.4g} m/s < v_d,min = "
                f"{p.v_min[i]:g} m/s",
                hint,
                targets=targets,
                each_alone=True,
            )
    for label, acc in (("start", p.start_accelerations), ("goal", p.goal_accelerations)):
        given = np.all(np.isfinite(acc), axis=1)
        mag = np.linalg.norm(np.where(given[:, None], acc, 0.0), axis=1)
        big = np.flatnonzero(given & (mag > p.a_max * (1.0 - margin)))
        if big.size:
            i = big[0]
            raise PlanningInfeasible(
                Constraint.ACCEL_MAX,
                [names[k] for k in big],
                f"the {label} acceleration of {names[i]} is {mag[i]:.4g} m/s^2 > a_d,max = "
                f"{p.a_max[i]:g} m/s^2",
                f"lower the {label} acceleration or raise a_d,max",
                each_alone=True,
            )
    rest = np.all(np.isfinite(p.start_velocities), axis=1) & np.all(
        np.isfinite(p.goal_velocities), axis=1
    )
    rest &= np.all(np.nan_to_num(p.start_velocities) == 0, axis=1)
    rest &= np.all(np.nan_to_num(p.goal_velocities) == 0, axis=1)
    need = 4.0 * length / durations**2
    a_hi = p.a_max * (1.0 - margin)
    hard = np.flatnonzero(rest & (need > a_hi))
    if hard.size:
        # 4 L / t_i^2 <= a_d,max (1 - margin) with t_i = t* + o_i
        need_t = 2.0 * np.sqrt(length / a_hi) - p.arrival_offsets
        i = int(hard[np.argmax(need_t[hard])])
        which = "final time" if p.t_final is not None else "upper bound of the free final time"
        t_hint = round_up(float(need_t[i]))
        a_hint = round_up(float(need[i] / (1.0 - margin)))
        raise PlanningInfeasible(
            Constraint.ACCEL_MAX,
            [names[k] for k in hard],
            f"{names[i]} flies {length[i]:.4g} m rest to rest in {durations[i]:.4g} s, which needs "
            f"at least 4 L / t^2 = {need[i]:.4g} m/s^2 > a_d,max = {p.a_max[i]:g} m/s^2",
            f"raise the {which} to at least {t_hint:g} s or a_d,max of {names[i]} to "
            f"{a_hint:g} m/s^2",
            targets={
                "t_final" if p.t_final is not None else "t_final_max": t_hint,
                "a_max": a_hint,
            },
            each_alone=True,
        )


_SUGGEST = {
    Constraint.CLEARANCE: "reduce E, enlarge the geofence or give more time (a longer or free "
    "final time)",
    Constraint.SPEED_MAX: "give more time (final time) or raise v_d,max",
    Constraint.SPEED_MIN: "lower v_d,min (v_d,min = 0 with a physical v_min of 0 allows "
    "hovering) or shorten the final time",
    Constraint.ACCEL_MAX: "give more time (final time) or raise a_d,max",
    Constraint.OBSTACLE: "lower the obstacle clearance, move the obstacle, or give the vehicle "
    "more room",
    Constraint.GEOFENCE: "enlarge the geofence or change the boundary velocities",
}
#: what else to try when the local solver found no plan (appended to its suggestion)
_LOCAL_HINT = (
    "; the local solver may also find a plan from another start: a longer final time, a "
    "higher degree, or a looser clearance first"
)
#: IPOPT statuses that mean it stopped on a limit of its own, not on the problem
LIMIT_STATUSES = {
    "Maximum_Iterations_Exceeded": "settings.ipopt_max_iter",
    "Maximum_WallTime_Exceeded": "settings.max_wall_time_s",
    "Maximum_CpuTime_Exceeded": "settings.max_wall_time_s",
}


@dataclass(frozen=True)
class Violation:
    """A desired limit that a point actually violates (an attained value beyond the limit).

    Attributes
    ----------
    constraint : Constraint
        The violated condition (never ``Constraint.SOLVER``).
    amount : float
        Relative violation, > 0: 1 - d / E, v / v_d,max - 1, 1 - v / v_d,min, a / a_d,max - 1,
        (c - d) / max(c, E) for an obstacle clearance c, excess / max(E, 1 m) for the geofence.
    vehicles : tuple of int
        Every vehicle that violates this limit at the point.
    detail : str
        The worst instance, in SI units.
    """

    constraint: Constraint
    amount: float
    vehicles: tuple[int, ...]
    detail: str


def _limit_hint(status: str, p: PlanningProblem) -> str:
    field = LIMIT_STATUSES.get(status)
    if field is None:
        return ""
    value = getattr(p.settings, field.split(".", 1)[1])
    return f"raise {field} (now {value:g}, IPOPT stopped on it), or "


def solver_stop(
    p: PlanningProblem, status: str, iterations: int, tried: str = ""
) -> PlanningInfeasible:
    """IPOPT stopped without a plan, and its last point violates none of the limits.

    ``tried`` (what the solve tried: rounds, guesses) is appended to the detail.
    """
    field = LIMIT_STATUSES.get(status)
    if field is not None:
        value = getattr(p.settings, field.split(".", 1)[1])
        suggestion = f"raise {field} (now {value:g})"
        other = (
            "settings.max_wall_time_s"
            if field == "settings.ipopt_max_iter"
            else "settings.ipopt_max_iter"
        )
        suggestion += f" or {other}"
        why = "stopped on its limit before it converged"
    else:
        suggestion = (
            "raise settings.ipopt_max_iter or settings.max_wall_time_s, or relax the limits "
            "slightly (or lower settings.margin)"
        )
        why = "ended without a plan that meets the certified conditions with their margin"
    return PlanningInfeasible(
        Constraint.SOLVER,
        [],
        f"IPOPT {why}, with status {status} after {iterations} iterations; its last point "
        "violates none of the limits (clearance, speed, acceleration, obstacles, geofence), "
        f"so nothing shows the problem infeasible{tried}",
        suggestion,
        proved=False,
    )


def diagnose(
    p: PlanningProblem,
    status: str,
    iterations: int,
    violations: list[Violation],
    tried: str = "",
) -> PlanningInfeasible:
    """The diagnosis of a failed solve from the limits its last point violates.

    The worst relative violation is blamed, with every vehicle that violates that limit;
    with no violation it is a solver stop (:func:`solver_stop`). A status that is an IPOPT
    limit (iterations, time) adds the setting to raise to the suggestion. Either way it is
    not a proof (``proved`` is False): IPOPT is a local solver. ``tried`` (what the solve
    tried, e.g. "; tried: 6 rounds ...") is appended to the detail.
    """
    if not violations:
        return solver_stop(p, status, iterations, tried)
    worst = max(violations, key=lambda v: v.amount)
    names = p.names
    vehicles = [names[i] for i in sorted(worst.vehicles)]
    detail = (
        f"IPOPT ({status}, {iterations} iterations) ended at a point where {worst.detail}{tried}"
    )
    return PlanningInfeasible(
        worst.constraint,
        vehicles,
        detail,
        _limit_hint(status, p) + _SUGGEST[worst.constraint] + _LOCAL_HINT,
        proved=False,
    )


def violations(
    p: PlanningProblem,
    grid: NDArray[np.float64],
    pair_grids: dict[tuple[int, int], NDArray[np.float64]],
    points: FloatArray,
    durations: FloatArray,
) -> list[Violation]:
    """The desired limits the curves actually violate (attained values beyond the limit).

    Clearance: the attained value of the certified pair minima (its upper end) on the
    clearance grid (``planner.pairs``); speed and acceleration: the attained ends of the
    certified extrema (``planner.checks.limit_excess``); obstacles and the geofence: dense
    samples. A coefficient row that fails while the curve meets the limit is not a violation
    (the rows are sufficient conditions with the planning margin).
    """
    names = p.names
    out: list[Violation] = []
    e = p.clearance
    if p.n > 1:
        table = pair_table(p.n, grid, pair_grids, points, durations)
        near = np.flatnonzero(table.coeffs.min(axis=1) < e**2)
        if near.size:
            _, upper, tau = bz.certified_minimum_batch(table.coeffs[near], 1e-7 * e**2)
            bad = upper < e**2 * (1.0 - 1e-9)
            if np.any(bad):
                q = int(np.argmin(upper))
                k = int(near[q])
                i, j = int(table.i[k]), int(table.j[k])
                d = math.sqrt(max(float(upper[q]), 0.0))
                t_at = float(table.time_at(k, tau[q]))
                who = {int(v) for v in np.r_[table.i[near[bad]], table.j[near[bad]]]}
                out.append(
                    Violation(
                        Constraint.CLEARANCE,
                        1.0 - d / e,
                        tuple(sorted(who)),
                        f"{names[i]} and {names[j]} are {d:.4g} m apart near t = {t_at:.3f} s, "
                        f"E = {e:g} m",
                    )
                )
    bounds = dynamics_bounds(points, durations, 1e-9)
    for row in limit_excess(bounds, p.v_min, p.v_max, p.a_max, attained=True):
        over = np.flatnonzero(row.amount > 1e-9)
        if over.size:
            w = int(over[np.argmax(row.amount[over])])
            c, unit = row.constraint, row.constraint.unit
            what = "speed" if c in (Constraint.SPEED_MAX, Constraint.SPEED_MIN) else "acceleration"
            side = "drops to" if c is Constraint.SPEED_MIN else "reaches"
            out.append(
                Violation(
                    c,
                    float(row.amount[w]),
                    tuple(int(b) for b in over),
                    f"the {what} of {names[w]} {side} {row.value[w]:.4g} {unit}, limit "
                    f"{row.limit[w]:g} {unit}",
                )
            )
    if p.obstacles or p.geofence is not None:
        out += _sampled_violations(p, points)
    return out


def _sampled_violations(p: PlanningProblem, points: FloatArray) -> list[Violation]:
    """Obstacle and geofence violations on 401 samples per curve."""
    names, e, out = p.names, p.clearance, []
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
                    Constraint.OBSTACLE,
                    float((c - d[w]) / max(c, e)),
                    tuple(int(b) for b in bad),
                    f"{names[w]} comes {d[w]:.4g} m from obstacle {k} "
                    f"({ob.kind}), required {c:g} m",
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
                    Constraint.GEOFENCE,
                    float(excess[w] / max(e, 1.0)),
                    tuple(int(b) for b in bad),
                    f"{names[w]} leaves the geofence by {excess[w]:.4g} m",
                )
            )
    return out


class SolveFailure(PlanningInfeasible):
    """A failed solve's diagnosis (:func:`diagnose`) with what :func:`explain_failure` needs.

    Attributes
    ----------
    status : str
        IPOPT's return status.
    violations : tuple of Violation
        The limits IPOPT's last point violates.
    """

    def __init__(self, base: PlanningInfeasible, status: str, found: Sequence[Violation]) -> None:
        super().__init__(
            base.constraint,
            base.vehicles,
            base.detail,
            base.suggestion,
            targets=base.targets,
            proved=base.proved,
        )
        self.status = status
        self.violations = tuple(found)


def explain_failure(
    p: PlanningProblem,
    failure: SolveFailure,
    replan: Callable[[PlanningProblem], Plan],
) -> PlanningInfeasible:
    """Check the blame of a failed solve with re-plans (module docstring).

    When the worst violated limit is a speed or acceleration limit and IPOPT did not stop
    on a limit of its own:

    1. every vehicle is planned alone (same limits, geofence, obstacles, time): the
       vehicles that cannot meet a speed or acceleration limit even alone are all named;
    2. if each can alone, the fleet is planned without speed and acceleration limits: if
       that is infeasible too, the clearance (or obstacle, geofence) is what binds, whatever
       the time or v_d,max, and it is blamed instead;
    3. otherwise the detours the clearance needs do not fit the speed limits in the time:
       the speed or acceleration stays blamed.

    Parameters
    ----------
    p : PlanningProblem
    failure : SolveFailure
    replan : callable
        Plans a problem without this analysis; raises PlanningInfeasible when it fails.
    """
    if not (p.n > 1 and failure.constraint.is_dynamic) or failure.status in LIMIT_STATUSES:
        return failure
    alone: dict[Constraint, list[int]] = {}
    first: dict[Constraint, str] = {}
    proofs: dict[Constraint, bool] = {}
    for i in range(p.n):
        try:
            replan(_single(p, i))
        except PlanningInfeasible as exc:
            if exc.constraint.is_dynamic:
                alone.setdefault(exc.constraint, []).append(i)
                first.setdefault(exc.constraint, exc.detail)
                proofs[exc.constraint] = proofs.get(exc.constraint, True) and exc.proved
    if alone:
        constraint = (
            failure.constraint
            if failure.constraint in alone
            else max(alone, key=lambda c: len(alone[c]))
        )
        who = alone[constraint]
        names = ", ".join(p.names[i] for i in who)
        # a proof alone is a proof for the fleet; a local solver's failure alone is not
        what = (
            f"{names} cannot meet it even when planned alone"
            if proofs[constraint]
            else f"the local solver found no plan for {names} even when planned alone"
        )
        return PlanningInfeasible(
            constraint,
            [p.names[i] for i in who],
            f"{what} ({first[constraint]})",
            failure.suggestion + _time_alone_hint(p, who, replan),
            each_alone=True,
            proved=proofs[constraint],
        )
    try:
        replan(_without_dynamics(p))
    except PlanningInfeasible as exc:
        if not exc.constraint.is_dynamic:
            suggestion = exc.suggestion
            if exc.constraint is Constraint.CLEARANCE and exc.proved:
                suggestion = (
                    "reduce E or enlarge the geofence (more time or a higher v_d,max does not help)"
                )
            what = (
                "it cannot be met even without the speed and acceleration limits"
                if exc.proved
                else "the local solver found no plan even without the speed and acceleration limits"
            )
            return PlanningInfeasible(
                exc.constraint,
                exc.vehicles,
                f"{what} (every vehicle meets those alone): {exc.detail}",
                suggestion,
                proved=exc.proved,
            )
    who = sorted(
        {i for v in failure.violations if v.constraint is failure.constraint for i in v.vehicles}
    )
    return PlanningInfeasible(
        failure.constraint,
        [p.names[i] for i in who],
        f"{failure.detail}; every vehicle meets the speed and acceleration limits alone and "
        "the fleet meets the clearance without them, so the detours the clearance needs do "
        "not fit these limits in the time",
        failure.suggestion,
        proved=False,
    )


def _time_alone(p: PlanningProblem, i: int, replan: Callable[[PlanningProblem], Plan]) -> float:
    r"""A time in which vehicle i alone meets its speed and acceleration limits, s (or nan).

    Vehicle i is planned alone without those limits, in its own time t_i = t* + o_i; the
    curve is then flown slower. For ends at rest (zero velocity, and zero or free
    acceleration) the time-scaled curve :math:`y(t) = x(t / s)` keeps its ends and its
    path (geofence and obstacles) and has :math:`\max\|\dot y\| = \max\|\dot x\| / s`,
    :math:`\max\|\ddot y\| = \max\|\ddot x\| / s^2`, so with the certified maxima
    :math:`\bar v, \bar a` of x and the planning limits held with their margin,

    .. math:: s = \max\left(1, \bar v / v_{d,max}, \sqrt{\bar a / a_{d,max}}\right)

    makes it feasible at s t_i. nan where an end moves (scaling would change its velocity)
    or the unlimited plan fails.
    """
    if not p.at_rest[i]:
        return math.nan
    single = _single(p, i)
    try:
        result = replan(_without_dynamics(single))
    except PlanningInfeasible:
        return math.nan
    trajectory = result.trajectories[0]
    points = np.asarray(trajectory.control_points, dtype=np.float64)
    duration = float(trajectory.duration)
    bounds = dynamics_bounds(points, np.array([duration]), 1e-6)
    kept = 1.0 - p.settings.margin  # the share of each limit the planner plans to
    scale = max(
        1.0,
        float(bounds.speed_max_upper[0]) / (float(p.v_max[i]) * kept),
        math.sqrt(float(bounds.accel_max_upper[0]) / (float(p.a_max[i]) * kept)),
    )
    return scale * duration


def _time_alone_hint(
    p: PlanningProblem, who: Sequence[int], replan: Callable[[PlanningProblem], Plan]
) -> str:
    """The suggestion's tail: a time in which each vehicle of ``who`` alone meets its limits.

    Empty unless :func:`_time_alone` gives one for every vehicle of ``who``.
    """
    needs = [_time_alone(p, i, replan) - float(p.arrival_offsets[i]) for i in who]
    if not needs or not all(math.isfinite(t) for t in needs):
        return ""
    which = "t*" if p.t_final is not None else "an upper bound of the free t*"
    return (
        f"; alone, each of them meets its limits with {which} of {round_up(max(needs)):g} s "
        "(its curve flown slower), the fleet may need more"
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
