"""The simulation stage: a mission's closed loop (law (20) over its network, its follower).

:func:`simulate_mission` turns the mission's coordination, network, following and
simulation settings into the inputs of :func:`fleetsync.mission.closed_loop.simulate_closed_loop`,
runs it, and computes the metrics of :mod:`fleetsync.mission.metrics` and the flight verdict of
:mod:`fleetsync.mission.verdict` (metrics key ``flight_verdict``).

The closed loop is one numba kernel; compiling it takes several seconds the first time after
an install (numba then keeps it in its on-disk cache). :func:`fleetsync.mission.coldstart.
compile_in_background` (also importable from here) starts that compilation in other processes
(:func:`warm_up`: the SE(3) fleet step in one, the rest of the loop's kernels in another), on
the mission's own argument types, while the command plans and certifies;
:func:`fleetsync.mission.coldstart.wait_for_compilation` lets it finish before the simulation loads the
result from the cache. With a warm cache it does nothing.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry.trajectory import Trajectory
from fleetsync.mission.coldstart import compile_in_background, wait_for_compilation, warm_up_process
from fleetsync.mission.errors import BadInput
from fleetsync.mission.metrics import FleetLimits, RunSamples, simulation_metrics
from fleetsync.mission.spec import (
    IMPLICIT_DURATION_CAP_S,
    Disturbance,
    IdealModel,
    Mission,
    QuadrotorModel,
)
from fleetsync.mission.translate import (
    check_time_settings,
    initial_gamma,
    initial_gamma_dot,
    network_model,
    offset_schedule_arrays,
    planner_obstacles,
)
from fleetsync.mission.verdict import FlightEnvelope, FlightVerdict, flight_verdict

if TYPE_CHECKING:
    from fleetsync.coordination.networks import NetworkModel
    from fleetsync.following.disturbances import InputDisturbance
    from fleetsync.following.quadrotor import QuadrotorParams
    from fleetsync.mission.closed_loop import ClosedLoopOptions, SE3Follower, SimulationLog

# The follower's and the closed loop's modules (numba) are imported where a flight is set up
# or flown, not here: the commands import this module to check a mission's time settings
# (:func:`check_simulation`) also when every stage is reused.

__all__ = [
    "SimulationOutcome",
    "compile_in_background",
    "flight_envelope",
    "quadrotor_params",
    "se3_follower",
    "simulate_mission",
    "wait_for_compilation",
]


@dataclass(frozen=True)
class SimulationOutcome:
    """A closed-loop run, its metrics (flat dict, SI units) and its flight verdict."""

    log: SimulationLog
    # metrics.json as written: read through mission.metricsfile.FlightMetrics, or by key
    # with the value's kind known (mission.metrics.simulation_metrics, its docstring)
    metrics: dict[str, object]
    verdict: FlightVerdict


class _ParamOverrides(TypedDict, total=False):
    """The fields of a QuadrotorParams preset that a mission's vehicle model gives."""

    mass_kg: float
    inertia_kgm2: NDArray[np.float64]
    arm_length_m: float
    rotor_thrust_max_n: float
    yaw_moment_coefficient_m: float


def quadrotor_params(model: QuadrotorModel) -> QuadrotorParams:
    """The :class:`fleetsync.following.quadrotor.QuadrotorParams` of a mission's vehicle model."""
    from fleetsync.following.quadrotor import crazyflie, quadrotor_1p5kg

    params = quadrotor_1p5kg() if model.preset == "1.5kg" else crazyflie()
    overrides: _ParamOverrides = {}
    if model.mass_kg is not None:
        overrides["mass_kg"] = model.mass_kg
    if model.inertia_kg_m2 is not None:
        overrides["inertia_kgm2"] = np.array(model.inertia_kg_m2)
    if model.arm_length_m is not None:
        overrides["arm_length_m"] = model.arm_length_m
    if model.rotor_thrust_max_n is not None:
        overrides["rotor_thrust_max_n"] = model.rotor_thrust_max_n
    if model.yaw_moment_coefficient_m is not None:
        overrides["yaw_moment_coefficient_m"] = model.yaw_moment_coefficient_m
    return dataclasses.replace(params, **overrides) if overrides else params


def _channel(
    d: Disturbance, n: int, duration_s: float, seed: int, thrust: bool
) -> InputDisturbance:
    from fleetsync.following.disturbances import (
        constant_disturbance,
        no_disturbance,
        random_disturbance,
        sinusoidal_disturbance,
    )

    bound = d.bound
    thrust_value, moment_value = (bound, 0.0) if thrust else (0.0, bound)
    if d.kind == "none" or bound == 0:
        return no_disturbance(n)
    if d.kind == "constant":
        return constant_disturbance(n, thrust_value, moment_value)
    if d.kind == "sinusoid":
        return sinusoidal_disturbance(n, thrust_value, moment_value, d.frequency_hz)
    return random_disturbance(
        n,
        thrust_value,
        moment_value,
        duration_s=duration_s,
        period_s=1.0 / d.frequency_hz,
        seed=seed,
    )


def _quadrotor_model(model: IdealModel | QuadrotorModel) -> QuadrotorModel:
    # Mission validation refuses following.type se3 with an ideal vehicle model.
    if not isinstance(model, QuadrotorModel):
        raise ValueError("following.type se3 needs a quadrotor model for every vehicle")
    return model


def se3_follower(m: Mission, duration_s: float) -> SE3Follower:
    """The SE(3) follower set-up of a mission: vehicles, gains, disturbances, offsets."""
    from fleetsync.following.controller import GeometricGains
    from fleetsync.mission.closed_loop import SE3Follower

    n = len(m.vehicles)
    vehicles = [quadrotor_params(_quadrotor_model(v.model)) for v in m.vehicles]
    g = m.following.gains
    gains: list[GeometricGains] | None = None
    if any(k is not None for k in (g.k_x, g.k_v, g.k_R, g.k_omega)):
        gains = []
        for params in vehicles:
            base = GeometricGains.for_vehicle(params)
            gains.append(
                GeometricGains(
                    base.k_x if g.k_x is None else np.full(3, g.k_x),
                    base.k_v if g.k_v is None else np.full(3, g.k_v),
                    base.k_R if g.k_R is None else np.full(3, g.k_R),
                    base.k_Omega if g.k_omega is None else np.full(3, g.k_omega),
                )
            )
    dist = m.following.disturbances
    # thrust and moment draw from different streams of the one seed
    disturbance = _channel(dist.thrust, n, duration_s, dist.seed * 2, True) + _channel(
        dist.moment, n, duration_s, dist.seed * 2 + 1, False
    )
    offsets = m.following.initial_offsets
    pos = np.array([offsets[k].position if k in offsets else [0.0] * 3 for k in m.names])
    vel = np.array([offsets[k].velocity if k in offsets else [0.0] * 3 for k in m.names])
    att = np.radians(
        np.array([offsets[k].attitude_deg if k in offsets else [0.0] * 3 for k in m.names])
    )
    return SE3Follower(
        vehicle=vehicles,
        gains=gains,
        disturbance=disturbance,
        position_offset_m=pos,
        velocity_offset_mps=vel,
        attitude_offset_rad=att,
    )


def simulation_duration(m: Mission, trajectories: Sequence[Trajectory]) -> float:
    """The simulated time: the mission's, or the longest path plus 2 s."""
    if m.simulation.duration_s is not None:
        return float(m.simulation.duration_s)
    return float(max(tr.duration for tr in trajectories) + 2.0)


def simulation_step(m: Mission) -> float:
    """The integration step: the mission's, or 1 ms for SE(3) following and 10 ms ideal."""
    return m.simulation_step_s


def _tilt_limit_deg(model: IdealModel | QuadrotorModel) -> float:
    """arccos(m g / (4 u_max)): past it full thrust no longer holds the altitude."""
    if not isinstance(model, QuadrotorModel):
        return 90.0
    p = quadrotor_params(model)
    return math.degrees(math.acos(min(1.0, p.hover_thrust_n / (4 * p.rotor_thrust_max_n))))


def flight_envelope(
    m: Mission, trajectories: Sequence[Trajectory], rho: float | None = None
) -> FlightEnvelope:
    """What :func:`fleetsync.mission.verdict.flight_verdict` holds a flight of mission ``m`` to.

    Rotor limits apply to the SE(3) follower only; the ground is z = 0 or the geofence floor
    if that is lower; ``rho`` bounds the position error when given (14).
    """
    rotors = None
    if m.following.type == "se3":
        rotors = [quadrotor_params(_quadrotor_model(v.model)) for v in m.vehicles]
    geofence = None
    ground = 0.0
    if m.geofence is not None:
        geofence = (np.array(m.geofence.min, dtype=float), np.array(m.geofence.max, dtype=float))
        ground = min(0.0, float(m.geofence.min[2]))
    return FlightEnvelope(
        names=tuple(m.names),
        clearance_m=m.clearance,
        v_min_mps=np.array([v.limits.v_min for v in m.vehicles]),
        v_max_mps=np.array([v.limits.v_max for v in m.vehicles]),
        a_max_mps2=np.array([v.limits.a_max for v in m.vehicles]),
        t_final_s=np.array([tr.duration for tr in trajectories]),
        tilt_max_deg=np.array([_tilt_limit_deg(v.model) for v in m.vehicles]),
        rotor_thrust_min_n=None
        if rotors is None
        else np.array([p.rotor_thrust_min_n for p in rotors]),
        rotor_thrust_max_n=None
        if rotors is None
        else np.array([p.rotor_thrust_max_n for p in rotors]),
        obstacles=tuple(planner_obstacles(m)),
        obstacle_clearance_m=m.planner.obstacle_clearance,
        geofence=geofence,
        ground_z_m=ground,
        position_error_max_m=rho,
        clearance_margin=None if m.paths else m.planner.clearance_margin,
    )


def check_simulation(m: Mission, trajectories: Sequence[Trajectory]) -> None:
    """Refuse (BadInput) time settings that cannot work on these paths, before any writing.

    What the file alone decides was refused when it was loaded (``spec._simulation_problems``);
    this is the rest, known once the paths are: the planned duration of a free final time,
    against the step, the QoS window, the delay and :data:`IMPLICIT_DURATION_CAP_S`.
    """
    duration = simulation_duration(m, trajectories)
    if m.simulation.duration_s is None and duration > IMPLICIT_DURATION_CAP_S:
        raise BadInput(
            f"simulation.duration_s: the longest planned path ({duration - 2.0:.6g} s, "
            f"planner.final_time) plus 2 s would simulate {duration:.6g} s "
            f"({duration / 3600:.2g} h) of mission time, more than the "
            f"{IMPLICIT_DURATION_CAP_S:g} s simulated without asking: give "
            "simulation.duration_s to simulate that long, or lower planner.final_time.max"
        )
    check_time_settings(m, duration, simulation_step(m))


def closed_loop_inputs(
    m: Mission, trajectories: Sequence[Trajectory]
) -> tuple[NetworkModel, ClosedLoopOptions]:
    """The network and the options of :func:`fleetsync.mission.closed_loop.simulate_closed_loop`
    for mission ``m`` along ``trajectories`` (the mission's settings, as the options check them)."""
    from fleetsync.coordination.offsets import OffsetSchedule, VirtualLeader
    from fleetsync.mission.closed_loop import ClosedLoopOptions

    duration = simulation_duration(m, trajectories)
    step = simulation_step(m)
    n = len(m.vehicles)
    times, values = offset_schedule_arrays(m)
    leader = None
    if m.coordination.leader:
        leader = VirtualLeader([m.names.index(name) for name in m.coordination.leader], n)
    log_dt = 1.0 / m.simulation.log_rate_hz
    c = m.coordination
    return network_model(m, duration), ClosedLoopOptions(
        duration_s=duration,
        a=c.a,
        b=c.b,
        delta=c.delta,
        gamma0=initial_gamma(m),
        gamma_dot0=initial_gamma_dot(m),
        use_alpha=c.use_alpha,
        offsets=OffsetSchedule(times, values),
        leader=leader,
        follower=se3_follower(m, duration) if m.following.type == "se3" else "ideal",
        braking_accel_mps2=np.array([v.planning_limits.a_max for v in m.vehicles]),
        dt_s=step,
        log_dt_s=max(step, round(log_dt / step) * step),
    )


def simulate_mission(
    m: Mission,
    trajectories: Sequence[Trajectory],
    *,
    use_alpha: bool | None = None,
    network_type: str | None = None,
    follower: str | None = None,
    progress: Callable[[float, float], None] | None = None,
    rho: float | None = None,
) -> SimulationOutcome:
    """Simulate a mission along its paths.

    Parameters
    ----------
    m : Mission
    trajectories : sequence of Trajectory
        The paths x_d,i in the order of ``m.vehicles`` (planned or given).
    use_alpha, network_type, follower : optional
        Overrides of the mission's settings (the paper's ablations).
    progress : callable(t_done_s, t_total_s), optional
    rho : float, optional
        Path-following error bound of (14) (m) that the verdict holds the position error to.
    """
    from fleetsync.mission.closed_loop import simulate_closed_loop

    if network_type is not None or follower is not None or use_alpha is not None:
        changes: dict[str, object] = {}
        if network_type is not None:
            changes["network"] = m.network.as_type(network_type)
        if follower is not None:
            changes["following"] = m.following.model_copy(update={"type": follower})
        if use_alpha is not None:
            changes["coordination"] = m.coordination.model_copy(update={"use_alpha": use_alpha})
        m = m.model_copy(update=changes)
    check_simulation(m, trajectories)
    duration = simulation_duration(m, trajectories)
    step = simulation_step(m)
    is_se3 = m.following.type == "se3"
    c = m.coordination
    network, options = closed_loop_inputs(m, trajectories)
    log = simulate_closed_loop(trajectories, network, options, progress=progress)
    metrics = simulation_metrics(
        RunSamples(
            log.t,
            log.gamma,
            log.gamma_dot,
            log.gamma_ddot,
            log.x,
            log.x_des,
            xdot_d=log.xdot_des,
            xddot_d=log.xddot_des,
            offsets=log.offsets,
        ),
        FleetLimits(
            names=m.names,
            clearance_m=m.clearance,
            v_max=np.array([v.limits.v_max for v in m.vehicles]),
            a_max=np.array([v.limits.a_max for v in m.vehicles]),
            t_final_nominal=np.array([tr.duration for tr in trajectories]),
        ),
    )
    metrics["follower"] = m.following.type
    metrics["network"] = m.network.type
    metrics["use_alpha"] = c.use_alpha
    metrics["within_paper_guarantee"] = bool(log.within_paper_guarantee)
    metrics["step_s"] = step
    metrics["duration_s"] = duration
    verdict = flight_verdict(
        log.t,
        log.x,
        R=log.R,
        xdot_des=log.xdot_des,
        xddot_des=log.xddot_des,
        gamma=log.gamma,
        e_x_norm=log.e_x_norm,
        rotor_thrust_n=log.rotor_thrust_n if is_se3 else None,
        envelope=flight_envelope(m, trajectories, rho),
    )
    metrics["flight_verdict"] = verdict.to_dict()
    return SimulationOutcome(log, metrics, verdict)


def sim_arrays(m: Mission, log: SimulationLog) -> dict[str, np.ndarray]:
    """The arrays of ``sim.npz``, the logged signals the viewer and the verdict read."""
    return {
        "t": log.t,
        "names": np.array(m.names),
        "gamma": log.gamma,
        "gamma_dot": log.gamma_dot,
        "gamma_ddot": log.gamma_ddot,
        "x": log.x,
        "x_des": log.x_des,
        "v": log.v,
        "xdot_des": log.xdot_des,
        "xddot_des": log.xddot_des,
        "rotor_thrust_n": log.rotor_thrust_n,
        "adjacency": log.adjacency.astype(bool),
        "e_x_norm": log.e_x_norm,
        "x_pf_norm": log.x_pf_norm,
        "x_tc_norm": log.x_tc_norm,
        "offsets": log.offsets,
        "R": log.R,
    }


def warm_up(
    mission_path: str, part: str = "all", step: subprocess.Popen[bytes] | None = None
) -> None:
    """Compile the closed loop of a mission into numba's cache, along straight lines.

    The lines run from each start to its goal; the argument types (network, follower,
    vehicles) are the mission's, so the simulation that follows loads every kernel from the
    cache. ``part="all"`` runs ``warm_up(mission_path, "step")`` in a second process (the
    SE(3) fleet step, about a third of the work; ``step`` if given is that process, already
    started), compiles the loop's other kernels meanwhile, waits for it and compiles the loop
    itself (:func:`fleetsync.mission.closed_loop.compile_closed_loop`): on two cores, the cold
    compilation takes about 2/3 of its time in one process. Best effort: any problem is left
    for the real run to report.
    """
    from fleetsync.geometry.trajectory import bezier_trajectory
    from fleetsync.mission.closed_loop import compile_closed_loop
    from fleetsync.mission.loader import load_mission

    if part == "all" and step is None:
        step = warm_up_process(Path(mission_path), "step")
    try:
        m = load_mission(Path(mission_path))
        degree = m.planner.degree
        duration = max(1.0, (m.simulation.duration_s or 10.0) - 2.0)
        # (nudged off the line, so that a vehicle whose start is its goal still moves)
        nudge = 1e-3 * np.arange(degree + 1)[:, None]
        lines = [
            bezier_trajectory(np.linspace(v.start, v.goal, degree + 1) + nudge, duration)
            for v in m.vehicles
        ]
        check_simulation(m, lines)
        network, options = closed_loop_inputs(m, lines)
        compile_closed_loop(lines, network, options, part="step" if part == "step" else "callees")
        if step is not None:
            wait_for_compilation(step)
            step = None
            compile_closed_loop(lines, network, options, part="loop")
    except Exception:  # a warm-up: the real run reports problems
        return
    finally:
        if step is not None:  # this part failed: let the other one finish its cache entries
            wait_for_compilation(step)
