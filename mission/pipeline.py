"""The mission pipeline: plan (or take the given paths), certify, simulate.

Each stage is a function of the mission and the earlier stages' results; the command line
(:mod:`fleetsync.mission.commands`) writes what they return into a run folder.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from fleetsync.geometry.trajectory import Trajectory, bezier_trajectory, circle_trajectory
from fleetsync.mission.errors import BadInput, NotCertified
from fleetsync.mission.spec import BezierPath, CirclePath, Mission

if TYPE_CHECKING:
    from fleetsync.planner import Plan
    from fleetsync.planner.problem import PlanningInfeasible, PlanningProblem
    from fleetsync.verify.plan_check import PlanCertificate

__all__ = [
    "BelowGround",
    "PlanOutcome",
    "below_ground",
    "certify_trajectories",
    "flown_references",
    "given_trajectories",
    "plan_mission",
    "pre_check_mission",
    "stop_problems",
]


@dataclass(frozen=True)
class PlanOutcome:
    """The paths of a mission and their certificate.

    Attributes
    ----------
    plan : planner.Plan
        The trajectories (planned, or the mission's given paths).
    certificate : verify.plan_check.PlanCertificate
        Certified bounds of the plan on its polynomials.
    given : bool
        True when the paths came from the mission file rather than the planner.
    """

    plan: Plan
    certificate: PlanCertificate
    given: bool

    @property
    def planned_separation_m(self) -> float:
        """The certified lower bound of the plan's minimum separation, m (the separation the
        coordination certificate starts from; NaN for a single vehicle)."""
        best = self.certificate.min_separation
        return float("nan") if best is None else float(best.lower)


def given_trajectories(m: Mission) -> list[Trajectory]:
    """The mission's given paths as trajectories, in vehicle order."""
    out = []
    for name in m.names:
        path = m.paths[name]
        if isinstance(path, CirclePath):
            out.append(
                circle_trajectory(
                    path.center, path.radius, path.speed, np.radians(path.phase_deg), path.duration
                )
            )
        elif isinstance(path, BezierPath):
            out.append(bezier_trajectory(path.control_points, path.duration))
        else:  # pragma: no cover - the schema admits no other type
            raise BadInput(f"paths.{name}: unsupported path type")
    return out


def flown_references(m: Mission, trajectories: Sequence[Trajectory]) -> list[Trajectory]:
    """Each path with the braking stop the flown reference appends after its arrival
    (:func:`fleetsync.mission.braking.with_braking` at planning_limits.a_max; the path itself when it
    ends at rest)."""
    from fleetsync.mission.braking import with_braking

    return [
        with_braking(tr, v.planning_limits.a_max)
        for v, tr in zip(m.vehicles, trajectories, strict=True)
    ]


def certify_trajectories(m: Mission, trajectories: list[Trajectory]) -> PlanCertificate:
    """Certify the reference the fleet flies on its polynomials.

    Speed and acceleration (1a)-(1b) on each path, [0, t_i*]; clearance (3), obstacles and
    the geofence on the path and, after the arrival, on the braking stop that the flown
    reference appends to a path that ends at speed (:mod:`fleetsync.mission.braking`) and on the
    point where it stops. A vehicle is never held at its goal while it moves: certifying
    the paths alone (each held at its goal from t_i*, as the planner sees them) would leave
    the stop unchecked, where two vehicles arriving side by side at speed, or one arriving
    at a fence, could meet or leave it.
    """
    from fleetsync.mission.translate import scene_arguments
    from fleetsync.verify.plan_check import certify_plan

    return certify_plan(
        flown_references(m, trajectories),
        dynamics_pieces=[tr.n_pieces for tr in trajectories],
        v_min=np.array([v.planning_limits.v_min for v in m.vehicles]),
        v_max=np.array([v.planning_limits.v_max for v in m.vehicles]),
        a_max=np.array([v.planning_limits.a_max for v in m.vehicles]),
        clearance=m.clearance,
        names=m.names,
        **scene_arguments(m),
    )


# PlannerSettings fields that the planner's diagnoses name, and the mission keys that set them
_SETTING_KEYS = {
    "settings.ipopt_max_iter": "planner.max_iterations",
    "settings.max_wall_time_s": "planner.max_wall_time_s",
    "settings.margin": "planner.margin",
}


def _mission_keys(message: str) -> str:
    """A planner diagnosis with its PlannerSettings names replaced by the mission's keys."""
    for setting, key in _SETTING_KEYS.items():
        message = message.replace(setting, key)
    return message


# a desired upper limit the planner may suggest: its symbol and the physical limit it must
# stay below (validate's rule (1a)-(1b))
_PHYSICAL = {"v_max": ("v_d,max", "v_max"), "a_max": ("a_d,max", "a_max")}


def _physical_notes(m: Mission, exc: PlanningInfeasible) -> str:
    """What else must change so that the planner's suggested values pass ``validate``.

    The planner knows only the desired limits; a suggested v_d,max or a_d,max must stay below
    the vehicle's physical limit, and a suggested v_d,min above the physical v_min unless
    both are 0 (a vehicle that may hover).
    """
    notes = []
    vehicles = [v for v in m.vehicles if v.name in exc.vehicles] or list(m.vehicles)
    for field, (symbol, physical) in _PHYSICAL.items():
        if field not in exc.targets:
            continue
        value = exc.targets[field]
        over = [v for v in vehicles if getattr(v.limits, physical) <= value]
        if over:
            notes.append(
                f"{symbol} = {value:g} is not below the physical limits.{physical} = "
                f"{getattr(over[0].limits, physical):g} of {over[0].name}: raise that too if the "
                "vehicle can, or take the other change"
            )
    if "v_min" in exc.targets:
        value = exc.targets["v_min"]
        for v in vehicles:
            if value == 0.0 and v.limits.v_min > 0.0:
                notes.append(f"v_d,min = 0 needs limits.v_min = 0 as well for {v.name}")
                break
            if 0.0 < value <= v.limits.v_min:
                notes.append(
                    f"v_d,min = {value:g} is not above the physical limits.v_min = "
                    f"{v.limits.v_min:g} of {v.name}: give it a faster boundary velocity instead"
                )
                break
    return "".join(f"; {note}" for note in notes)


def _infeasible(m: Mission, exc: PlanningInfeasible) -> NotCertified:
    # "infeasible" only with a proof; a local solver's failure is a mission not planned
    verdict = "is infeasible" if exc.proved else "was not planned"
    return NotCertified(
        f"mission '{m.name}' {verdict}: {_mission_keys(str(exc))}{_physical_notes(m, exc)}",
        clearance_may_help=not exc.each_alone,
    )


def pre_check_mission(m: Mission) -> None:
    """The planner's necessary conditions on a mission, without solving anything.

    The checks of :func:`fleetsync.planner.diagnosis.pre_check`: the end points keep E from each other
    and the obstacle clearance from every obstacle, lie in the geofence, and each vehicle can
    cover its straight-line distance within its arrival time at v_d,max (and meet its boundary
    velocities and the rest-to-rest acceleration bound). A mission with given paths has none.

    Raises
    ------
    NotCertified
        The first condition that fails, with what to change (as :func:`plan_mission` says it).
    """
    if m.paths:
        return
    from fleetsync.mission.translate import planning_problem
    from fleetsync.planner.diagnosis import pre_check
    from fleetsync.planner.problem import PlanningInfeasible

    problem = planning_problem(m)
    try:
        pre_check(problem, problem.settings.margin)
    except PlanningInfeasible as exc:
        raise _infeasible(m, exc) from None


def start_guess(problem: PlanningProblem, start: PlanOutcome) -> tuple[np.ndarray, float] | None:
    """``PlanningProblem.guess`` from a plan of the problem's vehicles: its control points and
    t*; None where the plan does not fit (given paths, other vehicles, another degree, more
    than one piece)."""
    trajectories = list(start.plan.trajectories)
    fits = (
        not start.given
        and tuple(start.plan.names) == tuple(problem.names)
        and all(tr.n_pieces == 1 and tr.degree == problem.degree for tr in trajectories)
    )
    if not fits:
        return None
    points = np.stack([tr.control_points[0] for tr in trajectories])
    return points, float(trajectories[0].duration - problem.arrival_offsets[0])


def plan_mission(
    m: Mission,
    *,
    progress: Callable[[str], None] | None = None,
    start: PlanOutcome | None = None,
) -> PlanOutcome:
    """Plan the mission (Problem 1) or take its given paths, then certify the result.

    Parameters
    ----------
    m : Mission
        The mission (:func:`fleetsync.mission.loader.load_mission`).
    progress : callable(str), optional
        Told about every lazy round of the planner.
    start : PlanOutcome, optional
        A plan of the same vehicles the solve starts from (:func:`start_guess`): the safety
        chain replans at E + margin from its plan at E, a few lazy rounds away, where the
        bent lines are a walk of trust regions away (lab10's second plan: 52 s of CPU
        instead of 178 s).

    Returns
    -------
    PlanOutcome
        The plan and its independent certificate (:func:`fleetsync.verify.plan_check.certify_plan`).

    Raises
    ------
    NotCertified
        The planner found the mission infeasible, or the certificate rejects the plan.

    Examples
    --------
    >>> from mission.loader import mission_from_text
    >>> m = mission_from_text('''
    ... vehicles:
    ...   - {name: a, start: [0, 0, 1], goal: [10, 0, 1]}
    ...   - {name: b, start: [10, 0.5, 1], goal: [0, 0.5, 1]}
    ... clearance: 1.0
    ... planner: {final_time: {type: fixed, value: 4.0}}
    ... ''')
    >>> outcome = plan_mission(m)
    >>> cert = outcome.certificate.to_dict()
    >>> cert["feasible"], cert["min_separation_lower_m"] >= 1.0
    (True, True)
    """
    from fleetsync.mission.translate import planning_problem
    from fleetsync.planner import Plan, PlanningInfeasible
    from fleetsync.planner.solve import plan  # the function (fleetsync.planner.plan is a module)

    if m.paths:
        trajectories = given_trajectories(m)
        result = Plan.from_trajectories(m.names, trajectories)
        certificate = certify_trajectories(m, trajectories)
        return PlanOutcome(result, certificate, given=True)
    problem = planning_problem(m)
    if start is not None:
        problem = replace(problem, guess=start_guess(problem, start))
    try:
        result = plan(problem, progress=progress)
    except PlanningInfeasible as exc:
        raise _infeasible(m, exc) from None
    certificate = certify_trajectories(m, list(result.trajectories))
    if not certificate.feasible:
        stops = stop_problems(m, list(result.trajectories), certificate)
        if stops:
            raise NotCertified(
                f"mission '{m.name}': the paths are certified, but not the stops after "
                "arrival (a vehicle that arrives at speed brakes past its goal along its "
                f"arrival direction, at most planning_limits.a_max): {'; '.join(stops)}. End "
                "at rest at those goals (goal_velocity: [0, 0, 0], with limits.v_min and "
                "planning_limits.v_min 0), or move the goals apart and away from the fence "
                "and the obstacles along the arrival directions"
            )
        raise NotCertified(
            f"mission '{m.name}': the planner's result fails its certificate: "
            + "; ".join(certificate.violations)
        )
    below = below_ground(m, list(result.trajectories))
    if below:
        raise NotCertified(
            f"mission '{m.name}': the plan goes below the ground: {'; '.join(map(str, below))}"
            + (
                ". Without a geofence the planner knows no floor: give one whose floor is the "
                "ground (geofence.min with z = 0), or raise the starts and goals"
                if any(not b.after_arrival for b in below)
                else ""
            )
        )
    return PlanOutcome(result, certificate, given=False)


def stop_problems(
    m: Mission, trajectories: Sequence[Trajectory], certificate: PlanCertificate
) -> list[str]:
    """What the flown certificate (:func:`certify_trajectories`) finds in the braking stops.

    The planner certifies each path with the vehicle held at its goal from t_i*; the
    reference flown brakes past the goal instead (:mod:`fleetsync.mission.braking`). A pair closer
    than E after one of the two has arrived, an obstacle too close after the vehicle's
    arrival, or a braking vehicle outside the geofence (the planner keeps every path inside
    it) is the stop's doing; each is told in the mission's terms.
    """
    names = m.names
    t_star = [tr.duration for tr in trajectories]
    brakes = [
        f is not tr for f, tr in zip(flown_references(m, trajectories), trajectories, strict=True)
    ]
    out = []
    for p in sorted(certificate.pairs, key=lambda p: p.lower):
        arrived = min(t_star[p.i], t_star[p.j])
        if p.lower < certificate.clearance and p.t_at >= arrived and (brakes[p.i] or brakes[p.j]):
            out.append(
                f"{names[p.i]} and {names[p.j]} come within {p.lower:.3g} m of each other at "
                f"t = {p.t_at:.3g} s, after the arrival at {arrived:.3g} s (E = "
                f"{certificate.clearance:g} m)"
            )
    for o in certificate.obstacles:
        late = o.t_at >= t_star[o.vehicle] and brakes[o.vehicle]
        if late and o.lower < certificate.obstacle_clearance:
            out.append(
                f"{names[o.vehicle]} comes within {o.lower:.3g} m of obstacle {o.obstacle} at "
                f"t = {o.t_at:.3g} s, after its arrival at {t_star[o.vehicle]:.3g} s (planner."
                f"obstacle_clearance = {certificate.obstacle_clearance:g} m)"
            )
    for g in certificate.geofence:
        if not g.inside and brakes[g.vehicle]:
            out.append(
                f"{names[g.vehicle]} leaves the geofence by up to {-g.margin:.3g} m after its "
                f"arrival at {t_star[g.vehicle]:.3g} s"
            )
    return out


def below_ground(m: Mission, trajectories: Sequence[Trajectory]) -> list[BelowGround]:
    """The vehicles whose reference is not certified above the ground (m), with where.

    The ground is the flight verdict's: z = 0, or the geofence floor if it is below 0. With a
    geofence the plan certificate holds every path inside it; without one nothing keeps a
    path from diving under the others. After its arrival a vehicle that arrives at speed
    brakes past its goal along its arrival direction (:mod:`fleetsync.mission.braking`), which a fast
    descent at arrival takes under the ground whatever the fence. The certified minimum of z
    on each Bezier piece of the path (without a geofence) and of the stop (always), by branch
    and bound on the Bernstein coefficients
    (:func:`fleetsync.geometry.bernstein.certified_minimum_batch`), must be at least the ground.
    """
    from fleetsync.geometry.bernstein import certified_minimum_batch

    ground = 0.0 if m.geofence is None else min(0.0, float(m.geofence.min[2]))
    out = []
    flown = flown_references(m, trajectories)
    for v, tr, braked in zip(m.vehicles, trajectories, flown, strict=True):
        first = 0 if m.geofence is None else tr.n_pieces  # the stop only, inside a fence
        pieces = range(first, braked.n_pieces)
        if not pieces:
            continue
        z = np.stack([braked.control_points[k][:, 2] for k in pieces])
        lower, upper, where = certified_minimum_batch(z - ground, 1e-6)
        j = int(np.argmin(lower))
        if lower[j] < 0.0:
            k = pieces[j]
            t = braked.breaks[k] + float(where[j]) * (braked.breaks[k + 1] - braked.breaks[k])
            out.append(
                BelowGround(v.name, float(upper[j]) + ground, t, k >= tr.n_pieces, tr.duration)
            )
    return out


@dataclass(frozen=True)
class BelowGround:
    """A reference below the ground: the vehicle, how low (m), when (s), and whether it is
    the stop after its arrival at ``t_final_s``."""

    vehicle: str
    z_m: float
    t_s: float
    after_arrival: bool
    t_final_s: float

    def __str__(self) -> str:
        text = f"{self.vehicle} down to z = {self.z_m:.3g} m at t = {self.t_s:.3g} s"
        if self.after_arrival:
            text += (
                f", braking past its goal after its arrival at t* = {self.t_final_s:.3g} s "
                "(end at rest there, goal_velocity: [0, 0, 0], or raise the goal)"
            )
        return text
