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

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from following.controller import GeometricGains, geometric_control_kernel, pack_gains
from following.disturbances import InputDisturbance, disturbance_kernel, no_disturbance
from following.quadrotor import (
    FleetParams,
    QuadrotorState,
    rigid_body_rk4_kernel,
    saturate_wrench_kernel,
)

__all__ = ["FleetScratch", "TrackingLog", "fleet_step_kernel", "simulate_tracking"]


@dataclass(frozen=True)
class FleetScratch:
    """Preallocated outputs of :func:`fleet_step_kernel` for n vehicles (overwritten each step).

    thrust_cmd (n,), moment_cmd (n, 3): controller output; thrust (n,), moment (n, 3): the
    wrench applied (saturated, plus disturbance); x_pf (n, 9); r_d (n, 3, 3); omega_d (n, 3);
    e_omega (n, 3); disturbance (n, 4).
    """

    thrust_cmd: NDArray[np.float64]
    moment_cmd: NDArray[np.float64]
    thrust: NDArray[np.float64]
    moment: NDArray[np.float64]
    x_pf: NDArray[np.float64]
    r_d: NDArray[np.float64]
    omega_d: NDArray[np.float64]
    e_omega: NDArray[np.float64]
    disturbance: NDArray[np.float64]

    @staticmethod
    def empty(n: int) -> FleetScratch:
        return FleetScratch(
            thrust_cmd=np.zeros(n),
            moment_cmd=np.zeros((n, 3)),
            thrust=np.zeros(n),
            moment=np.zeros((n, 3)),
            x_pf=np.zeros((n, 9)),
            r_d=np.zeros((n, 3, 3)),
            omega_d=np.zeros((n, 3)),
            e_omega=np.zeros((n, 3)),
            disturbance=np.zeros((n, 4)),
        )

    def arrays(self) -> tuple[NDArray[np.float64], ...]:
        """In the order :func:`fleet_step_kernel` takes them."""
        return (
            self.thrust_cmd,
            self.moment_cmd,
            self.thrust,
            self.moment,
            self.x_pf,
            self.r_d,
            self.omega_d,
            self.e_omega,
            self.disturbance,
        )


@njit(cache=True)
def fleet_step_kernel(
    t,
    dt,
    state,
    reference,
    yaw,
    mass,
    inertia,
    inertia_inv,
    allocation,
    allocation_inv,
    rotor_min,
    rotor_max,
    gravity,
    gains,
    d_constant,
    d_amplitude,
    d_angular_frequency,
    d_phase,
    d_period,
    d_table,
    thrust_cmd,
    moment_cmd,
    thrust,
    moment,
    x_pf,
    r_d,
    omega_d,
    e_omega,
    disturbance,
):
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
    mass ... gravity
        Arrays of :class:`following.quadrotor.FleetParams`.
    gains : ndarray (n, 4, 3)
        :func:`following.controller.pack_gains`.
    d_constant ... d_table
        :meth:`following.disturbances.InputDisturbance.kernel_arrays`.
    thrust_cmd ... disturbance
        :class:`FleetScratch` arrays, written: x_pf holds x_PF at t (before the step).
    """
    geometric_control_kernel(
        state, reference, yaw, mass, inertia, gravity, gains, thrust_cmd, moment_cmd, x_pf, r_d,
        omega_d, e_omega,
    )  # fmt: skip
    saturate_wrench_kernel(
        thrust_cmd, moment_cmd, allocation, allocation_inv, rotor_min, rotor_max, thrust, moment
    )
    disturbance_kernel(
        t, d_constant, d_amplitude, d_angular_frequency, d_phase, d_period, d_table, disturbance
    )
    n = state.shape[0]
    for i in range(n):
        thrust[i] += disturbance[i, 0]
        for c in range(3):
            moment[i, c] += disturbance[i, 1 + c]
    rigid_body_rk4_kernel(state, thrust, moment, mass, inertia, inertia_inv, gravity, dt)


@njit(cache=True)
def _tracking_loop(
    state,
    reference,
    yaw,
    t0,
    dt,
    mass,
    inertia,
    inertia_inv,
    allocation,
    allocation_inv,
    rotor_min,
    rotor_max,
    gravity,
    gains,
    d_constant,
    d_amplitude,
    d_angular_frequency,
    d_phase,
    d_period,
    d_table,
    thrust_cmd,
    moment_cmd,
    thrust,
    moment,
    x_pf,
    r_d,
    omega_d,
    e_omega,
    disturbance,
    log_state,
    log_thrust,
    log_moment,
    log_x_pf,
):
    steps = reference.shape[0] - 1
    n = state.shape[0]
    for k in range(steps + 1):
        for i in range(n):
            for c in range(18):
                log_state[k, i, c] = state[i, c]
        if k == steps:
            # Last sample: outputs only, nothing to integrate.
            geometric_control_kernel(
                state, reference[k], yaw[k], mass, inertia, gravity, gains, thrust_cmd,
                moment_cmd, x_pf, r_d, omega_d, e_omega,
            )  # fmt: skip
            saturate_wrench_kernel(
                thrust_cmd, moment_cmd, allocation, allocation_inv, rotor_min, rotor_max,
                thrust, moment,
            )  # fmt: skip
        else:
            fleet_step_kernel(
                t0 + k * dt, dt, state, reference[k], yaw[k], mass, inertia, inertia_inv,
                allocation, allocation_inv, rotor_min, rotor_max, gravity, gains, d_constant,
                d_amplitude, d_angular_frequency, d_phase, d_period, d_table, thrust_cmd,
                moment_cmd, thrust, moment, x_pf, r_d, omega_d, e_omega, disturbance,
            )  # fmt: skip
        for i in range(n):
            log_thrust[k, i] = thrust[i]
            for c in range(3):
                log_moment[k, i, c] = moment[i, c]
            for c in range(9):
                log_x_pf[k, i, c] = x_pf[i, c]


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
    state = initial.packed()
    scratch = FleetScratch.empty(n)
    log_state = np.empty((samples, n, 18))
    log_thrust = np.empty((samples, n))
    log_moment = np.empty((samples, n, 3))
    log_x_pf = np.empty((samples, n, 9))
    _tracking_loop(
        state, ref, yaw_arr, float(t0_s), float(dt_s), fleet.mass_kg, fleet.inertia,
        fleet.inertia_inv, fleet.allocation, fleet.allocation_inv, fleet.rotor_min_n,
        fleet.rotor_max_n, fleet.gravity_mps2, pack_gains(gains, n), *dist.kernel_arrays(),
        *scratch.arrays(), log_state, log_thrust, log_moment, log_x_pf,
    )  # fmt: skip
    return TrackingLog(
        t=t0_s + dt_s * np.arange(samples),
        x=log_state[:, :, 0:3],
        v=log_state[:, :, 3:6],
        R=log_state[:, :, 6:15].reshape(samples, n, 3, 3),
        Omega=log_state[:, :, 15:18],
        thrust_n=log_thrust,
        moment_nm=log_moment,
        x_pf=log_x_pf,
    )
