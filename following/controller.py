r"""Geometric tracking controller on SE(3) (Lee, Leok, McClamroch, CDC 2010), z up, vectorised.

With the paper's error signs (8)-(10), e_x = x_d - x, e_v = xdot_d - v:

.. math::
    A = k_x e_x + k_v e_v + m g e_3 + m \ddot x_d, \qquad f = A \cdot R e_3,

    b_{3c} = A/\|A\|, \quad b_{2c} = \frac{b_{3c} \times b_{1d}}{\|b_{3c} \times b_{1d}\|},
    \quad b_{1c} = b_{2c} \times b_{3c}, \quad R_c = [b_{1c}\ b_{2c}\ b_{3c}],

    e_R = \tfrac12 (R_c^T R - R^T R_c)^\vee \ (10), \qquad
    e_\Omega = \Omega - R^T R_c \Omega_c,

    M = -k_R e_R - k_\Omega e_\Omega + \Omega \times J\Omega
        - J(\hat\Omega R^T R_c \Omega_c - R^T R_c \dot\Omega_c),

with b_1d = [cos psi, sin psi, 0] the yaw reference and hat(Omega_c) = R_c^T Rdot_c,
hat(Omegadot_c) = R_c^T Rddot_c - hat(Omega_c)^2. The derivatives of R_c come from those of A:

.. math::
    \dot A = k_x e_v + k_v e_a + m x_d^{(3)}, \quad
    \ddot A = k_x e_a + k_v e_j + m x_d^{(4)},

where e_a = xddot_d - (f/m) b_3 + g e_3 and e_j = x_d^(3) - (fdot b_3 + f bdot_3)/m use the
nominal model (the controller does not know the disturbance), bdot_3 = R hat(Omega) e_3 and
fdot = Adot . b_3 + A . bdot_3. For a reference x_d(gamma(t)) the time derivatives follow from
the path derivatives by the chain rule (:mod:`fleetsync.following.reference`).

Gains are per axis (diagonal matrices), so that a slow yaw loop can be paired with a fast
roll/pitch loop; the scalar gains of Lee et al. are the special case of equal entries.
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
from fleetsync.following.quadrotor import FleetParams, QuadrotorParams, QuadrotorState

__all__ = [
    "ControlOutput",
    "GeometricGains",
    "flat_attitude_core",
    "flat_attitude_kernel",
    "geometric_control",
    "geometric_control_core",
    "geometric_control_kernel",
    "pack_gains",
]


def _axis_gain(value: ArrayLike, name: str) -> NDArray[np.float64]:
    g = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError(f"{name} must be positive (scalar or 3 per-axis values), got {g.tolist()}")
    g.setflags(write=False)
    return g


@dataclass(frozen=True)
class GeometricGains:
    """Gains of the geometric controller, per axis.

    Attributes
    ----------
    k_x : ndarray (3,)
        Position gain (N/m), inertial axes.
    k_v : ndarray (3,)
        Velocity gain (N s/m), inertial axes.
    k_R : ndarray (3,)
        Attitude gain (N m/rad), body axes.
    k_Omega : ndarray (3,)
        Body-rate gain (N m s/rad), body axes.
    """

    k_x: NDArray[np.float64]
    k_v: NDArray[np.float64]
    k_R: NDArray[np.float64]
    k_Omega: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name in ("k_x", "k_v", "k_R", "k_Omega"):
            object.__setattr__(self, name, _axis_gain(getattr(self, name), name))

    @staticmethod
    def for_vehicle(
        params: QuadrotorParams,
        *,
        position_bandwidth_rad_s: float = 2.5,
        attitude_bandwidth_rad_s: float = 16.0,
        yaw_bandwidth_rad_s: float = 5.0,
        damping_ratio: float = 0.85,
    ) -> GeometricGains:
        r"""Gains placing the linearised loops at natural frequencies w and damping zeta.

        Near hover the error dynamics are m e_x'' + k_v e_x' + k_x e_x = 0 per axis and
        J_kk theta'' + k_Omega theta' + k_R theta = 0, so k_x = m w_x^2, k_v = 2 zeta m w_x,
        k_R = J_kk w_R^2, k_Omega = 2 zeta J_kk w_R (yaw uses its own, slower w, since the
        reaction moment is small and saturates the rotors first).
        """
        for name, value in (
            ("position_bandwidth_rad_s", position_bandwidth_rad_s),
            ("attitude_bandwidth_rad_s", attitude_bandwidth_rad_s),
            ("yaw_bandwidth_rad_s", yaw_bandwidth_rad_s),
            ("damping_ratio", damping_ratio),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value}")
        m = params.mass_kg
        j = np.diag(params.inertia_kgm2)
        w_att = np.array([attitude_bandwidth_rad_s, attitude_bandwidth_rad_s, yaw_bandwidth_rad_s])
        return GeometricGains(
            k_x=np.full(3, m * position_bandwidth_rad_s**2),
            k_v=np.full(3, 2 * damping_ratio * m * position_bandwidth_rad_s),
            k_R=j * w_att**2,
            k_Omega=2 * damping_ratio * j * w_att,
        )


def pack_gains(gains: GeometricGains | Sequence[GeometricGains], n: int) -> NDArray[np.float64]:
    """Gains as the kernel's (n, 4, 3) array [k_x, k_v, k_R, k_Omega] per vehicle."""
    if isinstance(gains, GeometricGains):
        gains = (gains,) * n
    gains = tuple(gains)
    if len(gains) != n or not all(isinstance(g, GeometricGains) for g in gains):
        raise ValueError(f"gains must be one GeometricGains or {n} of them")
    return np.ascontiguousarray(
        np.stack([np.stack([g.k_x, g.k_v, g.k_R, g.k_Omega]) for g in gains]), dtype=float
    )


class ControlOutput(NamedTuple):
    """Controller outputs for a fleet (one row per vehicle), written in place by the kernel.

    A NamedTuple so that :func:`geometric_control_kernel` takes the group as one argument.

    Attributes
    ----------
    thrust_n : ndarray (n,)
        Commanded total thrust f (N).
    moment_nm : ndarray (n, 3)
        Commanded body moment M (N m).
    x_pf : ndarray (n, 9)
        [e_x, e_v, e_R] of (11).
    R_d : ndarray (n, 3, 3)
        Desired attitude R_c.
    Omega_d : ndarray (n, 3)
        Omega_c in the desired body frame (rad/s).
    e_Omega : ndarray (n, 3)
        Omega - R^T R_d Omega_d (rad/s).
    """

    thrust_n: NDArray[np.float64]
    moment_nm: NDArray[np.float64]
    x_pf: NDArray[np.float64]
    R_d: NDArray[np.float64]
    Omega_d: NDArray[np.float64]
    e_Omega: NDArray[np.float64]

    @staticmethod
    def empty(n: int) -> ControlOutput:
        """Zeroed outputs for n vehicles."""
        return ControlOutput(
            np.zeros(n),
            np.zeros((n, 3)),
            np.zeros((n, 9)),
            np.zeros((n, 3, 3)),
            np.zeros((n, 3)),
            np.zeros((n, 3)),
        )


@njit(**so3.INTERNAL)
def _control_one(s, ref, psi, body, k):
    """The controller for one vehicle on tuples; see the module docstring for the equations.

    s = (x, v, R, Omega) (R a row-major 9-tuple); ref = (x_d, x_d^(1), ..., x_d^(4)); psi =
    (psi_d, its rate, its acceleration); body = (m, J as a 9-tuple, g); k = (k_x, k_v, k_R,
    k_Omega), 3-tuples. Returns (f, M, e_x, e_v, e_R, R_c, Omega_c, e_Omega).
    """
    x, v, r, w = s
    xd, xd1, xd2, xd3, xd4 = ref
    yaw, yaw1, yaw2 = psi
    m, jm, g = body
    kx, kv, kr, kw = k
    e3 = (0.0, 0.0, 1.0)
    ex = so3.sub(xd, x)
    ev = so3.sub(xd1, v)
    a_cmd = so3.add(
        so3.add(so3.mul(kx, ex), so3.mul(kv, ev)), so3.axpy(so3.scale(m * g, e3), m, xd2)
    )
    b3 = so3.third_column(r)
    f = so3.dot(a_cmd, b3)

    # Derivatives of A along the nominal model, for the feed-forward Omega_c, Omegadot_c.
    ea = so3.sub(xd2, so3.axpy((0.0, 0.0, -g), f / m, b3))
    a_dot = so3.add(so3.add(so3.mul(kx, ev), so3.mul(kv, ea)), so3.scale(m, xd3))
    b3_dot = so3.matvec(r, (w[1], -w[0], 0.0))  # R hat(Omega) e3
    f_dot = so3.dot(a_dot, b3) + so3.dot(a_cmd, b3_dot)
    ej = so3.sub(xd3, so3.axpy(so3.scale(f_dot / m, b3), f / m, b3_dot))
    a_ddot = so3.add(so3.add(so3.mul(kx, ea), so3.mul(kv, ej)), so3.scale(m, xd4))

    b3c, b3c1, b3c2 = so3.unit_with_derivatives(a_cmd, a_dot, a_ddot)
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    b1d = (cy, sy, 0.0)
    b1d1 = (-sy * yaw1, cy * yaw1, 0.0)
    b1d2 = (-sy * yaw2 - cy * yaw1 * yaw1, cy * yaw2 - sy * yaw1 * yaw1, 0.0)
    c = so3.cross(b3c, b1d)
    c1 = so3.add(so3.cross(b3c1, b1d), so3.cross(b3c, b1d1))
    c2 = so3.add(
        so3.add(so3.cross(b3c2, b1d), so3.scale(2.0, so3.cross(b3c1, b1d1))),
        so3.cross(b3c, b1d2),
    )
    b2c, b2c1, b2c2 = so3.unit_with_derivatives(c, c1, c2)
    b1c = so3.cross(b2c, b3c)
    b1c1 = so3.add(so3.cross(b2c1, b3c), so3.cross(b2c, b3c1))
    b1c2 = so3.add(
        so3.add(so3.cross(b2c2, b3c), so3.scale(2.0, so3.cross(b2c1, b3c1))),
        so3.cross(b2c, b3c2),
    )
    rc = so3.columns(b1c, b2c, b3c)
    # hat(Omega_c) = Rc^T Rc_dot: entries b_i . b_j'.
    wc = (so3.dot(b3c, b2c1), so3.dot(b1c, b3c1), so3.dot(b2c, b1c1))
    # hat(Omegadot_c) = Rc^T Rc_ddot - hat(Omega_c)^2, off-diagonal of hat^2 is w_i w_j.
    wc_dot = (
        so3.dot(b3c, b2c2) - wc[1] * wc[2],
        so3.dot(b1c, b3c2) - wc[2] * wc[0],
        so3.dot(b2c, b1c2) - wc[0] * wc[1],
    )

    # e_R = 1/2 (Rc^T R - R^T Rc)^vee is the vee of the skew part of Rc^T R.
    e_rc = so3.tmatmul(rc, r)
    e_r = so3.skew_vee(e_rc)
    # R^T Rc = (Rc^T R)^T maps the desired body frame into the actual one.
    wc_body = so3.tmatvec(e_rc, wc)
    wc_dot_body = so3.tmatvec(e_rc, wc_dot)
    e_w = so3.sub(w, wc_body)
    jw = so3.matvec(jm, w)
    ff = so3.sub(so3.cross(w, wc_body), wc_dot_body)
    moment = so3.sub(
        so3.sub(so3.cross(w, jw), so3.matvec(jm, ff)),
        so3.add(so3.mul(kr, e_r), so3.mul(kw, e_w)),
    )
    return f, moment, ex, ev, e_r, rc, wc, e_w


@njit(**so3.INTERNAL)
def _vec3(a):
    """The 3-vector a[0:3] of a 1-D array as a tuple."""
    return (a[0], a[1], a[2])


@njit(cache=True)
def geometric_control_kernel(state, reference, yaw, fleet, gains, out):
    """Geometric controller for every vehicle (see the module docstring), writing into ``out``.

    Parameters
    ----------
    state : ndarray (n, 18)
        Packed states (:mod:`fleetsync.following.quadrotor`).
    reference : ndarray (n, 5, 3)
        x_d and its first four time derivatives (m, m/s, m/s^2, m/s^3, m/s^4).
    yaw : ndarray (n, 3)
        psi_d, its rate and acceleration (rad, rad/s, rad/s^2).
    fleet : FleetArrays
        :meth:`fleetsync.following.quadrotor.FleetParams.kernel_arrays` (mass, inertia, gravity read).
    gains : ndarray (n, 4, 3)
        [k_x, k_v, k_R, k_Omega] per vehicle (:func:`pack_gains`).
    out : ControlOutput
        Written: commanded wrench, x_PF (11), R_c, Omega_c, e_Omega.
    """
    geometric_control_core(state, reference, yaw, fleet, gains, out)


@njit(**so3.INTERNAL)
def geometric_control_core(state, reference, yaw, fleet, gains, out):
    """:func:`geometric_control_kernel` for compiled callers (no Python wrapper compiled)."""
    n = state.shape[0]
    if state.shape[1] != 18 or reference.shape[0] != n or yaw.shape[0] != n:
        raise ValueError("geometric_control_kernel: state (n, 18), reference (n, 5, 3), yaw (n, 3)")
    inertia = fleet.inertia
    for i in range(n):
        s = state[i]
        x = (s[0], s[1], s[2])
        v = (s[3], s[4], s[5])
        r = (s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13], s[14])
        w = (s[15], s[16], s[17])
        jm = (
            inertia[i, 0, 0],
            inertia[i, 0, 1],
            inertia[i, 0, 2],
            inertia[i, 1, 0],
            inertia[i, 1, 1],
            inertia[i, 1, 2],
            inertia[i, 2, 0],
            inertia[i, 2, 1],
            inertia[i, 2, 2],
        )
        ref = reference[i]
        k = gains[i]
        f, moment, ex, ev, e_r, rc, wc, e_w = _control_one(
            (x, v, r, w),
            (_vec3(ref[0]), _vec3(ref[1]), _vec3(ref[2]), _vec3(ref[3]), _vec3(ref[4])),
            (yaw[i, 0], yaw[i, 1], yaw[i, 2]),
            (fleet.mass[i], jm, fleet.gravity),
            (_vec3(k[0]), _vec3(k[1]), _vec3(k[2]), _vec3(k[3])),
        )
        out.thrust_n[i] = f
        for c in range(3):
            out.moment_nm[i, c] = moment[c]
            out.x_pf[i, c] = ex[c]
            out.x_pf[i, 3 + c] = ev[c]
            out.x_pf[i, 6 + c] = e_r[c]
            out.Omega_d[i, c] = wc[c]
            out.e_Omega[i, c] = e_w[c]
            for d in range(3):
                out.R_d[i, c, d] = rc[3 * c + d]


@njit(cache=True)
def flat_attitude_kernel(acceleration, yaw, gravity, r_out):
    """Attitude that a perfectly tracking vehicle holds (differential flatness), (n, 3, 3).

    b3 = (xddot_d + g e3)/||xddot_d + g e3||, b1 from the yaw psi as in the controller: the
    attitude of the ideal follower, for logs and the viewer.

    Parameters
    ----------
    acceleration : ndarray (n, 3)
        xddot_d (m/s^2).
    yaw : ndarray (n,)
        psi_d (rad).
    gravity : float
    r_out : ndarray (n, 3, 3)
        Written.
    """
    flat_attitude_core(acceleration, yaw, gravity, r_out)


@njit(**so3.INTERNAL)
def flat_attitude_core(acceleration, yaw, gravity, r_out):
    """:func:`flat_attitude_kernel` for compiled callers (no Python wrapper compiled)."""
    n = acceleration.shape[0]
    for i in range(n):
        u = (acceleration[i, 0], acceleration[i, 1], acceleration[i, 2] + gravity)
        if so3.norm(u) < 1e-9:
            u = (0.0, 0.0, 1.0)  # free fall: any attitude flies it; keep level
        b3 = so3.scale(1.0 / so3.norm(u), u)
        c = so3.cross(b3, (math.cos(yaw[i]), math.sin(yaw[i]), 0.0))
        b2 = so3.scale(1.0 / so3.norm(c), c)
        b1 = so3.cross(b2, b3)
        rc = so3.columns(b1, b2, b3)
        for a in range(3):
            for b in range(3):
                r_out[i, a, b] = rc[3 * a + b]


def geometric_control(
    state: QuadrotorState,
    reference: ArrayLike,
    yaw: ArrayLike,
    fleet: FleetParams,
    gains: GeometricGains | Sequence[GeometricGains],
) -> ControlOutput:
    """Geometric controller for a fleet, from Python (wraps :func:`geometric_control_kernel`).

    Parameters
    ----------
    state : QuadrotorState
    reference : array_like (n, 5, 3)
        x_d, xdot_d, xddot_d, x_d^(3), x_d^(4) (SI); higher derivatives may be zero.
    yaw : array_like (n, 3)
        psi_d, psidot_d, psiddot_d (rad, rad/s, rad/s^2).
    fleet : FleetParams
    gains : GeometricGains or one per vehicle
    """
    n = state.n
    ref = np.ascontiguousarray(reference, dtype=float)
    yaw_arr = np.ascontiguousarray(yaw, dtype=float)
    if ref.shape != (n, 5, 3):
        raise ValueError(f"reference must have shape ({n}, 5, 3), got {ref.shape}")
    if yaw_arr.shape != (n, 3):
        raise ValueError(f"yaw must have shape ({n}, 3), got {yaw_arr.shape}")
    if fleet.n != n:
        raise ValueError(f"fleet has {fleet.n} vehicles, state has {n}")
    out = ControlOutput.empty(n)
    geometric_control_kernel(
        state.packed(), ref, yaw_arr, fleet.kernel_arrays(), pack_gains(gains, n), out
    )
    return out
