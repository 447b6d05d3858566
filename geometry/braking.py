r"""What a vehicle's reference does after its path ends: a stop with continuous acceleration.

A planned path x_d,i(gamma) ends at t_i* with the goal velocity v_0 = x_d'(t*) and acceleration
a_0 = x_d''(t*) (gamma-derivatives; the commanded motion is x_d' gamma_dot and x_d'' gamma_dot^2 +
x_d' gamma_ddot, (13)). Holding the goal from there on would step the commanded velocity from
v_0 to 0 and flip a real vehicle (issue 14). Instead the reference goes on for sigma = gamma - t*
in [0, T] along the quintic with Bezier control points

.. math::
    b_0 = x^*, \quad b_1 = x^* + \tfrac{T}{5} v_0, \quad
    b_2 = b_3 = b_4 = b_5 = x^* + \tfrac{2T}{5} v_0 + \tfrac{T^2}{20} a_0,

which matches position, velocity and acceleration of the path at sigma = 0 and has zero
velocity, acceleration and jerk at sigma = T; after that the reference holds b_5 at rest. With
s = sigma / T its velocity and acceleration are

.. math::
    x'(s) = (1 - s)^3 \bigl(v_0 + (a_0 T + 3 v_0) s\bigr), \qquad
    x''(s) = (1 - s)^2 (1 - 4 s)\, a_0 - 12 s (1 - s)^2 \frac{v_0}{T},

so, since |(1 - s)^2 (1 - 4 s)| <= 1 and 12 s (1 - s)^2 <= 16/9 on [0, 1],

.. math::
    \|x''\| \le \|a_0\| + \frac{16}{9} \frac{\|v_0\|}{T}.

:func:`braking_duration` picks the shortest T for which this bound is at most
max(A, ||a_0|| + A/2), A the braking limit (the mission passes a_d,max of (1b), the planning
limit); that is A itself for a vehicle that arrives with ||a_0|| <= A/2, as a cruising one
does. The vehicle stops (2 T/5) ||v_0|| + (T^2/20) ||a_0|| past its goal, along its arrival
direction. Where the goal velocity and acceleration are both zero nothing is appended: the path
ends at rest by construction. Every braking segment lasts at least :data:`MIN_BRAKING_S`.

The quintic matches the path's jerk only where it is zero: its own jerk at sigma = 0 is
j_b = -(6 a_0 + 12 v_0 / T) / T, so the commanded jerk steps at arrival. The geometric
controller follows the jerk through the desired angular velocity (Omega_d ~ j / g), so the
step is an angular-velocity step that its gain turns into a moment impulse; a slow vehicle
braking in the shortest T spikes it most (1 m/s in 0.5 s: |j_b| = 48 m/s^3, one rotor
commanded to -0.8 N on a 1.5 kg quadrotor). T is therefore also long enough that
||j_b|| <= J = :data:`BRAKING_JERK_STEP_MPS3`:

.. math::
    J T^2 - 6 \|a_0\| T - 12 \|v_0\| \ge 0 \iff
    T \ge \frac{6 \|a_0\| + \sqrt{36 \|a_0\|^2 + 48 J \|v_0\|}}{2 J},

(the triangle inequality on 6 a_0 + 12 v_0 / T), which a fast vehicle's acceleration bound
already exceeds (10 m/s at A = 5 m/s^2: T = 3.6 s, |j_b| = 9.5 m/s^3).


The stop as a linear map of the path (Problem 1's stop rows): with the ratio k = T / t* held
fixed, v_0 = N (P_N - P_{N-1}) / t* and a_0 = N (N - 1) (P_N - 2 P_{N-1} + P_{N-2}) / t*^2
for a degree-N path with control points P, so

.. math::
    b_1 = P_N + \tfrac{k}{5} N (P_N - P_{N-1}), \quad
    b_2 = \dots = b_5 = P_N + \tfrac{2k}{5} N (P_N - P_{N-1})
        + \tfrac{k^2}{20} N (N - 1) (P_N - 2 P_{N-1} + P_{N-2}),

whatever t* is: :func:`stop_matrix` is that (6, N+1) matrix, and the planner constrains the
stop's control points through it exactly as it constrains a piece of the path.

A lower bound on any stop (:func:`shortest_stop_m`): the quintic's acceleration stays at most
A_eff = max(A, ||a_0|| + A/2) <= 3 A / 2 when ||a_0|| <= A, so the velocity component along
the arrival direction, v at sigma = 0 and 0 at sigma = T, falls at most A_eff per second and
the vehicle travels at least v^2 / (2 A_eff) = v^2 / (3 A) along that direction before it
stops, whatever T is.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from fleetsync.geometry.bernstein import elevate
from fleetsync.geometry.trajectory import Trajectory

__all__ = [
    "BRAKING_JERK_STEP_MPS3",
    "MIN_BRAKING_S",
    "braking_duration",
    "shortest_stop_m",
    "stop_matrix",
    "with_braking",
]

MIN_BRAKING_S = 0.5
"""Shortest braking segment (s)."""

BRAKING_JERK_STEP_MPS3 = 10.0
"""Largest jerk of the braking segment at its start, m/s^3 (about a 1 rad/s step of the
desired angular velocity, j / g)."""

_BRAKING_DEGREE = 5


def braking_duration(v0: NDArray[np.float64], a0: NDArray[np.float64], limit_mps2: float) -> float:
    """T (s) of the stop from velocity v0 (m/s) and acceleration a0 (m/s^2); 0 if at rest.

    The shortest T >= MIN_BRAKING_S with ||a_0|| + (16/9) ||v_0|| / T <= max(A, ||a_0|| + A/2)
    and a jerk at the start of at most BRAKING_JERK_STEP_MPS3 (module docstring),
    A = ``limit_mps2`` > 0.
    """
    if not (math.isfinite(limit_mps2) and limit_mps2 > 0):
        raise ValueError(f"limit_mps2 must be > 0, got {limit_mps2}")
    speed = float(np.linalg.norm(v0))
    accel = float(np.linalg.norm(a0))
    if speed == 0.0 and accel == 0.0:
        return 0.0
    headroom = max(limit_mps2 - accel, 0.5 * limit_mps2)
    jerk = BRAKING_JERK_STEP_MPS3
    smooth = (6.0 * accel + math.sqrt(36.0 * accel**2 + 48.0 * jerk * speed)) / (2.0 * jerk)
    return max(16.0 / 9.0 * speed / headroom, smooth, MIN_BRAKING_S)


def with_braking(trajectory: Trajectory, limit_mps2: float) -> Trajectory:
    """The trajectory with the braking piece of the module docstring appended after t*.

    Parameters
    ----------
    trajectory : Trajectory
        x_d,i(gamma) on [0, t*].
    limit_mps2 : float
        Braking limit A (m/s^2) of :func:`braking_duration`.

    Returns
    -------
    Trajectory
        The same pieces (degree-elevated to at least 5, which is exact) and one more on
        [t*, t* + T]; the trajectory itself when it ends at rest (T = 0).
    """
    t_end = trajectory.duration
    x_end = trajectory.evaluate(t_end)
    v0 = trajectory.evaluate(t_end, 1)
    a0 = trajectory.evaluate(t_end, 2)
    duration = braking_duration(v0, a0, limit_mps2)
    if duration == 0.0:
        return trajectory
    stop = x_end + 0.4 * duration * v0 + duration**2 / 20.0 * a0
    points = np.array([x_end, x_end + duration / 5.0 * v0, stop, stop, stop, stop])
    degree = max(trajectory.degree, _BRAKING_DEGREE)
    pieces = [elevate(p, degree - trajectory.degree) for p in trajectory.control_points]
    pieces.append(elevate(points, degree - _BRAKING_DEGREE))
    return Trajectory(np.append(trajectory.breaks, t_end + duration), np.stack(pieces))


def stop_matrix(degree: int, ratio: float) -> NDArray[np.float64]:
    r"""The (6, N+1) matrix S with b = S P: the stop's control points from the path's.

    Parameters
    ----------
    degree : int
        Degree N >= 2 of the path x_d(gamma) on [0, t*] (control points P, shape (N+1, 3)).
    ratio : float
        k = T / t* >= 0, the braking duration over the path's duration.

    Returns
    -------
    ndarray, shape (6, N+1)
        Rows b_0 = P_N, b_1 = P_N + (k/5) N (P_N - P_{N-1}), b_2..b_5 = P_N
        + (2k/5) N (P_N - P_{N-1}) + (k^2/20) N (N-1) (P_N - 2 P_{N-1} + P_{N-2}) (module
        docstring); for the path's own v_0 and a_0 and T = k t* this is the stop of
        :func:`with_braking`.
    """
    n = int(degree)
    if n < 2:
        raise ValueError(f"degree must be >= 2, got {degree}")
    k = float(ratio)
    if not (math.isfinite(k) and k >= 0.0):
        raise ValueError(f"ratio must be finite and >= 0, got {ratio}")
    end = np.zeros(n + 1)
    end[n] = 1.0
    slope = np.zeros(n + 1)
    slope[n], slope[n - 1] = n, -n
    curve = np.zeros(n + 1)
    curve[n], curve[n - 1], curve[n - 2] = n * (n - 1), -2.0 * n * (n - 1), n * (n - 1)
    stop = end + 0.4 * k * slope + k**2 / 20.0 * curve
    return np.stack([end, end + k / 5.0 * slope, stop, stop, stop, stop])


def shortest_stop_m(
    speed_mps: NDArray[np.float64], limit_mps2: NDArray[np.float64]
) -> NDArray[np.float64]:
    r"""A lower bound on the distance (m) any stop travels along its arrival direction.

    :math:`v^2 / (3 A)` for an arrival speed v (m/s) and braking limit A (m/s^2): the stop's
    acceleration stays at most 3 A / 2 when the arrival acceleration is at most A (module
    docstring).
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    a = np.asarray(limit_mps2, dtype=np.float64)
    return v**2 / (3.0 * a)
