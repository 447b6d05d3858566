r"""One fixed step of the fleet (controller, saturation, disturbance, RK4), and a tracking run.

A step at time t of length h, for every vehicle: the geometric controller computes (f, M) from
the state and the reference at t; the rotors saturate it; the disturbance d(t) is added; the
rigid body is integrated by RK4 with that wrench held over [t, t + h] (zero-order hold, as a
digital autopilot running at 1/h).

:func:`fleet_step_kernel` is the building block of the mission's closed loop;
:func:`simulate_tracking` runs it along a reference sampled at every step, for path following on
its own (Problem 2) and for the tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.following import _so3 as so3
from fleetsync.following.controller import (
    ControlOutput,
    GeometricGains,
    geometric_control_core,
    pack_gains,
)
from fleetsync.following.disturbances import InputDisturbance, disturbance_core, no_disturbance
from fleetsync.following.quadrotor import (
    FleetParams,
    QuadrotorState,
    rigid_body_rk4_core,
    saturate_wrench_core,
)

__all__ = [
    "FleetScratch",
    "TrackingLog",
    "fleet_step_core",
    "fleet_step_kernel",
    "simulate_tracking",
]


class FleetScratch(NamedTuple):
    """Preallocated outputs of :func:`fleet_step_kernel` for n vehicles (overwritten each step).

    Attributes
    ----------
    control : ControlOutput
        The controller's output: commanded wrench, x_PF (11) at the start of the step, R_c,
        Omega_c, e_Omega.
    thrust_n : ndarray (n,)
        Total thrust applied over the step: saturated, plus the disturbance (N).
    moment_nm : ndarray (n, 3)
        Body moment applied over the step, likewise (N m).
    disturbance : ndarray (n, 4)
        d(t) of :mod:`fleetsync.following.disturbances`.
    """

    control: ControlOutput
    thrust_n: NDArray[np.float64]
    moment_nm: NDArray[np.float64]
    disturbance: NDArray[np.float64]

    @staticmethod
    def empty(n: int) -> FleetScratch:
        """Zeroed buffers for n vehicles."""
        return FleetScratch(ControlOutput.empty(n), np.zeros(n), np.zeros((n, 3)), np.zeros((n, 4)))


@njit(cache=True)
def fleet_step_kernel(t, dt, state, reference, yaw, fleet, gains, disturbance, scratch):
    """Control, saturate, disturb and integrate every vehicle over [t, t + dt], in place.

    Parameters
    ----------
    t, dt : float
        Time at the start of the step and step length (s).
    state : ndarray (n, 18)
        Packed states at t, overwritten with those at t + dt.
    reference : ndarray (n, 5, 3)
        x_d and four time derivatives at t.
    yaw : ndarray (n, 3)
        psi_d and two derivatives at t.
    fleet : FleetArrays
        :meth:`fleetsync.following.quadrotor.FleetParams.kernel_arrays`.
    gains : ndarray (n, 4, 3)
        :func:`fleetsync.following.controller.pack_gains`.
    disturbance : DisturbanceArrays
        :meth:`fleetsync.following.disturbances.InputDisturbance.kernel_arrays`.
    scratch : FleetScratch
        Written; ``scratch.control.x_pf`` holds x_PF at t (before the step).
    """
    fleet_step_core(t, dt, state, reference, yaw, fleet, gains, disturbance, scratch)


@njit(**so3.INTERNAL)
def fleet_step_core(t, dt, state, reference, yaw, fleet, gains, disturbance, scratch):
    """:func:`fleet_step_kernel` for compiled callers (no Python wrapper compiled)."""
    control = scratch.control
    thrust = scratch.thrust_n
    moment = scratch.moment_nm
    geometric_control_core(state, reference, yaw, fleet, gains, control)
    saturate_wrench_core(control.thrust_n, control.moment_nm, fleet, thrust, moment)
    disturbance_core(t, disturbance, scratch.disturbance)
    n = state.shape[0]
    for i in range(n):
        thrust[i] += scratch.disturbance[i, 0]
        for c in range(3):
            moment[i, c] += scratch.disturbance[i, 1 + c]
    rigid_body_rk4_core(state, thrust, moment, fleet, dt)


class _TrackingBuffers(NamedTuple):
    """Per-sample logs of :func:`_tracking_loop`: packed state, applied wrench, x_PF."""

    state: NDArray[np.float64]
    thrust: NDArray[np.float64]
    moment: NDArray[np.float64]
    x_pf: NDArray[np.float64]


@njit(cache=True)
def _tracking_loop(t0, dt, state, reference, yaw, fleet, gains, disturbance, scratch, log):
    steps = reference.shape[0] - 1
    n = state.shape[0]
    control = scratch.control
    for k in range(steps + 1):
        for i in range(n):
            for c in range(18):
                log.state[k, i, c] = state[i, c]
        if k == steps:
            # Last sample: outputs only, nothing to integrate.
            geometric_control_core(state, reference[k], yaw[k], fleet, gains, control)
            saturate_wrench_core(
                control.thrust_n, control.moment_nm, fleet, scratch.thrust_n, scratch.moment_nm
            )
        else:
            fleet_step_core(
                t0 + k * dt, dt, state, reference[k], yaw[k], fleet, gains, disturbance, scratch
            )
        for i in range(n):
            log.thrust[k, i] = scratch.thrust_n[i]
            for c in range(3):
                log.moment[k, i, c] = scratch.moment_nm[i, c]
            for c in range(9):
                log.x_pf[k, i, c] = control.x_pf[i, c]


@dataclass(frozen=True)
class TrackingLog:
    """Samples of a tracking run at every step (K + 1 samples).

    t (K+1,) s; x, v, Omega (K+1, n, 3); R (K+1, n, 3, 3); thrust_n (K+1, n) and moment_nm
    (K+1, n, 3): wrench applied over the step that starts at t (saturated, with disturbance;
    the last sample has no disturbance); x_pf (K+1, n, 9) = [e_x, e_v, e_R] (11) at t.
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    v: NDArray[np.float64]
    R: NDArray[np.float64]
    Omega: NDArray[np.float64]
    thrust_n: NDArray[np.float64]
    moment_nm: NDArray[np.float64]
    x_pf: NDArray[np.float64]


def simulate_tracking(
    initial: QuadrotorState,
    fleet: FleetParams,
    gains: GeometricGains | Sequence[GeometricGains],
    reference: ArrayLike,
    yaw: ArrayLike,
    dt_s: float,
    *,
    disturbance: InputDisturbance | None = None,
    t0_s: float = 0.0,
) -> TrackingLog:
    """Fly a fleet along references sampled at every step (path following alone, Problem 2).

    Parameters
    ----------
    initial : QuadrotorState
        State at t0_s.
    fleet : FleetParams
    gains : GeometricGains or one per vehicle
    reference : array_like (K+1, n, 5, 3)
        x_d and four time derivatives at t0 + k dt_s, k = 0..K.
    yaw : array_like (K+1, n, 3)
        psi_d and two derivatives at the same instants (rad, rad/s, rad/s^2).
    dt_s : float
        Fixed step (s); RK4 with the wrench held over each step.
    disturbance : InputDisturbance, optional
        Input disturbance d(t) (default none).
    t0_s : float
        Time of the first sample (s), enters d(t).
    """
    n = initial.n
    ref = np.ascontiguousarray(reference, dtype=float)
    yaw_arr = np.ascontiguousarray(yaw, dtype=float)
    if ref.ndim != 4 or ref.shape[1:] != (n, 5, 3) or ref.shape[0] < 1:
        raise ValueError(f"reference must have shape (K+1, {n}, 5, 3), got {ref.shape}")
    if yaw_arr.shape != (ref.shape[0], n, 3):
        raise ValueError(f"yaw must have shape ({ref.shape[0]}, {n}, 3), got {yaw_arr.shape}")
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    if fleet.n != n:
        raise ValueError(f"fleet has {fleet.n} vehicles, initial state has {n}")
    dist = no_disturbance(n) if disturbance is None else disturbance
    if dist.n != n:
        raise ValueError(f"disturbance is for {dist.n} vehicles, not {n}")
    samples = ref.shape[0]
    log = _TrackingBuffers(
        np.empty((samples, n, 18)),
        np.empty((samples, n)),
        np.empty((samples, n, 3)),
        np.empty((samples, n, 9)),
    )
    _tracking_loop(
        float(t0_s),
        float(dt_s),
        initial.packed(),
        ref,
        yaw_arr,
        fleet.kernel_arrays(),
        pack_gains(gains, n),
        dist.kernel_arrays(),
        FleetScratch.empty(n),
        log,
    )
    return TrackingLog(
        t=np.asarray(t0_s + dt_s * np.arange(samples), dtype=np.float64),
        x=log.state[:, :, 0:3],
        v=log.state[:, :, 3:6],
        R=log.state[:, :, 6:15].reshape(samples, n, 3, 3),
        Omega=log.state[:, :, 15:18],
        thrust_n=log.thrust,
        moment_nm=log.moment,
        x_pf=log.x_pf,
    )
