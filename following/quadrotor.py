r"""Rigid-body quadrotor on SE(3), z up, with rotor-level saturation; numba kernels over a fleet.

Equations of motion of vehicle i (inertial frame z up, body frame b1 nose, b2 left, b3 up):

.. math::
    \dot x = v, \qquad m \dot v = f R e_3 - m g e_3, \qquad
    \dot R = R \hat\Omega, \qquad J \dot\Omega = M - \Omega \times J \Omega

with f the total thrust (N) along b3 and M the body moment (N m). The four rotor thrusts
u = (u_1..u_4) (N) give the wrench through the allocation matrix B, [f; M] = B u; rotor j sits at
arm length l and angle theta_j in the b1-b2 plane and spins with sign sigma_j, so its column is
[1, l sin theta_j, -l cos theta_j, sigma_j c_tau] with c_tau the yaw-moment coefficient (m).
Saturation clips every rotor to [u_min, u_max] and maps back through B.

State layout used by every kernel: one row of 18 floats per vehicle,
``[x (3), v (3), R row-major (9), Omega (3)]`` (:data:`STATE_SIZE`); :class:`QuadrotorState`
packs and unpacks it. Integration is fixed-step RK4 with the wrench held over the step (a digital
controller), then one Newton-Schulz step returns R to SO(3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from fleetsync.following import _so3 as so3

__all__ = [
    "STATE_SIZE",
    "FleetArrays",
    "FleetParams",
    "QuadrotorParams",
    "QuadrotorState",
    "crazyflie",
    "quadrotor_1p5kg",
    "rigid_body_derivative",
    "rigid_body_rk4_core",
    "rigid_body_rk4_kernel",
    "saturate_wrench_core",
    "saturate_wrench_kernel",
]

STATE_SIZE = 18
"""Floats per vehicle in the packed state: x, v, R (row-major), Omega."""


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of one quadrotor (SI units).

    Attributes
    ----------
    mass_kg : float
        Mass m (kg).
    inertia_kgm2 : ndarray, shape (3, 3)
        Inertia J about the centre of mass in the body frame (kg m^2), symmetric positive definite.
    arm_length_m : float
        Distance l from the centre of mass to each rotor axis (m).
    rotor_thrust_min_n, rotor_thrust_max_n : float
        Thrust limits of one rotor (N).
    yaw_moment_coefficient_m : float
        c_tau: reaction moment about b3 per newton of rotor thrust (m).
    configuration : {"x", "+"}
        Rotor layout: "x" has rotors at 45, 135, 225, 315 deg from the nose, "+" at 0, 90, 180,
        270 deg. Rotor 1 spins so that its reaction moment is +c_tau u_1 about b3, the signs then
        alternate.
    gravity_mps2 : float
        Gravitational acceleration g (m/s^2); 0 gives free flight (used by physics tests).
    name : str
        Label for reports.
    """

    mass_kg: float
    inertia_kgm2: NDArray[np.float64]
    arm_length_m: float
    rotor_thrust_min_n: float
    rotor_thrust_max_n: float
    yaw_moment_coefficient_m: float
    configuration: Literal["x", "+"] = "x"
    gravity_mps2: float = 9.81
    name: str = "quadrotor"

    def __post_init__(self) -> None:
        inertia = np.array(self.inertia_kgm2, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3):
            raise ValueError(f"inertia_kgm2 must be (3, 3) or (3,), got shape {inertia.shape}")
        if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * np.abs(inertia).max()):
            raise ValueError("inertia_kgm2 must be symmetric")
        if np.linalg.eigvalsh(inertia).min() <= 0:
            raise ValueError("inertia_kgm2 must be positive definite")
        inertia.setflags(write=False)
        object.__setattr__(self, "inertia_kgm2", inertia)
        if not self.mass_kg > 0:
            raise ValueError(f"mass_kg must be > 0, got {self.mass_kg}")
        if not self.arm_length_m > 0:
            raise ValueError(f"arm_length_m must be > 0, got {self.arm_length_m}")
        if not 0 <= self.rotor_thrust_min_n < self.rotor_thrust_max_n:
            raise ValueError(
                "rotor thrust limits must satisfy 0 <= rotor_thrust_min_n < rotor_thrust_max_n, "
                f"got {self.rotor_thrust_min_n}, {self.rotor_thrust_max_n}"
            )
        if not self.yaw_moment_coefficient_m > 0:
            raise ValueError(
                f"yaw_moment_coefficient_m must be > 0, got {self.yaw_moment_coefficient_m}"
            )
        if self.configuration not in ("x", "+"):
            raise ValueError(f"configuration must be 'x' or '+', got {self.configuration!r}")
        if not self.gravity_mps2 >= 0:
            raise ValueError(f"gravity_mps2 must be >= 0, got {self.gravity_mps2}")
        if 4 * self.rotor_thrust_max_n <= self.mass_kg * self.gravity_mps2:
            raise ValueError("rotor_thrust_max_n is too small to hover (4 u_max <= m g)")

    @property
    def hover_thrust_n(self) -> float:
        """Total thrust m g that holds the vehicle level at rest (N)."""
        return self.mass_kg * self.gravity_mps2

    def allocation_matrix(self) -> NDArray[np.float64]:
        """B (4, 4) with [f, M_1, M_2, M_3] = B u for rotor thrusts u (N)."""
        first = math.pi / 4 if self.configuration == "x" else 0.0
        theta = first + np.arange(4) * math.pi / 2
        sigma = np.array([1.0, -1.0, 1.0, -1.0])
        lever = self.arm_length_m
        return np.vstack(
            [
                np.ones(4),
                lever * np.sin(theta),
                -lever * np.cos(theta),
                sigma * self.yaw_moment_coefficient_m,
            ]
        )


def quadrotor_1p5kg() -> QuadrotorParams:
    """A 1.5 kg-class quadrotor (450 mm X frame) for swap8's speeds.

    swap8 asks for up to about 10 m/s and 5 m/s^2 (57 m in 8.8 s): that needs a tilt of about
    27 deg and 1.1 m g of thrust. Thrust-to-weight 2.5 (9.2 N per rotor) leaves margin for the
    attitude loop and disturbances.
    """
    return QuadrotorParams(
        mass_kg=1.5,
        inertia_kgm2=np.diag([0.025, 0.025, 0.043]),
        arm_length_m=0.225,
        rotor_thrust_min_n=0.0,
        rotor_thrust_max_n=2.5 * 1.5 * 9.81 / 4,
        yaw_moment_coefficient_m=0.0135,
        configuration="x",
        name="1.5kg-class",
    )


def crazyflie() -> QuadrotorParams:
    """A Crazyflie 2.x-class quadrotor (27 g, 92 mm), after Förster's identification.

    Inertia diag(1.395, 1.436, 2.173) 1e-5 kg m^2, arm 46 mm, c_tau = 0.006 m, about 0.15 N per
    rotor (thrust-to-weight 2.3).

    Returns
    -------
    QuadrotorParams

    Examples
    --------
    >>> cf = crazyflie()
    >>> round(4 * cf.rotor_thrust_max_n / (cf.mass_kg * 9.81), 2)  # thrust-to-weight
    2.27
    """
    return QuadrotorParams(
        mass_kg=0.027,
        inertia_kgm2=np.diag([1.395e-5, 1.436e-5, 2.173e-5]),
        arm_length_m=0.046,
        rotor_thrust_min_n=0.0,
        rotor_thrust_max_n=0.15,
        yaw_moment_coefficient_m=0.005964552,
        configuration="x",
        name="crazyflie-class",
    )


def _frozen(a: ArrayLike) -> NDArray[np.float64]:
    out = np.ascontiguousarray(a, dtype=float)
    out.setflags(write=False)
    return out


class FleetArrays(NamedTuple):
    """Per-vehicle parameters as the kernels take them (:meth:`FleetParams.kernel_arrays`).

    A NamedTuple so that numba passes the group as one argument with named fields.
    mass (n,) kg; inertia, inertia_inv (n, 3, 3) kg m^2 and its inverse; allocation,
    allocation_inv (n, 4, 4) B and B^-1; rotor_min, rotor_max (n,) N; gravity g (m/s^2).
    """

    mass: NDArray[np.float64]
    inertia: NDArray[np.float64]
    inertia_inv: NDArray[np.float64]
    allocation: NDArray[np.float64]
    allocation_inv: NDArray[np.float64]
    rotor_min: NDArray[np.float64]
    rotor_max: NDArray[np.float64]
    gravity: float


@dataclass(frozen=True)
class FleetParams:
    """Per-vehicle parameter arrays for the kernels (one row per vehicle).

    Attributes
    ----------
    mass_kg : ndarray (n,)
    inertia : ndarray (n, 3, 3)
    inertia_inv : ndarray (n, 3, 3)
    allocation : ndarray (n, 4, 4)
        B of :meth:`QuadrotorParams.allocation_matrix`.
    allocation_inv : ndarray (n, 4, 4)
    rotor_min_n, rotor_max_n : ndarray (n,)
    gravity_mps2 : float
        Shared by the fleet.
    """

    mass_kg: NDArray[np.float64]
    inertia: NDArray[np.float64]
    inertia_inv: NDArray[np.float64]
    allocation: NDArray[np.float64]
    allocation_inv: NDArray[np.float64]
    rotor_min_n: NDArray[np.float64]
    rotor_max_n: NDArray[np.float64]
    gravity_mps2: float
    vehicles: tuple[QuadrotorParams, ...] = field(default=(), repr=False)

    @property
    def n(self) -> int:
        return int(self.mass_kg.shape[0])

    def kernel_arrays(self) -> FleetArrays:
        """The arrays the kernels take, as one :class:`FleetArrays`."""
        return FleetArrays(
            self.mass_kg,
            self.inertia,
            self.inertia_inv,
            self.allocation,
            self.allocation_inv,
            self.rotor_min_n,
            self.rotor_max_n,
            float(self.gravity_mps2),
        )

    @staticmethod
    def from_params(params: QuadrotorParams | Sequence[QuadrotorParams], n: int) -> FleetParams:
        """Stack one parameter set for all n vehicles, or one per vehicle.

        Parameters
        ----------
        params : QuadrotorParams or sequence of n of them
        n : int
            Number of vehicles, >= 1.
        """
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        if isinstance(params, QuadrotorParams):
            vehicles = (params,) * n
        else:
            vehicles = tuple(params)
            if len(vehicles) != n:
                raise ValueError(f"params must hold {n} QuadrotorParams, got {len(vehicles)}")
            if not all(isinstance(p, QuadrotorParams) for p in vehicles):
                raise ValueError("params must be QuadrotorParams")
        gravity = {p.gravity_mps2 for p in vehicles}
        if len(gravity) != 1:
            raise ValueError(f"params must share one gravity_mps2, got {sorted(gravity)}")
        inertia = np.stack([p.inertia_kgm2 for p in vehicles])
        allocation = np.stack([p.allocation_matrix() for p in vehicles])
        return FleetParams(
            mass_kg=_frozen([p.mass_kg for p in vehicles]),
            inertia=_frozen(inertia),
            inertia_inv=_frozen(np.linalg.inv(inertia)),
            allocation=_frozen(allocation),
            allocation_inv=_frozen(np.linalg.inv(allocation)),
            rotor_min_n=_frozen([p.rotor_thrust_min_n for p in vehicles]),
            rotor_max_n=_frozen([p.rotor_thrust_max_n for p in vehicles]),
            gravity_mps2=float(gravity.pop()),
            vehicles=vehicles,
        )


@dataclass(frozen=True)
class QuadrotorState:
    """Fleet state: position x (n, 3) m, velocity v (n, 3) m/s, attitude R (n, 3, 3) body to
    inertial, body rates Omega (n, 3) rad/s."""

    x: NDArray[np.float64]
    v: NDArray[np.float64]
    R: NDArray[np.float64]
    Omega: NDArray[np.float64]

    def __post_init__(self) -> None:
        x = np.array(self.x, dtype=float)
        n = x.shape[0] if x.ndim == 2 else -1
        shapes = {"x": (n, 3), "v": (n, 3), "R": (n, 3, 3), "Omega": (n, 3)}
        for name, shape in shapes.items():
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != shape or n < 1:
                raise ValueError(f"{name} must have shape {shape} (n >= 1), got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def packed(self) -> NDArray[np.float64]:
        """The (n, 18) kernel layout [x, v, R row-major, Omega] (a new, writable array)."""
        return np.ascontiguousarray(
            np.hstack([self.x, self.v, self.R.reshape(-1, 9), self.Omega]), dtype=float
        )

    @staticmethod
    def from_packed(state: ArrayLike) -> QuadrotorState:
        s = np.asarray(state, dtype=float)
        if s.ndim != 2 or s.shape[1] != STATE_SIZE:
            raise ValueError(f"state must have shape (n, {STATE_SIZE}), got {s.shape}")
        return QuadrotorState(
            x=s[:, 0:3], v=s[:, 3:6], R=s[:, 6:15].reshape(-1, 3, 3), Omega=s[:, 15:18]
        )

    @staticmethod
    def hover(positions: ArrayLike, yaw_rad: ArrayLike | float = 0.0) -> QuadrotorState:
        """Vehicles at rest, level, at ``positions`` (n, 3) with heading ``yaw_rad`` (n,)."""
        x = np.atleast_2d(np.asarray(positions, dtype=float))
        if x.ndim != 2 or x.shape[1] != 3:
            raise ValueError(f"positions must have shape (n, 3), got {x.shape}")
        n = x.shape[0]
        yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), (n,))
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.zeros((n, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
        return QuadrotorState(x=x, v=np.zeros((n, 3)), R=R, Omega=np.zeros((n, 3)))


@njit(**so3.INTERNAL)
def rigid_body_derivative(s, wrench, body):
    """Right-hand side of the equations of motion for one vehicle, on tuples.

    Parameters
    ----------
    s : tuple (x, v, R, Omega)
        3-tuples x (m), v (m/s), Omega (rad/s) and the row-major 9-tuple R.
    wrench : tuple (f, M)
        Total thrust f (N) and body moment M, a 3-tuple (N m).
    body : tuple (m, J, J^-1, g)
        Mass (kg), row-major 9-tuples J and J^-1 (kg m^2), gravity (m/s^2).

    Returns
    -------
    tuple (xdot, vdot, Rdot, Omegadot)
        In the layout of ``s``.
    """
    _, v, r, w = s
    thrust, moment = wrench
    mass, jm, jinv, gravity = body
    b3 = so3.third_column(r)
    acc = so3.axpy((0.0, 0.0, -gravity), thrust / mass, b3)
    jw = so3.matvec(jm, w)
    wdot = so3.matvec(jinv, so3.sub(moment, so3.cross(w, jw)))
    return v, acc, so3.r_hat(r, w), wdot


@njit(**so3.INTERNAL)
def _load9(a, i):
    return (
        a[i, 0, 0],
        a[i, 0, 1],
        a[i, 0, 2],
        a[i, 1, 0],
        a[i, 1, 1],
        a[i, 1, 2],
        a[i, 2, 0],
        a[i, 2, 1],
        a[i, 2, 2],
    )


@njit(**so3.INTERNAL)
def _axpy9(a, s, b):
    return (
        a[0] + s * b[0],
        a[1] + s * b[1],
        a[2] + s * b[2],
        a[3] + s * b[3],
        a[4] + s * b[4],
        a[5] + s * b[5],
        a[6] + s * b[6],
        a[7] + s * b[7],
        a[8] + s * b[8],
    )


@njit(**so3.INTERNAL)
def _state_axpy(s, h, k):
    """s + h k for a state tuple (x, v, R, Omega) and its derivative."""
    return (
        so3.axpy(s[0], h, k[0]),
        so3.axpy(s[1], h, k[1]),
        _axpy9(s[2], h, k[2]),
        so3.axpy(s[3], h, k[3]),
    )


@njit(**so3.INTERNAL)
def _rk4_sum3(a, h, k1, k2, k3, k4):
    s = h / 6.0
    return (
        a[0] + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        a[1] + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        a[2] + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
    )


@njit(**so3.INTERNAL)
def _rk4_sum9(a, h, k1, k2, k3, k4):
    s = h / 6.0
    return (
        a[0] + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        a[1] + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        a[2] + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
        a[3] + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        a[4] + s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        a[5] + s * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        a[6] + s * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
        a[7] + s * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
        a[8] + s * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
    )


@njit(cache=True)
def rigid_body_rk4_kernel(state, thrust, moment, fleet, dt):
    """Advance every vehicle by one RK4 step of length dt (s), in place.

    Parameters
    ----------
    state : ndarray (n, 18)
        Packed states, overwritten with the states at t + dt.
    thrust : ndarray (n,)
        Total thrust f (N) applied over the step.
    moment : ndarray (n, 3)
        Body moment M (N m) applied over the step.
    fleet : FleetArrays
        :meth:`FleetParams.kernel_arrays` (mass, inertia and its inverse, gravity are read).
    dt : float
        Step (s).
    """
    rigid_body_rk4_core(state, thrust, moment, fleet, dt)


@njit(**so3.INTERNAL)
def rigid_body_rk4_core(state, thrust, moment, fleet, dt):
    """:func:`rigid_body_rk4_kernel` for compiled callers (no Python wrapper compiled)."""
    n = state.shape[0]
    if state.shape[1] != 18 or thrust.shape[0] != n or moment.shape[0] != n:
        raise ValueError("rigid_body_rk4_kernel: state must be (n, 18), thrust (n,), moment (n, 3)")
    h = dt
    for i in range(n):
        s = state[i]
        x = (s[0], s[1], s[2])
        v = (s[3], s[4], s[5])
        r = (s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13], s[14])
        w = (s[15], s[16], s[17])
        y = (x, v, r, w)
        wrench = (thrust[i], (moment[i, 0], moment[i, 1], moment[i, 2]))
        body = (
            fleet.mass[i],
            _load9(fleet.inertia, i),
            _load9(fleet.inertia_inv, i),
            fleet.gravity,
        )
        k1 = rigid_body_derivative(y, wrench, body)
        k2 = rigid_body_derivative(_state_axpy(y, 0.5 * h, k1), wrench, body)
        k3 = rigid_body_derivative(_state_axpy(y, 0.5 * h, k2), wrench, body)
        k4 = rigid_body_derivative(_state_axpy(y, h, k3), wrench, body)
        xn = _rk4_sum3(x, h, k1[0], k2[0], k3[0], k4[0])
        vn = _rk4_sum3(v, h, k1[1], k2[1], k3[1], k4[1])
        rn = so3.orthonormalise(_rk4_sum9(r, h, k1[2], k2[2], k3[2], k4[2]))
        wn = _rk4_sum3(w, h, k1[3], k2[3], k3[3], k4[3])
        for k in range(3):
            s[k] = xn[k]
            s[3 + k] = vn[k]
            s[15 + k] = wn[k]
        for k in range(9):
            s[6 + k] = rn[k]


@njit(cache=True)
def saturate_wrench_kernel(thrust, moment, fleet, thrust_out, moment_out):
    """Rotor-level saturation: u = B^-1 [f; M], clip each u_j to [u_min, u_max], [f; M] = B u.

    Parameters
    ----------
    thrust : ndarray (n,)
        Commanded total thrust (N).
    moment : ndarray (n, 3)
        Commanded body moment (N m).
    fleet : FleetArrays
        :meth:`FleetParams.kernel_arrays` (B, B^-1 and the rotor limits are read).
    thrust_out : ndarray (n,)
        Achieved total thrust (N), written.
    moment_out : ndarray (n, 3)
        Achieved moment (N m), written.
    """
    saturate_wrench_core(thrust, moment, fleet, thrust_out, moment_out)


@njit(**so3.INTERNAL)
def saturate_wrench_core(thrust, moment, fleet, thrust_out, moment_out):
    """:func:`saturate_wrench_kernel` for compiled callers (no Python wrapper compiled)."""
    allocation_inv = fleet.allocation_inv
    n = thrust.shape[0]
    for i in range(n):
        w0 = thrust[i]
        w1 = moment[i, 0]
        w2 = moment[i, 1]
        w3 = moment[i, 2]
        u0 = 0.0
        u1 = 0.0
        u2 = 0.0
        u3 = 0.0
        for j in range(4):
            u = (
                allocation_inv[i, j, 0] * w0
                + allocation_inv[i, j, 1] * w1
                + allocation_inv[i, j, 2] * w2
                + allocation_inv[i, j, 3] * w3
            )
            # min(max(u, u_min), u_max) without the builtins, which are two more compilations
            if u < fleet.rotor_min[i]:
                u = fleet.rotor_min[i]
            if u > fleet.rotor_max[i]:
                u = fleet.rotor_max[i]
            if j == 0:
                u0 = u
            elif j == 1:
                u1 = u
            elif j == 2:
                u2 = u
            else:
                u3 = u
        b = fleet.allocation
        thrust_out[i] = b[i, 0, 0] * u0 + b[i, 0, 1] * u1 + b[i, 0, 2] * u2 + b[i, 0, 3] * u3
        for k in range(3):
            moment_out[i, k] = (
                b[i, k + 1, 0] * u0
                + b[i, k + 1, 1] * u1
                + b[i, k + 1, 2] * u2
                + b[i, k + 1, 3] * u3
            )
