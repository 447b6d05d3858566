"""Why Problem 1 cannot be met: cheap pre-checks before the NLP, and a diagnosis after it.

The pre-checks are necessary conditions (a violated one proves infeasibility):

- the end points keep the clearance E from each other (t = 0 and after every arrival), from
  every obstacle, and lie in the geofence;
- a straight line is the shortest path, so a vehicle needs
  :math:`\\|x_i^{goal} - x_i^{start}\\| / t_i^* \\le v_{d,\\max}` (with t* at its upper bound when
  it is free);
- a given boundary velocity must lie in [v_d,min, v_d,max] and a given boundary acceleration
  below a_d,max;
- rest to rest over a distance L in time t needs an acceleration of at least 4 L / t^2 at
  some instant (the bang-bang bound).

After an IPOPT failure (or a result the planner's own check rejects) every row is evaluated
at IPOPT's last iterate and the worst violated group names the constraint, the vehicles and
what to relax. A failure is never returned as a plan.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from planner.constraints import NlpStructure, row_values
from planner.problem import PlanningInfeasible, PlanningProblem

__all__ = ["diagnose", "pre_check"]

FloatArray = NDArray[np.float64]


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
                "clearance (3)",
                sorted({names[i] for i in np.r_[iu, ju]}),
                f"the {label} points of {names[iu[k]]} and {names[ju[k]]} are {d[k]:.4g} m apart "
                f"at {when}, E = {p.clearance:g} m",
                f"reduce E below {d.min():.4g} m or move the {label} points apart",
            )
    if p.geofence is not None:
        lo, hi = p.geofence
        for label, pts in (("start", p.starts), ("goal", p.goals)):
            out = np.flatnonzero(np.any((pts < lo - 1e-9) | (pts > hi + 1e-9), axis=1))
            if out.size:
                raise PlanningInfeasible(
                    "geofence",
                    [names[i] for i in out],
                    f"the {label} of {names[out[0]]} {pts[out[0]].tolist()} m is outside the "
                    f"geofence {lo.tolist()} .. {hi.tolist()} m",
                    f"move the {label} inside or enlarge the geofence",
                )
    need_clear = p.obstacle_clearance * (1.0 + margin)
    for k, ob in enumerate(p.obstacles):
        for label, pts in (("start", p.starts), ("goal", p.goals)):
            d = np.asarray(ob.signed_distance(pts))
            hit = np.flatnonzero(d < need_clear)
            if hit.size:
                where = "inside" if d[hit[0]] < 0 else f"{d[hit[0]]:.3g} m from"
                raise PlanningInfeasible(
                    "obstacle clearance",
                    [names[i] for i in hit],
                    f"the {label} of {names[hit[0]]} is {where} obstacle {k} "
                    f"({type(ob).__name__.lower()}), required clearance "
                    f"{p.obstacle_clearance:g} m",
                    f"move the obstacle or the {label}, or lower the obstacle clearance",
                )
    length = np.linalg.norm(p.goals - p.starts, axis=1)
    t_top = p.t_final if p.t_final is not None else p.t_final_bounds[1]
    durations = t_top + p.arrival_offsets
    v_hi = p.v_max * (1.0 - margin)
    slow = np.flatnonzero(length > v_hi * durations)
    if slow.size:
        w = slow[np.argmax(length[slow] / durations[slow] - v_hi[slow])]
        which = "final time" if p.t_final is not None else "upper bound of the free final time"
        raise PlanningInfeasible(
            "max speed (1a)",
            [names[i] for i in slow],
            f"{names[w]} must cover at least {length[w]:.4g} m (the straight line) in "
            f"{durations[w]:.4g} s, {length[w] / durations[w]:.4g} m/s > v_d,max = "
            f"{p.v_max[w]:g} m/s",
            f"raise the {which} to at least {length[w] / v_hi[w] - p.arrival_offsets[w]:.4g} s "
            f"or v_d,max to {length[w] / durations[w] / (1 - margin):.4g} m/s",
        )
    _check_boundary(p, margin, length, durations)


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
                "max speed (1a)",
                [names[k] for k in fast],
                f"the {label} velocity of {names[i]} has speed {speed[i]:.4g} m/s > v_d,max = "
                f"{p.v_max[i]:g} m/s",
                f"lower the {label} velocity or raise v_d,max",
            )
        slow = np.flatnonzero(given & (speed < p.v_min * (1.0 + margin)) & (p.v_min > 0))
        if slow.size:
            i = slow[0]
            raise PlanningInfeasible(
                "min speed (1a)",
                [names[k] for k in slow],
                f"the {label} velocity of {names[i]} has speed {speed[i]:.4g} m/s < v_d,min = "
                f"{p.v_min[i]:g} m/s",
                f"raise the {label} speed or lower v_d,min to 0 (hovering allowed)",
            )
    for label, acc in (("start", p.start_accelerations), ("goal", p.goal_accelerations)):
        given = np.all(np.isfinite(acc), axis=1)
        mag = np.linalg.norm(np.where(given[:, None], acc, 0.0), axis=1)
        big = np.flatnonzero(given & (mag > p.a_max * (1.0 - margin)))
        if big.size:
            i = big[0]
            raise PlanningInfeasible(
                "max acceleration (1b)",
                [names[k] for k in big],
                f"the {label} acceleration of {names[i]} is {mag[i]:.4g} m/s^2 > a_d,max = "
                f"{p.a_max[i]:g} m/s^2",
                f"lower the {label} acceleration or raise a_d,max",
            )
    rest = np.all(np.isfinite(p.start_velocities), axis=1) & np.all(
        np.isfinite(p.goal_velocities), axis=1
    )
    rest &= np.all(np.nan_to_num(p.start_velocities) == 0, axis=1)
    rest &= np.all(np.nan_to_num(p.goal_velocities) == 0, axis=1)
    need = 4.0 * length / durations**2
    hard = np.flatnonzero(rest & (need > p.a_max * (1.0 - margin)))
    if hard.size:
        i = hard[0]
        raise PlanningInfeasible(
            "max acceleration (1b)",
            [names[k] for k in hard],
            f"{names[i]} flies {length[i]:.4g} m rest to rest in {durations[i]:.4g} s, which needs "
            f"at least 4 L / t^2 = {need[i]:.4g} m/s^2 > a_d,max = {p.a_max[i]:g} m/s^2",
            f"give it at least {2.0 * np.sqrt(length[i] / p.a_max[i]):.4g} s or raise a_d,max",
        )


_SUGGEST = {
    "pair": "reduce E, enlarge the geofence or give more time (a longer or free final time)",
    "speed_max": "give more time (final time) or raise v_d,max",
    "speed_min": "lower v_d,min (0 allows hovering) or shorten the final time",
    "accel": "give more time (final time) or raise a_d,max",
    "obstacle": "lower the obstacle clearance, move the obstacle, or give the vehicle more room",
    "geofence": "enlarge the geofence or change the boundary velocities",
    "time": "widen the bounds of the free final time",
}
_NAME = {
    "pair": "clearance (3)",
    "speed_max": "max speed (1a)",
    "speed_min": "min speed (1a)",
    "accel": "max acceleration (1b)",
    "obstacle": "obstacle clearance",
    "geofence": "geofence",
    "time": "final time",
}


def diagnose(
    p: PlanningProblem,
    st: NlpStructure,
    z: FloatArray,
    status: str,
    iterations: int,
    pair_floor: float | None = None,
) -> PlanningInfeasible:
    """The diagnosis of a failed solve at IPOPT's last iterate z (module docstring).

    Parameters
    ----------
    pair_floor : float, optional
        The smallest certified separation of the last iterate, m, quoted for clearance.
    """
    g = row_values(st, z)
    with np.errstate(invalid="ignore"):
        low = np.where(np.isfinite(st.lb), st.lb - g, 0.0)
        high = np.where(np.isfinite(st.ub), g - st.ub, 0.0)
    worst: dict[str, tuple[float, tuple, str]] = {}
    involved: dict[str, set[int]] = {}
    for b, key in enumerate(st.keys):
        rows = st.rows_of(b)
        lo_v = float(np.max(low[rows], initial=0.0))
        hi_v = float(np.max(high[rows], initial=0.0))
        v = max(lo_v, hi_v)
        if v <= 1e-6:
            continue
        kind = str(key[0])
        if kind == "speed":
            kind = "speed_max" if hi_v >= lo_v else "speed_min"
        if kind == "pair":
            involved.setdefault(kind, set()).update((int(key[1]), int(key[2])))
        if v > worst.get(kind, (0.0, (), ""))[0]:
            worst[kind] = (v, key, kind)
    if not worst:
        return PlanningInfeasible(
            "solver",
            [],
            f"IPOPT stopped with status {status} after {iterations} iterations although every "
            "condition holds at its last iterate",
            "raise the iteration limit (settings.ipopt_max_iter) or relax the limits slightly",
        )
    order = ("pair", "obstacle", "speed_max", "accel", "speed_min", "geofence", "time")
    kind = max(worst, key=lambda k: (worst[k][0], -order.index(k) if k in order else 0))
    v, key, _ = worst[kind]
    names = p.names
    vehicles: list[str] = []
    detail = ""
    if kind == "pair":
        i, j = int(key[1]), int(key[2])
        vehicles = [names[k] for k in sorted(involved.get("pair", {i, j}))]
        got = p.clearance * np.sqrt(max(1.0 - v, 0.0)) if pair_floor is None else pair_floor
        detail = (
            f"IPOPT ({status}) could not keep {names[i]} and {names[j]} E = {p.clearance:g} m "
            f"apart (at its last point the closest pair is {got:.4g} m apart)"
        )
    else:
        i = int(key[1]) if len(key) > 1 and isinstance(key[1], (int, np.integer)) else -1
        if i >= 0:
            vehicles = [names[i]]
        detail = f"IPOPT ({status}) ended with this condition violated by {v:.3g} (relative)"
        if kind.startswith("speed") or kind == "accel":
            detail += f" for {names[i]}"
        if kind == "obstacle":
            detail += f" for {names[i]} and obstacle {int(key[2])}"
    return PlanningInfeasible(_NAME.get(kind, kind), vehicles, detail, _SUGGEST.get(kind, ""))
