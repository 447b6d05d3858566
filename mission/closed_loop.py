r"""The closed loop of a mission: references x_d,i(gamma_i), network, law (20), followers.

One compiled (numba) loop advances the whole fleet with a fixed step h. At t_k = k h:

1. each vehicle's reference and its gamma-derivatives at gamma_i(t_k), from the padded Bezier
   arrays (:func:`fleetsync.geometry.bernstein_kernels.trajectory_state_into` for x_d, x_d',
   x_d'' in one de Casteljau pass, :func:`fleetsync.geometry.bernstein_kernels.evaluate_into`
   on the derivative curves for x_d''', x_d''''); after t_i* each path goes on with the braking piece of
   :mod:`fleetsync.mission.braking` (continuous position, velocity and acceleration, at most the braking
   limit) and then holds its stopping point at rest; before 0 it holds the start;
2. the links A(t_k) from the vehicles' actual positions, in place
   (:func:`fleetsync.coordination.network_kernels.links_core`: the brute-force
   :func:`fleetsync.coordination.networks.adjacency_kernel`'s numbers, with the range tested
   between rebuilds only for the pairs near R);
3. alpha_i = xdot_d,i . e_x,i / (||xdot_d,i|| + delta) with xdot_d = x_d' gamma_dot
   (:func:`fleetsync.coordination.law.alpha_term`; zero when switched off, the red curve of Fig. 9);
4. the coordination input gamma_ddot of (20) with desired offsets o(t_k) and an optional
   virtual leader (:func:`fleetsync.coordination.law.coordination_acceleration_links_core`,
   the dense law's numbers bit for bit); with a communication delay of D = delay_s / h
   steps the neighbours' gamma_j - o_j are those of step k - D (a ring buffer; outside the
   paper's guarantee);
5. the commanded motion by the chain rule, xdot_d = x' gamma_dot, xddot_d = x'' gamma_dot^2 +
   x' gamma_ddot (and jerk and snap with gamma^(3) = gamma^(4) = 0, for the attitude
   feed-forward only; :mod:`fleetsync.following.reference`);
6. the follower: "ideal", x = x_d and x_PF = 0; or "se3", the quadrotor with the geometric
   controller, rotor saturation and input disturbances, one RK4 step of h
   (:func:`fleetsync.following.tracking.fleet_step_kernel`);
7. gamma, gamma_dot integrated exactly for gamma_ddot held over the step:
   gamma += h gamma_dot + h^2/2 gamma_ddot, gamma_dot += h gamma_ddot.

The coordination error logged is ||x_TC|| = ||[xi; z]|| with xi = Q (gamma - o) (18) and
z = gamma_dot - 1 (19); ||Q e|| = ||e - mean(e) 1|| since Q^T Q = I - 1 1^T / n.

The loop runs in chunks of simulated time and calls ``progress(t_done, t_total)`` between them;
it has no randomness of its own (a random disturbance is drawn from its seed beforehand), so the
same inputs give the same numbers, whatever the chunk size.

Note: numba's on-disk cache keys a compiled function on its own source file only; after editing
an engine kernel, clear ``__pycache__`` of :mod:`fleetsync.mission` to recompile this loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.coordination.law import alpha_term_core, coordination_acceleration_links_core
from fleetsync.coordination.network_kernels import LinkScratch, links_core
from fleetsync.coordination.networks import CompiledNetwork, NetworkModel
from fleetsync.coordination.offsets import OffsetSchedule, VirtualLeader, offsets_core
from fleetsync.following._so3 import INTERNAL
from fleetsync.following.controller import (
    GeometricGains,
    flat_attitude_core,
    geometric_control_core,
    pack_gains,
)
from fleetsync.following.disturbances import (
    DisturbanceArrays,
    InputDisturbance,
    disturbance_core,
    no_disturbance,
)
from fleetsync.following.quadrotor import (
    FleetArrays,
    FleetParams,
    QuadrotorParams,
    QuadrotorState,
    quadrotor_1p5kg,
    rigid_body_rk4_core,
    saturate_wrench_core,
)
from fleetsync.following.reference import chain_rule_core
from fleetsync.following.tracking import FleetScratch, fleet_step_core
from fleetsync.geometry.bernstein import elevate
from fleetsync.geometry.bernstein_kernels import evaluate_into, trajectory_state_into
from fleetsync.geometry.trajectory import Trajectory
from fleetsync.mission.braking import with_braking

__all__ = [
    "ClosedLoopOptions",
    "SE3Follower",
    "SimulationLog",
    "compile_closed_loop",
    "simulate_closed_loop",
]

_DERIVATIVES = 5  # x_d and 4 gamma-derivatives (snap enters the attitude feed-forward)


@dataclass(frozen=True)
class SE3Follower:
    """Set-up of the SE(3) follower: vehicles, gains, disturbance and initial offsets.

    Attributes
    ----------
    vehicle : QuadrotorParams or sequence of n
        Default: :func:`fleetsync.following.quadrotor.quadrotor_1p5kg`.
    gains : GeometricGains, sequence of n, or None
        None: :meth:`GeometricGains.for_vehicle` of each vehicle.
    disturbance : InputDisturbance or None
        Input disturbance on thrust and moments (None: none).
    position_offset_m : array_like (n, 3) or None
        x_i(0) - x_d,i(gamma_i(0)) (m).
    velocity_offset_mps : array_like (n, 3) or None
        v_i(0) - xdot_d,i(0) (m/s).
    attitude_offset_rad : array_like (n, 3) or None
        Rotation vector r_i with R_i(0) = exp(hat(r_i)) R_flat,i, where R_flat,i is the attitude
        that flies xddot_d,i(0) (rad).
    yaw_rad : float or array_like (n,)
        Constant heading reference psi_d,i (rad).
    """

    vehicle: QuadrotorParams | Sequence[QuadrotorParams] = field(default_factory=quadrotor_1p5kg)
    gains: GeometricGains | Sequence[GeometricGains] | None = None
    disturbance: InputDisturbance | None = None
    position_offset_m: ArrayLike | None = None
    velocity_offset_mps: ArrayLike | None = None
    attitude_offset_rad: ArrayLike | None = None
    yaw_rad: float | ArrayLike = 0.0


@dataclass(frozen=True)
class SimulationLog:
    """Samples of a closed-loop run at the log rate (K samples, n vehicles), SI units.

    Attributes
    ----------
    t : (K,) s
    gamma, gamma_dot, gamma_ddot : (K, n)
        Virtual times (s), rates (-) and the coordination input (1/s) applied after t.
    x, v : (K, n, 3)
        Flown position (m) and velocity (m/s).
    R : (K, n, 3, 3)
        Attitude (for the ideal follower, the attitude that flies xddot_des).
    x_des, xdot_des, xddot_des : (K, n, 3)
        x_d,i(gamma_i(t)) and its time derivatives by the chain rule (m, m/s, m/s^2).
    e_x_norm : (K, n)
        ||x_d - x|| (m).
    x_pf_norm : (K, n)
        ||x_PF,i|| = ||[e_x; e_v; e_R]|| (11); 0 for the ideal follower.
    alpha : (K, n)
        The path-following term of (20) (0 when switched off).
    offsets : (K, n)
        Desired offsets o(t) (s).
    adjacency : (K, n, n) bool
        Links A(t) (row i: whom vehicle i hears).
    x_tc_norm : (K,)
        ||[Q (gamma - o); gamma_dot - 1]|| (Theorem 1, Fig. 8).
    rotor_thrust_n : (K, n, 4)
        Rotor thrusts u = B^-1 [f; M] the controller commands, before saturation (N); 0 for
        the ideal follower.
    follower : str
        "ideal" or "se3".
    dt_s, log_dt_s : float
        Integration step and log interval (s).
    delay_steps : int
        Communication delay in steps (0: none).
    use_alpha : bool
    within_paper_guarantee : bool
        False for directed links or a delay (outside Assumption 2).
    wall_time_s : float
        Wall-clock time of the loop (s), without compilation.
    cpu_time_s : float
        CPU time of the calling thread in the loop (s): the loop's cost on a shared machine.
    compile_time_s : float
        Wall-clock time of the numba compilation, or of loading it from the cache (s).
    """

    t: NDArray[np.float64]
    gamma: NDArray[np.float64]
    gamma_dot: NDArray[np.float64]
    gamma_ddot: NDArray[np.float64]
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    R: NDArray[np.float64]
    x_des: NDArray[np.float64]
    xdot_des: NDArray[np.float64]
    xddot_des: NDArray[np.float64]
    e_x_norm: NDArray[np.float64]
    x_pf_norm: NDArray[np.float64]
    alpha: NDArray[np.float64]
    offsets: NDArray[np.float64]
    adjacency: NDArray[np.bool_]
    x_tc_norm: NDArray[np.float64]
    rotor_thrust_n: NDArray[np.float64]
    follower: str
    dt_s: float
    log_dt_s: float
    delay_steps: int
    use_alpha: bool
    within_paper_guarantee: bool
    wall_time_s: float
    cpu_time_s: float
    compile_time_s: float


class _PaddedPaths(NamedTuple):
    """Reference arrays for the kernel, padded over vehicles to one degree N and K pieces.

    breaks (n, K + 1) (padded after each vehicle's own breaks); n_pieces (n,) int64; c0, c3,
    c4 (n, K, N + 1 - d, 3): control points of d^d x / dgamma^d per piece for d = 0, 3, 4 (the
    first two derivatives come from c0 in the same de Casteljau pass).
    """

    breaks: NDArray[np.float64]
    n_pieces: NDArray[np.int64]
    c0: NDArray[np.float64]
    c3: NDArray[np.float64]
    c4: NDArray[np.float64]


def _pad_paths(trajectories: Sequence[Trajectory]) -> _PaddedPaths:
    degree = max(max(tr.degree for tr in trajectories), _DERIVATIVES - 1)
    k_max = max(tr.n_pieces for tr in trajectories)
    n = len(trajectories)
    breaks = np.empty((n, k_max + 1))
    n_pieces = np.empty(n, dtype=np.int64)
    orders = (0, 3, 4)
    coeffs = [np.empty((n, k_max, degree + 1 - d, 3)) for d in orders]
    for i, tr in enumerate(trajectories):
        # Degree elevation is exact, so every vehicle can share one array shape.
        points = np.stack([elevate(p, degree - tr.degree) for p in tr.control_points])
        lifted = Trajectory(tr.breaks, points)
        k = tr.n_pieces
        n_pieces[i] = k
        breaks[i, : k + 1] = tr.breaks
        breaks[i, k + 1 :] = tr.breaks[-1]
        for c, d in zip(coeffs, orders, strict=True):
            dp = lifted.derivative_points(d)
            c[i, :k] = dp
            c[i, k:] = dp[-1]  # unused padding
    c0, c3, c4 = (np.ascontiguousarray(c) for c in coeffs)
    return _PaddedPaths(breaks, n_pieces, c0, c3, c4)


@njit(**INTERNAL)
def _path_at(gamma, paths, orders, out):
    """x_d,i and its first ``orders - 1`` gamma-derivatives at gamma_i into out (n, 5, 3).

    Position, first and second derivative come from one de Casteljau pass
    (:func:`fleetsync.geometry.bernstein_kernels.trajectory_state_into`, which also holds the
    start and goal outside [0, t_i*]); the third and fourth, needed by the SE(3) feed-forward
    only, from the derivative curves (:func:`fleetsync.geometry.bernstein_kernels.evaluate_into`),
    into ``out`` with one scratch for all vehicles (no array allocated per vehicle).
    """
    breaks = paths.breaks
    n = gamma.shape[0]
    work = np.empty((paths.c0.shape[2], 3))  # one scratch for every vehicle: no allocation each
    for i in range(n):
        k_i = paths.n_pieces[i]
        g = gamma[i]
        row = out[i]
        trajectory_state_into(breaks[i, : k_i + 1], paths.c0[i, :k_i], g, work, row)
        for c in range(3):
            out[i, 3, c] = 0.0
            out[i, 4, c] = 0.0
        if orders <= 3 or g < 0.0 or g > breaks[i, k_i]:
            continue  # held at the start or goal: the derivatives stay 0
        k = 0
        while k < k_i - 1 and g >= breaks[i, k + 1]:
            k += 1
        tau = (g - breaks[i, k]) / (breaks[i, k + 1] - breaks[i, k])
        if tau > 1.0:
            tau = 1.0
        evaluate_into(paths.c3[i, k], tau, work, row[3])
        evaluate_into(paths.c4[i, k], tau, work, row[4])


class _Loop(NamedTuple):
    """Fixed settings of a run: steps K, log every L steps, step h (s), SE(3) follower or not."""

    steps: int
    log_every: int
    dt: float
    se3: bool


class _Coordination(NamedTuple):
    """State and settings of law (20): gamma, gamma_dot (n,) advanced in place; gains a, b,
    delta; alpha on or off; leader gain mask (n,) and gamma_0(0); offset schedule (times (S,),
    values (S, n)); the ring of what each vehicle sent (D + 1, n) and the delay D (steps)."""

    gamma: NDArray[np.float64]
    gamma_dot: NDArray[np.float64]
    a: float
    b: float
    delta: float
    use_alpha: bool
    leader_mask: NDArray[np.float64]
    leader_gamma0: float
    offset_times: NDArray[np.float64]
    offset_values: NDArray[np.float64]
    heard_ring: NDArray[np.float64]
    delay_steps: int


class _Network(NamedTuple):
    """The arrays of a :class:`fleetsync.coordination.networks.CompiledNetwork` for its kernel,
    and the run's links A(t_k) (updated in place at every step)."""

    schedule_times: NDArray[np.float64]
    schedule_adjacency: NDArray[np.float64]
    range_m: float
    loss_period_s: float
    loss_masks: NDArray[np.float64]
    links: LinkScratch


class _Vehicles(NamedTuple):
    """The SE(3) fleet: packed state (n, 18) advanced in place, parameters, gains (n, 4, 3),
    input disturbance, yaw reference (n, 3)."""

    state: NDArray[np.float64]
    fleet: FleetArrays
    gains: NDArray[np.float64]
    disturbance: DisturbanceArrays
    yaw: NDArray[np.float64]


class _Scratch(NamedTuple):
    """Per-step buffers: path derivatives and time derivatives (n, 5, 3), positions and
    velocities at t_k, e_x and xdot_d (n, 3), zeros (n,) for gamma^(3), gamma^(4), the SE(3)
    step's buffers, and the attitude logged (n, 3, 3)."""

    path: NDArray[np.float64]
    reference: NDArray[np.float64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    e_x: NDArray[np.float64]
    xdot_d: NDArray[np.float64]
    zeros: NDArray[np.float64]
    step: FleetScratch
    r_log: NDArray[np.float64]


class _Log(NamedTuple):
    """The logged signals, as in :class:`SimulationLog` (one row per log sample)."""

    t: NDArray[np.float64]
    gamma: NDArray[np.float64]
    gamma_dot: NDArray[np.float64]
    gamma_ddot: NDArray[np.float64]
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    R: NDArray[np.float64]
    x_des: NDArray[np.float64]
    xdot_des: NDArray[np.float64]
    xddot_des: NDArray[np.float64]
    e_x_norm: NDArray[np.float64]
    x_pf_norm: NDArray[np.float64]
    alpha: NDArray[np.float64]
    offsets: NDArray[np.float64]
    adjacency: NDArray[np.bool_]
    x_tc_norm: NDArray[np.float64]
    rotor_thrust_n: NDArray[np.float64]

    @staticmethod
    def empty(samples: int, n: int) -> _Log:
        k = samples
        return _Log(
            t=np.empty(k),
            gamma=np.empty((k, n)),
            gamma_dot=np.empty((k, n)),
            gamma_ddot=np.empty((k, n)),
            x=np.empty((k, n, 3)),
            v=np.empty((k, n, 3)),
            R=np.empty((k, n, 3, 3)),
            x_des=np.empty((k, n, 3)),
            xdot_des=np.empty((k, n, 3)),
            xddot_des=np.empty((k, n, 3)),
            e_x_norm=np.empty((k, n)),
            x_pf_norm=np.empty((k, n)),
            alpha=np.empty((k, n)),
            offsets=np.empty((k, n)),
            adjacency=np.empty((k, n, n), dtype=np.bool_),
            x_tc_norm=np.empty(k),
            rotor_thrust_n=np.zeros((k, n, 4)),
        )


# Inlined into its one caller: a separate compilation of this function costs more than it
# saves.
@njit(cache=True, inline="always")
def _log_sample(k, loop, coord, gamma_ddot, alpha, offsets, links, vehicles, scr, log):
    """The log row of step k (a multiple of ``loop.log_every``): the steps 1-6 of the module
    docstring, before step 7."""
    j = k // loop.log_every
    t = k * loop.dt  # as the loop computes it
    se3 = loop.se3
    gamma = coord.gamma
    gamma_dot = coord.gamma_dot
    reference = scr.reference
    n = gamma.shape[0]
    log.t[j] = t
    mean_e = 0.0
    for i in range(n):
        mean_e += gamma[i] - offsets[i]
    mean_e /= n
    x_tc = 0.0
    for i in range(n):
        dev = gamma[i] - offsets[i] - mean_e
        x_tc += dev * dev + (gamma_dot[i] - 1.0) * (gamma_dot[i] - 1.0)
    log.x_tc_norm[j] = math.sqrt(x_tc)
    if not se3:
        accel = reference[:, 2, :].copy()
        flat_attitude_core(accel, vehicles.yaw[:, 0].copy(), vehicles.fleet.gravity, scr.r_log)
    x_pf = scr.step.control.x_pf
    for i in range(n):
        log.gamma[j, i] = gamma[i]
        log.gamma_dot[j, i] = gamma_dot[i]
        log.gamma_ddot[j, i] = gamma_ddot[i]
        log.alpha[j, i] = alpha[i]
        log.offsets[j, i] = offsets[i]
        ex2 = 0.0
        pf2 = 0.0
        for c in range(3):
            log.x[j, i, c] = scr.positions[i, c]
            log.v[j, i, c] = scr.velocities[i, c]
            log.x_des[j, i, c] = reference[i, 0, c]
            log.xdot_des[j, i, c] = reference[i, 1, c]
            log.xddot_des[j, i, c] = reference[i, 2, c]
            ex2 += scr.e_x[i, c] * scr.e_x[i, c]
            for d in range(3):
                log.R[j, i, c, d] = scr.r_log[i, c, d]
        if se3:
            for c in range(9):
                pf2 += x_pf[i, c] * x_pf[i, c]
            # Commanded rotor thrusts u = B^-1 [f; M], before the rotors clip them.
            control = scr.step.control
            b_inv = vehicles.fleet.allocation_inv
            for r in range(4):
                u = b_inv[i, r, 0] * control.thrust_n[i]
                for c in range(3):
                    u += b_inv[i, r, 1 + c] * control.moment_nm[i, c]
                log.rotor_thrust_n[j, i, r] = u
        log.e_x_norm[j, i] = math.sqrt(ex2)
        log.x_pf_norm[j, i] = math.sqrt(pf2)
    # A_im = weights_t[m, i] where linked[i, m] (LinkScratch); with every weight 1, the range
    # mask alone, read along its rows (the weights' column is a strided read). Row views: numba
    # vectorises a loop over a 1-D row, not over the last index of a 3-D array (2.1 ms against
    # 0.07 ms per 1024 x 1024 sample, alone). In a run the sample's first write costs more: the
    # kernel zeroes the log's fresh pages, 1 MB a sample at 1024 vehicles
    unit = links.key[2] == 1
    for i in range(n):
        linked = links.linked[i]
        out = log.adjacency[j, i]
        if unit:
            for m in range(n):
                out[m] = linked[m] != 0
        else:
            for m in range(n):
                out[m] = linked[m] != 0 and links.weights_t[m, i] != 0.0


@njit(cache=True, nogil=True)
def _run_steps(k_begin, k_end, loop, coord, net, paths, vehicles, scr, log):
    """Steps k_begin <= k < k_end of the closed loop (module docstring), in place.

    It releases the GIL: every array it writes belongs to one run (:func:`_prepare`), so
    flights of a campaign run side by side on threads (:func:`fleetsync.mission.sweep.fly_campaign`).

    ``k_begin < 0``: only the reference at t = 0, into ``scr.path``, ``scr.reference`` (all
    five orders) and the flat attitude ``scr.r_log``, from which the initial state is set. One
    entry from Python for the whole loop: a second compiled entry would optimise and generate
    the machine code of every kernel it calls again, about a second of a cold start.
    """
    gamma = coord.gamma
    gamma_dot = coord.gamma_dot
    heard_ring = coord.heard_ring
    state = vehicles.state
    path = scr.path
    reference = scr.reference
    positions = scr.positions
    velocities = scr.velocities
    se3 = loop.se3
    dt = loop.dt
    n = gamma.shape[0]
    ring = heard_ring.shape[0]
    orders = 5 if se3 or k_begin < 0 else 3  # a variable: a literal would specialise _path_at
    if k_begin < 0:
        _path_at(gamma, paths, orders, path)
        chain_rule_core(path, gamma_dot, scr.zeros, scr.zeros, scr.zeros, reference)
        flat_attitude_core(
            reference[:, 2, :].copy(), vehicles.yaw[:, 0].copy(), vehicles.fleet.gravity, scr.r_log
        )
        return
    for k in range(k_begin, k_end):
        t = k * dt
        _path_at(gamma, paths, orders, path)
        if se3:
            # State at t_k, kept for the log (the step below advances ``state``).
            for i in range(n):
                for c in range(3):
                    positions[i, c] = state[i, c]
                    velocities[i, c] = state[i, 3 + c]
                    for d in range(3):
                        scr.r_log[i, c, d] = state[i, 6 + 3 * c + d]
        for i in range(n):
            for c in range(3):
                scr.xdot_d[i, c] = path[i, 1, c] * gamma_dot[i]
                if not se3:
                    positions[i, c] = path[i, 0, c]
                scr.e_x[i, c] = path[i, 0, c] - positions[i, c]
        links_core(
            net.schedule_times, net.schedule_adjacency, net.range_m, net.loss_period_s,
            net.loss_masks, t, positions, net.links,
        )  # fmt: skip
        alpha = alpha_term_core(scr.xdot_d, scr.e_x, coord.delta)
        if not coord.use_alpha:
            alpha[:] = 0.0
        offsets = offsets_core(coord.offset_times, coord.offset_values, t)
        # What vehicle j sent D steps ago: gamma_j - o_j (the ring holds the last D + 1).
        # Slot (k + 1) mod (D + 1) = (k - D) mod (D + 1) was written at step k - D (or holds
        # the initial value while k < D: the history before t = 0 is taken as gamma(0) - o(0)).
        for i in range(n):
            heard_ring[k % ring, i] = gamma[i] - offsets[i]
        heard = heard_ring[(k + 1) % ring]
        gamma_ddot = coordination_acceleration_links_core(
            gamma, gamma_dot, heard, net.links, alpha, offsets, coord.a, coord.b,
            coord.leader_mask, coord.leader_gamma0 + t,
        )  # fmt: skip
        chain_rule_core(path, gamma_dot, gamma_ddot, scr.zeros, scr.zeros, reference)
        if se3:
            fleet = vehicles.fleet
            if k < loop.steps:
                fleet_step_core(
                    t, dt, state, reference, vehicles.yaw, fleet, vehicles.gains,
                    vehicles.disturbance, scr.step,
                )  # fmt: skip
            else:
                geometric_control_core(
                    state, reference, vehicles.yaw, fleet, vehicles.gains, scr.step.control
                )
        else:
            for i in range(n):
                for c in range(3):
                    velocities[i, c] = reference[i, 1, c]

        if k % loop.log_every == 0:
            _log_sample(k, loop, coord, gamma_ddot, alpha, offsets, net.links, vehicles, scr, log)
        if k < loop.steps:
            h = dt
            for i in range(n):
                gamma[i] += h * gamma_dot[i] + 0.5 * h * h * gamma_ddot[i]
                gamma_dot[i] += h * gamma_ddot[i]


def _per_vehicle(value: ArrayLike | None, shape: tuple[int, ...], name: str) -> NDArray:
    if value is None:
        return np.zeros(shape)
    a = np.asarray(value, dtype=float)
    try:
        a = np.broadcast_to(a, shape)
    except ValueError:
        raise ValueError(f"{name} must broadcast to shape {shape}, got {a.shape}") from None
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return np.ascontiguousarray(a, dtype=float)


def _check_gain(value: float, name: str, positive: bool) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(f"{name} must be {'> 0' if positive else '>= 0'}, got {value}")
    return v


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Settings of a closed-loop run (:func:`simulate_closed_loop`), checked when made.

    The settings that depend on the fleet (gamma0, gamma_dot0, offsets, leader and the
    braking limits against the number of vehicles) are checked by the run.

    Attributes
    ----------
    duration_s : float
        Simulated time (s); rounded up to a whole number of log intervals.
    a, b, delta : float
        Gains of (20) (1/s^2, 1/s) and delta of alpha (m/s); the paper's 1.5, 3.6, 3 by default.
    gamma0, gamma_dot0 : array_like (n,), optional
        gamma(0) (default 0) and gamma_dot(0) (default 1).
    use_alpha : bool
        False drops alpha from (20) (the ablation of Fig. 9, red).
    offsets : OffsetSchedule, optional
        Desired offsets o(t) (default 0: simultaneous arrival).
    leader : VirtualLeader, optional
        gamma_0(t) = t + gamma0_at_zero heard by the linked vehicles.
    follower : "ideal", "se3" or SE3Follower
        "se3" is SE3Follower() (1.5 kg class, no disturbance, no offsets).
    braking_accel_mps2 : float or array_like (n,)
        Braking limit A of :mod:`fleetsync.mission.braking` per vehicle (m/s^2): how hard the
        reference may stop after t_i* (default 5, a_d,max of the 1.5 kg-class vehicle).
    dt_s : float, optional
        Fixed step (s); default 1e-3 for se3, 1e-2 for ideal. log_dt_s must be a multiple.
    log_dt_s : float
        Log interval (s).
    chunk_s : float
        Simulated time between progress calls (s).

    Raises
    ------
    ValueError
        A setting out of range, named (a, b and delta are stored as floats).
    """

    duration_s: float
    a: float = 1.5
    b: float = 3.6
    delta: float = 3.0
    gamma0: ArrayLike | None = None
    gamma_dot0: ArrayLike | None = None
    use_alpha: bool = True
    offsets: OffsetSchedule | None = None
    leader: VirtualLeader | None = None
    follower: Literal["ideal", "se3"] | SE3Follower = "ideal"
    braking_accel_mps2: ArrayLike = 5.0
    dt_s: float | None = None
    log_dt_s: float = 0.01
    chunk_s: float = 1.0

    def __post_init__(self) -> None:
        follower = self.follower
        if isinstance(follower, str):
            if follower not in ("ideal", "se3"):
                raise ValueError(
                    f"follower must be 'ideal', 'se3' or an SE3Follower, got {follower!r}"
                )
        elif not isinstance(follower, SE3Follower):
            raise ValueError(f"follower must be 'ideal', 'se3' or an SE3Follower, got {follower!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        object.__setattr__(self, "a", _check_gain(self.a, "a", positive=False))
        object.__setattr__(self, "b", _check_gain(self.b, "b", positive=False))
        object.__setattr__(self, "delta", _check_gain(self.delta, "delta", positive=True))
        dt, log_dt_s = self.step_s, self.log_dt_s
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt_s must be > 0, got {self.dt_s}")
        if not (math.isfinite(log_dt_s) and log_dt_s > 0):
            raise ValueError(f"log_dt_s must be > 0, got {log_dt_s}")
        log_every = self.log_every
        if log_every < 1 or abs(log_every * dt - log_dt_s) > 1e-9 * log_dt_s:
            raise ValueError(f"log_dt_s ({log_dt_s}) must be a whole multiple of dt_s ({dt})")
        if not (math.isfinite(self.chunk_s) and self.chunk_s > 0):
            raise ValueError(f"chunk_s must be > 0, got {self.chunk_s}")

    def se3_follower(self) -> SE3Follower | None:
        """The SE(3) follower's set-up (a new default one for "se3"); None for "ideal"."""
        if isinstance(self.follower, SE3Follower):
            return self.follower
        return SE3Follower() if self.follower == "se3" else None

    @property
    def step_s(self) -> float:
        """The fixed step h (s): dt_s, or the follower's default."""
        se3 = isinstance(self.follower, SE3Follower) or self.follower == "se3"
        return (1e-3 if se3 else 1e-2) if self.dt_s is None else float(self.dt_s)

    @property
    def log_every(self) -> int:
        """Steps per log interval."""
        return round(self.log_dt_s / self.step_s)

    @property
    def samples(self) -> int:
        """Log samples of the run, t = 0 included."""
        return math.ceil(self.duration_s / (self.log_every * self.step_s) - 1e-9) + 1

    @property
    def steps(self) -> int:
        """Integration steps of the run."""
        return (self.samples - 1) * self.log_every


class _Prepared(NamedTuple):
    """The checked inputs of a run: the loop's arguments after (k_begin, k_end) (the last is
    the log), its step count, step h (s), log interval and progress chunk (steps), the follower,
    the delay (steps), alpha on or off, whether the network is within the paper's guarantee,
    and the time of the first kernel call (s, mostly its compilation or cache load)."""

    args: tuple[_Loop, _Coordination, _Network, _PaddedPaths, _Vehicles, _Scratch, _Log]
    steps: int
    dt: float
    log_every: int
    chunk_steps: int
    se3: bool
    delay_steps: int
    use_alpha: bool
    within_paper_guarantee: bool
    init_s: float


def _prepare(
    trajectories: Sequence[Trajectory],
    network: CompiledNetwork | NetworkModel,
    options: ClosedLoopOptions,
    *,
    start_reference: bool = True,
) -> _Prepared:
    """Check the inputs of :func:`simulate_closed_loop` and build the loop's arguments.

    ``start_reference=False`` leaves the initial reference (and so the initial state) at zero: for
    :func:`compile_closed_loop`, which needs the arguments' types only.
    """
    trajectories = tuple(trajectories)
    n = len(trajectories)
    if n < 1 or not all(isinstance(tr, Trajectory) for tr in trajectories):
        raise ValueError("trajectories must be a non-empty sequence of planner Trajectory")
    if not isinstance(options, ClosedLoopOptions):
        raise ValueError(f"options must be a ClosedLoopOptions, got {type(options).__name__}")
    setup = options.se3_follower()
    se3 = setup is not None
    dt, steps = options.step_s, options.steps
    net = _compiled_network(network, n, steps * dt)
    delay_steps = round(net.delay_s / dt)
    coord = _coordination(options, n, delay_steps)
    braking = _per_vehicle(options.braking_accel_mps2, (n,), "braking_accel_mps2")
    if not np.all(braking > 0):
        raise ValueError(f"braking_accel_mps2 must be > 0, got {braking.tolist()}")
    paths = _pad_paths(
        [with_braking(tr, float(a)) for tr, a in zip(trajectories, braking, strict=True)]
    )
    vehicles, initial_offsets = _vehicles(setup, n)
    scr = _Scratch(
        np.zeros((n, _DERIVATIVES, 3)), np.zeros((n, _DERIVATIVES, 3)), np.zeros((n, 3)),
        np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), FleetScratch.empty(n),
        np.zeros((n, 3, 3)),
    )  # fmt: skip
    network_arrays = _Network(
        net.schedule_times, net.schedule_adjacency, float(net.range_m),
        float(net.loss_period_s), net.loss_masks,
        LinkScratch.empty(n, _skin_m(float(net.range_m))),
    )  # fmt: skip
    loop = _Loop(steps, options.log_every, float(dt), se3)
    args = (loop, coord, network_arrays, paths, vehicles, scr, _Log.empty(options.samples, n))
    start = time.perf_counter()
    if start_reference:
        _run_steps(-1, -1, *args)  # the reference at t = 0 into path, reference and r_log
    init_s = time.perf_counter() - start  # mostly compiling the loop (or loading it from the cache)
    if initial_offsets is not None and start_reference:
        vehicles.state[:] = _initial_state(scr, *initial_offsets).packed()
    return _Prepared(
        args,
        steps, float(dt), options.log_every, max(1, round(options.chunk_s / dt)), se3,
        delay_steps, bool(options.use_alpha), bool(net.within_paper_guarantee), init_s,
    )  # fmt: skip


def _skin_m(range_m: float) -> float:
    """Half-width of the links' Verlet band (m) for a range R (m): 0.5 m (0 without a range).

    It sets how often the range mask is rebuilt (when a vehicle has moved s / 2 = 0.25 m:
    every 25 steps of 1 ms at 10 m/s) against how many pairs are tested between rebuilds
    (those within s of R); the links are the brute-force ones whatever it is
    (:func:`fleetsync.coordination.network_kernels.links_core`). On the 1024-vehicle ring of
    ``bench/simulate.py`` 0.5 m tested 9 300 pairs a step, 1 m 18 800, for the same rebuilds'
    cost per step within the noise.
    """
    return 0.5 if math.isfinite(range_m) and range_m > 0 else 0.0


def _compiled_network(
    network: CompiledNetwork | NetworkModel, n: int, duration_s: float
) -> CompiledNetwork:
    """The network compiled for n vehicles over the run (a model is compiled here)."""
    if isinstance(network, CompiledNetwork):
        net = network
    elif isinstance(network, NetworkModel):
        net = network.compile(n, duration_s)
    else:
        raise ValueError(f"network must be a CompiledNetwork or a network model, got {network!r}")
    if net.n != n:
        raise ValueError(f"network is compiled for {net.n} vehicles, trajectories has {n}")
    return net


def _coordination(options: ClosedLoopOptions, n: int, delay_steps: int) -> _Coordination:
    """Initial state and settings of law (20) for n vehicles, checked against n."""
    gamma = _per_vehicle(options.gamma0, (n,), "gamma0").copy()
    gamma_dot0 = 1.0 if options.gamma_dot0 is None else options.gamma_dot0
    gamma_dot = _per_vehicle(gamma_dot0, (n,), "gamma_dot0").copy()
    offsets, leader = options.offsets, options.leader
    if offsets is None:
        offsets = OffsetSchedule.constant(np.zeros(n))
    if not isinstance(offsets, OffsetSchedule) or offsets.n != n:
        raise ValueError(f"offsets must be an OffsetSchedule for {n} vehicles")
    if leader is not None and (not isinstance(leader, VirtualLeader) or leader.n_vehicles != n):
        raise ValueError(f"leader must be a VirtualLeader for {n} vehicles")
    leader_mask = np.zeros(n) if leader is None else leader.gain_mask()
    leader_gamma0 = 0.0 if leader is None else leader.gamma0_at_zero
    ring = np.zeros((delay_steps + 1, n))
    ring[:] = gamma - offsets.at(0.0)
    return _Coordination(
        gamma, gamma_dot, options.a, options.b, options.delta, bool(options.use_alpha),
        leader_mask, float(leader_gamma0), offsets.times, offsets.offsets, ring, delay_steps,
    )  # fmt: skip


def _vehicles(
    setup: SE3Follower | None, n: int
) -> tuple[_Vehicles, tuple[NDArray, NDArray, NDArray] | None]:
    """The fleet's kernel arrays and, for the SE(3) follower, its initial attitude, position
    and velocity offsets (placeholders for the ideal follower, which only needs gravity)."""
    setup_ = setup or SE3Follower()
    fleet = FleetParams.from_params(setup_.vehicle, n)
    if setup_.gains is None:
        gains = pack_gains([GeometricGains.for_vehicle(p) for p in fleet.vehicles], n)
    else:
        gains = pack_gains(setup_.gains, n)
    disturbance = setup_.disturbance if setup_.disturbance is not None else no_disturbance(n)
    if disturbance.n != n:
        raise ValueError(f"disturbance is for {disturbance.n} vehicles, not {n}")
    yaw_ref = np.zeros((n, 3))
    yaw_ref[:, 0] = _per_vehicle(setup_.yaw_rad, (n,), "yaw_rad")
    initial_offsets = None
    if setup is not None:
        initial_offsets = (
            # scipy needs a writable buffer, and _per_vehicle may return a read-only broadcast
            np.array(_per_vehicle(setup.attitude_offset_rad, (n, 3), "attitude_offset_rad")),
            _per_vehicle(setup.position_offset_m, (n, 3), "position_offset_m"),
            _per_vehicle(setup.velocity_offset_mps, (n, 3), "velocity_offset_mps"),
        )
    state = np.zeros((n, 18))
    vehicles = _Vehicles(state, fleet.kernel_arrays(), gains, disturbance.kernel_arrays(), yaw_ref)
    return vehicles, initial_offsets


def _initial_state(
    scr: _Scratch, rotvec: NDArray, position_offset: NDArray, velocity_offset: NDArray
) -> QuadrotorState:
    """The SE(3) fleet at t = 0: the reference at t = 0 (in ``scr``) moved by the offsets."""
    n = rotvec.shape[0]
    if np.any(rotvec != 0.0):
        from scipy.spatial.transform import Rotation  # 0.6-1 s to import: only when needed

        rot = Rotation.from_rotvec(rotvec).as_matrix()
    else:
        rot = np.tile(np.eye(3), (n, 1, 1))  # what scipy returns for r = 0, exactly
    reference = scr.reference
    return QuadrotorState(
        x=reference[:, 0] + position_offset,
        v=reference[:, 1] + velocity_offset,
        R=rot @ scr.r_log,
        Omega=np.zeros((n, 3)),
    )


def simulate_closed_loop(
    trajectories: Sequence[Trajectory],
    network: CompiledNetwork | NetworkModel,
    options: ClosedLoopOptions,
    *,
    progress: Callable[[float, float], None] | None = None,
) -> SimulationLog:
    """Run the mission's closed loop (module docstring) and return its log.

    Parameters
    ----------
    trajectories : sequence of n Trajectory
        Desired paths x_d,i, parametrised by the virtual time gamma_i (s).
    network : CompiledNetwork or a network model
        A model is compiled for n vehicles and the run's duration.
    options : ClosedLoopOptions
        Duration, gains of (20), initial state, offsets, leader, follower, steps.
    progress : callable(t_done_s, t_total_s), optional
        Called after every chunk of ``options.chunk_s`` simulated seconds.

    Returns
    -------
    SimulationLog
        The samples of the run at ``options.log_dt_s``.
    """
    run = _prepare(trajectories, network, options)
    args_static = run.args
    log = args_static[-1]
    steps, dt, chunk_steps = run.steps, run.dt, run.chunk_steps
    # Zero steps: compiles (or loads from numba's cache) without running, timed apart.
    start = time.perf_counter()
    _run_steps(0, 0, *args_static)
    compile_s = run.init_s + time.perf_counter() - start
    wall = 0.0
    cpu = 0.0
    total_s = steps * dt
    for k0 in range(0, max(steps, 1), chunk_steps):
        k1 = min(k0 + chunk_steps, steps)
        start = time.perf_counter()
        start_cpu = time.thread_time()
        # The last chunk also takes the final sample (k = steps), which logs but does not step.
        _run_steps(k0, k1 + 1 if k1 == steps else k1, *args_static)
        wall += time.perf_counter() - start
        cpu += time.thread_time() - start_cpu
        if progress is not None:
            progress(k1 * dt, total_s)
    return SimulationLog(
        **log._asdict(),
        follower="se3" if run.se3 else "ideal",
        dt_s=dt,
        log_dt_s=run.log_every * dt,
        delay_steps=run.delay_steps,
        use_alpha=run.use_alpha,
        within_paper_guarantee=run.within_paper_guarantee,
        wall_time_s=wall,
        cpu_time_s=cpu,
        compile_time_s=compile_s,
    )


def compile_closed_loop(
    trajectories: Sequence[Trajectory],
    network: CompiledNetwork | NetworkModel,
    options: ClosedLoopOptions,
    *,
    part: Literal["step", "callees", "loop"],
) -> None:
    """Compile the kernels of a run with these inputs into numba's cache, without running it.

    The parts split a cold compilation over processes (:func:`fleetsync.mission.simulate.warm_up`):
    ``"step"`` is the SE(3) fleet step (:func:`fleetsync.following.tracking.fleet_step_core` and the
    controller, saturation and disturbance kernels it calls, about 30 % of the work);
    ``"callees"`` every other kernel the loop calls (the rigid-body RK4 first, then the
    reference, links, law (20), chain rule, attitude); ``"loop"`` the loop itself, which
    loads the kernels it calls from the cache when the other parts are done (and compiles
    those that are not). The types are those of the run's arguments, so the run then loads
    every kernel from the cache. ``options`` are those of :func:`simulate_closed_loop`.
    """
    from numba import typeof, types

    if part == "loop":
        _prepare(trajectories, network, options)  # its first call of the loop compiles it
        return
    # The fleet step is compiled for the ideal follower too: the follower is a run-time switch
    # of the loop.
    args = _prepare(trajectories, network, options, start_reference=False).args
    _, coord, net, paths, vehicles, scr, _ = args
    f8 = typeof(0.0)
    step = scr.step
    state, fleet = typeof(vehicles.state), typeof(vehicles.fleet)
    thrust, moment = typeof(step.thrust_n), typeof(step.moment_nm)
    if part == "step":
        # Its callees first, but the rigid-body RK4, which "callees" compiles meanwhile: the
        # loop waits for both parts, and the fleet step was the longer (about 4 s against 2.3 s).
        geometric_control_core.compile(
            (state, typeof(scr.reference), typeof(vehicles.yaw), fleet, typeof(vehicles.gains),
             typeof(step.control))
        )  # fmt: skip
        saturate_wrench_core.compile(
            (typeof(step.control.thrust_n), typeof(step.control.moment_nm), fleet, thrust, moment)
        )
        disturbance_core.compile((f8, typeof(vehicles.disturbance), typeof(step.disturbance)))
        fleet_step_core.compile(
            (f8, f8, state, typeof(scr.reference), typeof(vehicles.yaw), fleet,
             typeof(vehicles.gains), typeof(vehicles.disturbance), typeof(step))
        )  # fmt: skip
        return
    rigid_body_rk4_core.compile((state, thrust, moment, fleet, f8))
    # The intermediate arrays of a step (links, alpha, offsets, the delayed states heard) are
    # new contiguous float64 arrays.
    vector = typeof(np.zeros(1))
    _path_at.compile((typeof(coord.gamma), typeof(paths), types.int64, typeof(scr.path)))
    chain_rule_core.compile(
        (typeof(scr.path), typeof(coord.gamma_dot), vector, vector, vector, typeof(scr.reference))
    )
    flat_attitude_core.compile((typeof(np.zeros((1, 3))), vector, f8, typeof(scr.r_log)))
    links_core.compile(
        (typeof(net.schedule_times), typeof(net.schedule_adjacency), f8, f8,
         typeof(net.loss_masks), f8, typeof(scr.positions), typeof(net.links))
    )  # fmt: skip
    alpha_term_core.compile((typeof(scr.xdot_d), typeof(scr.e_x), f8))
    offsets_core.compile((typeof(coord.offset_times), typeof(coord.offset_values), f8))
    coordination_acceleration_links_core.compile(
        (typeof(coord.gamma), typeof(coord.gamma_dot), vector, typeof(net.links), vector,
         vector, f8, f8, typeof(coord.leader_mask), f8)
    )  # fmt: skip
