"""Translate a :class:`fleetsync.mission.spec.Mission` into the engines' inputs.

The engines take numpy arrays and their own small dataclasses and never see the YAML; this
module is the one place that knows both sides.
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from fleetsync.coordination.networks import NetworkModel
from fleetsync.geometry.obstacles import Obstacle
from fleetsync.mission.errors import BadInput
from fleetsync.mission.spec import Mission
from fleetsync.planner.problem import PlannerSettings, PlanningProblem

__all__ = [
    "initial_gamma",
    "initial_gamma_dot",
    "network_model",
    "offset_schedule_arrays",
    "offsets_move",
    "planner_obstacles",
    "planning_problem",
    "scene_arguments",
]


def planning_problem(m: Mission) -> PlanningProblem:
    """Problem 1 of the mission: ends, desired limits, E, arrival, geofence, obstacles."""
    ft = m.planner.final_time
    offsets = np.zeros(len(m.vehicles))
    if m.arrival.type == "offsets":  # check_mission keeps them with a fixed final time
        offsets = np.array([m.arrival.offsets.get(name, 0.0) for name in m.names])

    def rows(field: str) -> np.ndarray:
        out = np.full((len(m.vehicles), 3), np.nan)
        for i, v in enumerate(m.vehicles):
            value = getattr(v, field)
            if value is not None:
                out[i] = value
        return out

    geofence = None
    if m.geofence is not None:
        geofence = (np.array(m.geofence.min), np.array(m.geofence.max))
    return PlanningProblem(
        names=tuple(m.names),
        starts=np.array([v.start for v in m.vehicles]),
        goals=np.array([v.goal for v in m.vehicles]),
        v_min=np.array([v.planning_limits.v_min for v in m.vehicles]),
        v_max=np.array([v.planning_limits.v_max for v in m.vehicles]),
        a_max=np.array([v.planning_limits.a_max for v in m.vehicles]),
        clearance=m.clearance,
        degree=m.planner.degree,
        t_final=ft.value if ft.type == "fixed" else None,
        t_final_bounds=(ft.min, ft.max),
        arrival_offsets=offsets,
        objective=m.planner.objective,
        time_weight=m.planner.time_weight,
        start_velocities=rows("start_velocity"),
        goal_velocities=rows("goal_velocity"),
        start_accelerations=rows("start_acceleration"),
        goal_accelerations=rows("goal_acceleration"),
        geofence=geofence,
        obstacles=tuple(planner_obstacles(m)),
        obstacle_clearance=m.planner.obstacle_clearance,
        settings=PlannerSettings(
            margin=m.planner.margin,
            ipopt_max_iter=m.planner.max_iterations,
            max_wall_time_s=m.planner.max_wall_time_s,
        ),
    )


class SceneArguments(TypedDict):
    """The keyword arguments :func:`scene_arguments` gives."""

    obstacles: tuple[Obstacle, ...]
    obstacle_clearance: float
    geofence: tuple[NDArray[np.float64], NDArray[np.float64]] | None


def scene_arguments(m: Mission) -> SceneArguments:
    """Obstacles, obstacle clearance and geofence of the mission, as the keyword arguments of
    ``planner.figures.paths_figure`` (and ``verify.plan_check.certify_plan``)."""
    geofence = None
    if m.geofence is not None:
        geofence = (np.array(m.geofence.min), np.array(m.geofence.max))
    return {
        "obstacles": tuple(planner_obstacles(m)),
        "obstacle_clearance": m.planner.obstacle_clearance,
        "geofence": geofence,
    }


def planner_obstacles(m: Mission) -> list[Obstacle]:
    """The mission's static obstacles as :mod:`fleetsync.geometry.obstacles` shapes (each
    schema model's ``geometry()``)."""
    return [ob.geometry() for ob in m.obstacles]


def network_model(m: Mission, horizon_s: float) -> NetworkModel:
    """The coordination network of the mission as a :mod:`fleetsync.coordination.networks` model.

    What the mission's network type makes of itself (``m.network.to_model``): a ``schedule``
    network holds each interval's links over [t_start, t_end); gaps between intervals have no
    links, and after the last interval its links are held (or, with ``periodic``, the
    schedule repeats up to ``horizon_s``); a delay wraps the model in ``Delayed``.
    """
    return m.network.to_model(m.names, horizon_s)


def initial_gamma(m: Mission) -> NDArray[np.float64]:
    """gamma(0), s, per vehicle (default 0)."""
    return np.array([m.coordination.initial_gamma.get(name, 0.0) for name in m.names])


def initial_gamma_dot(m: Mission) -> NDArray[np.float64]:
    """gamma_dot(0) per vehicle (default 1, the nominal pace)."""
    return np.array([m.coordination.initial_gamma_dot.get(name, 1.0) for name in m.names])


def offset_schedule_arrays(m: Mission) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The desired offsets o(t) as (times (S+1,), offsets (S, n)), piecewise constant.

    A vehicle a step does not name keeps offset 0. With no steps, o = 0 for all t.
    """
    steps = m.coordination.offsets
    n = len(m.vehicles)
    if not steps:
        return np.array([0.0, np.inf]), np.zeros((1, n))
    times = [s.t for s in steps]
    if times[0] > 0:
        times = [0.0, *times]
        values = [np.zeros(n)]
    else:
        values = []
    for s in steps:
        values.append(np.array([s.offsets.get(name, 0.0) for name in m.names]))
    return np.array([*times, np.inf]), np.array(values)


def offsets_move(m: Mission) -> bool:
    """Whether some desired offset o_i(t) is not 0: the fleet then leaves the plan's
    simultaneous schedule, which Remark 6's separation bound is about."""
    return bool(np.any(offset_schedule_arrays(m)[1] != 0.0))


def check_time_settings(m: Mission, mission_duration_s: float, step_s: float) -> None:
    """Times that must fit in the simulated mission (known only once the paths are).

    The QoS window T of (17) and a communication delay must be shorter than the mission; the
    integration step must leave at least ten steps, and a delay must be at least one step
    (it is held in whole steps).
    """
    if m.network.qos_window_s > mission_duration_s:
        raise BadInput(
            f"network.qos_window_s: the QoS window T = {m.network.qos_window_s:g} s is longer "
            f"than the mission ({mission_duration_s:.3g} s)"
        )
    if step_s > mission_duration_s / 10.0:
        raise BadInput(
            f"simulation.step_s: a {step_s:g} s step leaves fewer than ten steps in the "
            f"{mission_duration_s:.3g} s mission"
        )
    delay = m.network.delay_s
    if delay >= mission_duration_s:
        raise BadInput(
            f"network.delay_s: a {delay:g} s delay is not shorter than the mission "
            f"({mission_duration_s:.3g} s)"
        )
    if 0.0 < delay < step_s:
        raise BadInput(
            f"network.delay_s: a {delay:g} s delay is shorter than one {step_s:g} s step "
            "(delays are held in whole steps); use 0 or at least the step"
        )
